//! Editor latency on the preview the editor drives: from an edit in the document (value or
//! structure) through re-validation, compilation, upload and (for structure) a new pipeline,
//! to the first presented frame and to a complete 1/8-resolution frame, at 1280x720 with the
//! editor's 25 ms frame budget.
//! Run: `cargo bench --bench editor [-- SCENE.json]` (Mesa's shader cache on, as users have it;
//! with `MESA_SHADER_CACHE_DISABLE=true` lavapipe was ~15x slower per dispatch here)
//! (the default scene without an argument; `--universal` shows structural edits through the
//! universal interpreter on a software adapter too, as the editor does on hardware ones).
//!
//! Resources: `cargo bench --bench editor -- --resources [--minutes M] [ASSET...]`
//! runs the real editor (`zeno edit`, one process per asset, all at once, on `$DISPLAY`, an
//! Xvfb is fine) and prints each one's resident memory at start (5 s), after 1 and after M
//! minutes (default 10), and its CPU use over the last 30 s (a converged preview does none).

use std::sync::Arc;
use std::time::{Duration, Instant};
use zeno::compile::compile;
use zeno::compile::wgsl::Code;
use zeno::document::Document;
use zeno::gpu::{GpuContext, PresentMode, Renderer, SceneUpload, Warmer};
use zeno::ui::uploads::Grids;

const BUDGET: Duration = Duration::from_millis(25);

/// Applies the document's current scene and runs frames until the 1/8 level is complete:
/// (ms until the upload is applied, ms to the first presented frame, ms to the complete
/// coarse frame, shader build ms).
/// The grids are the editor's grid thread's (`ui::uploads::Grids`), built here on this
/// thread: a value edit rebuilds the last one, a drag's undo takes the one before the drag.
fn refresh(r: &mut Renderer, doc: &Document, start: Instant, grids: &mut Grids) -> [f64; 4] {
    let scene = doc.scene();
    let prog = compile(&scene.root, scene.render.max_distance());
    // A value edit of a grid shows its patch first (`SceneUpload::patched`), as the editor
    // does while its grid thread rebuilds the grid.
    let mut quick = None;
    if let Some((p, up)) = grids.last()
        && let Some(q) = SceneUpload::patched(scene, &prog, (up, p))
    {
        let report = r.set_scene(&q);
        assert!(report.error.is_none() && !report.rebuilt, "{report:?}");
        let applied = start.elapsed().as_secs_f64() * 1e3;
        r.step(BUDGET, PresentMode::Shaded, 1.0);
        let first = start.elapsed().as_secs_f64() * 1e3;
        println!(
            "  patch: {} cells pruned again, in {:.1} ms; applied {applied:.1} ms, first frame {first:.1} ms",
            q.cells.as_ref().map_or(0, |c| c.blocks_pruned),
            q.prune_ms.unwrap_or(0.0)
        );
        quick = Some((applied, first));
    }
    let up = if Code::for_program(&prog) == Code::Pruned {
        let up = grids.build(scene.clone(), prog, doc.continuing());
        if let (Some(c), Some(ms)) = (&up.cells, up.prune_ms) {
            println!(
                "  grid: pruned {} blocks, kept {} whole, in {ms:.1} ms; built in {:.1} ms",
                c.blocks_pruned,
                c.blocks_kept,
                start.elapsed().as_secs_f64() * 1e3
            );
        }
        let report = r.set_scene(&up);
        grids.ready_spare();
        report
    } else {
        r.set_scene(&SceneUpload::new(scene, &prog))
    };
    let report = up;
    assert!(report.error.is_none(), "{:?}", report.error);
    let applied = start.elapsed().as_secs_f64() * 1e3;
    let mut first = None;
    loop {
        let p = r.step(BUDGET, PresentMode::Shaded, 1.0);
        let ms = start.elapsed().as_secs_f64() * 1e3;
        first.get_or_insert(ms);
        if p.level >= 1 {
            let (applied, first) = quick.unwrap_or((applied, first.unwrap_or(ms)));
            return [applied, first, ms, report.build_ms];
        }
    }
}

fn row(what: &str, t: [f64; 4]) {
    println!(
        "{what:<12} {:>10.1} {:>14.1} {:>16.1} {:>10.1}",
        t[0], t[1], t[2], t[3]
    );
}

/// Resident memory (MB) and user + system CPU seconds of process `pid`.
fn usage(pid: u32) -> Option<(f64, f64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss_kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the parenthesised command: utime and stime are the 12th and 13th.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some((rss_kb / 1024.0, ticks / 100.0))
}

fn resources(args: &[String]) {
    let mut minutes = 10.0;
    let mut assets = vec![];
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--resources" => {}
            "--minutes" => {
                i += 1;
                minutes = args[i].parse().expect("--minutes M");
            }
            "--bench" => {}
            a => assets.push(a.to_string()),
        }
        i += 1;
    }
    if assets.is_empty() {
        assets = zeno::scene::ASSET_SCENES
            .iter()
            .map(|(n, _)| n.to_string())
            .collect();
    }
    if std::env::var_os("DISPLAY").is_none() {
        println!("--resources runs the editor window: set DISPLAY (an Xvfb serves)");
        return;
    }
    let dir = env!("CARGO_MANIFEST_DIR");
    let mut kids: Vec<(String, std::process::Child)> = assets
        .iter()
        .map(|a| {
            let child = std::process::Command::new(env!("CARGO_BIN_EXE_zeno"))
                .args(["edit", &format!("{dir}/assets/scenes/{a}.json")])
                .env("ZENO_NO_NATIVE_DIALOGS", "1")
                .env("WAYLAND_DISPLAY", "")
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .expect("zeno edit");
            (a.clone(), child)
        })
        .collect();
    let sample = |kids: &[(String, std::process::Child)]| -> Vec<Option<(f64, f64)>> {
        kids.iter().map(|(_, c)| usage(c.id())).collect()
    };
    let start = Instant::now();
    let wait_until = |secs: f64| {
        let left = secs - start.elapsed().as_secs_f64();
        if left > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(left));
        }
    };
    wait_until(5.0);
    let at_start = sample(&kids);
    wait_until(60.0);
    let at_1 = sample(&kids);
    wait_until(minutes * 60.0 - 30.0);
    let before_end = sample(&kids);
    wait_until(minutes * 60.0);
    let at_end = sample(&kids);
    println!(
        "{:<18} {:>9} {:>9} {:>9} {:>14}",
        "asset",
        "RSS 5 s",
        "RSS 1 min",
        format!("RSS {minutes} min"),
        "CPU last 30 s"
    );
    for (k, (name, _)) in kids.iter().enumerate() {
        let mb =
            |s: &Vec<Option<(f64, f64)>>| s[k].map_or("died".into(), |u| format!("{:.0} MB", u.0));
        let cpu = match (before_end[k], at_end[k]) {
            (Some(a), Some(b)) => format!("{:.1} %", (b.1 - a.1) / 30.0 * 100.0),
            _ => "died".into(),
        };
        println!(
            "{name:<18} {:>9} {:>9} {:>9} {:>14}",
            mb(&at_start),
            mb(&at_1),
            mb(&at_end),
            cpu
        );
    }
    for (_, c) in kids.iter_mut() {
        let _ = c.kill();
        let _ = c.wait();
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--resources") {
        resources(&args);
        return;
    }
    let path = args.iter().find(|a| !a.starts_with('-')).cloned();
    let ctx = match GpuContext::headless() {
        Ok(c) => c,
        Err(e) => {
            println!("no GPU adapter: {e}");
            return;
        }
    };
    println!("adapter: {}", ctx.describe());
    let mut doc = match &path {
        Some(p) => Document::open(std::path::Path::new(p)).expect("scene"),
        None => Document::new(zeno::scene::default_scene()),
    };
    let mut r = Renderer::new(&ctx);
    r.set_size(1280, 720);
    let mut grids = Grids::default();
    let t = refresh(&mut r, &doc, Instant::now(), &mut grids);
    println!(
        "open: 1/8 frame after {:.1} ms (shader build {:.1} ms)",
        t[2], t[3]
    );
    println!(
        "{:<12} {:>10} {:>14} {:>16} {:>10}",
        "edit", "applied ms", "first frame ms", "1/8 complete ms", "build ms"
    );
    let t = Instant::now();
    for _ in 0..10 {
        r.present(PresentMode::Shaded, 1.0);
    }
    println!("present pass: {:.1} ms", t.elapsed().as_secs_f64() * 1e2);
    // Value edits: a number field of the first node that has one, then (in a scene with
    // a grid of pruned code, where an edit of a leaf re-prunes less than one of the root)
    // of the first one from the middle of the tree on.
    let numeric = |p: &zeno::document::NodePath| {
        let n = doc.node(p)?.as_object()?;
        let f = n.iter().find(|(_, v)| v.is_f64() || v.is_i64())?.0.clone();
        Some((p.clone(), f))
    };
    let paths = doc.paths();
    let first = paths.iter().find_map(numeric).expect("a numeric field");
    let mut targets = vec![("value", first)];
    if grids.last().is_some()
        && let Some(t) = paths[paths.len() / 2..].iter().find_map(numeric)
    {
        targets.push(("value leaf", t));
    }
    let targets_last = targets.last().map(|(_, t)| t.clone());
    for (what, target) in targets {
        // Selecting the node first, as the editor's user does: the grid thread proves the
        // grid for its edits meanwhile (`wgsl::pruned::prepare`, `Uploads::selected`).
        if let Some((p, _)) = grids.last()
            && let Some(i) = doc.index_of(&target.0)
            && let Some(node) = p.nodes.iter().position(|n| n.id.0 == i as u64)
            && let Some(bound) = p.nodes[node].info.bound
        {
            let t = Instant::now();
            let pruned = grids.prepare((node, 0.01 * bound.radius), &|| false);
            println!(
                "  selected: {} blocks proven for its edits in {:.1} ms (on the grid thread)",
                pruned.map_or("no".to_string(), |n| n.to_string()),
                t.elapsed().as_secs_f64() * 1e3
            );
        }
        for i in 0..5 {
            let start = Instant::now();
            let v = doc.node(&target.0).unwrap()[&target.1].as_f64().unwrap();
            let next = serde_json::json!(v * if i % 2 == 0 { 1.01 } else { 1.0 / 1.01 });
            doc.set_field(&target.0, &target.1, Some(next), None);
            row(what, refresh(&mut r, &doc, start, &mut grids));
        }
    }
    // A drag of the last target's object (its transform, as the gizmo moves it): steps of a
    // quarter of its bounding radius, one continuous edit.
    let dragged = grids.last().and_then(|(p, _)| {
        let (path, _) = targets_last.as_ref()?;
        let i = doc.index_of(path)?;
        let node = p.nodes.iter().position(|n| n.id.0 == i as u64)?;
        Some((path.clone(), p.nodes[node].info.bound?.radius))
    });
    if let Some((path, radius)) = dragged {
        let (mut place, _) = doc.placement(&path);
        for _ in 0..12 {
            let start = Instant::now();
            place.translate.x += 0.25 * radius;
            doc.set_placement(&path, place, Some("drag"));
            row("drag", refresh(&mut r, &doc, start, &mut grids));
        }
        doc.end_continuous();
        // Its undo, and redo: the grid from before the drag, and the drag's last one.
        for (what, undo) in [("undo drag", true), ("redo drag", false)] {
            let start = Instant::now();
            assert!(if undo { doc.undo() } else { doc.redo() });
            row(what, refresh(&mut r, &doc, start, &mut grids));
        }
    }
    // Structural edits: each adds a node of a kind the scene had not combined this way, so
    // each needs a new pipeline.
    for kind in ["torus", "capsule", "cone", "ellipsoid", "cylinder"] {
        let start = Instant::now();
        doc.add(&[], kind).expect("add");
        row(
            &format!("+{kind}"),
            refresh(&mut r, &doc, start, &mut grids),
        );
    }
    // As the editor does them: the scene's own pipeline compiles on the warmer's thread
    // (`gpu::Warmer`; on a software adapter on a device of its own, as the viewport
    // chooses) while the window goes on drawing; then the renderer takes it. On hardware
    // adapters (or with `--universal`) the new scene is shown at once meanwhile, through the
    // universal interpreter (`wgsl::universal`), whose one pipeline is built beforehand.
    let cpu = ctx.info.device_type == wgpu::DeviceType::Cpu;
    let interpret = !cpu || args.iter().any(|a| a == "--universal");
    let own = cpu.then(|| GpuContext::headless().ok()).flatten();
    let mut warmer = own
        .as_ref()
        .map_or_else(|| Warmer::new(&r), Warmer::on_device);
    if interpret {
        let scene = doc.scene();
        let prog = compile(&scene.root, scene.render.max_distance());
        let q = Arc::new(SceneUpload::interpreted(scene, &prog).expect("interpretable"));
        let hash = q.shader.topology_hash;
        let start = Instant::now();
        warmer.request(&q);
        while !r.has_pipelines(hash) && !warmer.settled(hash) {
            std::thread::sleep(Duration::from_millis(5));
            warmer.poll(&mut r);
        }
        let warmed = start.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let report = r.prebuild(&q);
        assert!(report.error.is_none(), "{:?}", report.error);
        println!(
            "universal interpreter: compiled on the warmer in {warmed:.1} ms, then {:.1} ms \
             here{}",
            t.elapsed().as_secs_f64() * 1e3,
            if own.is_some() {
                " (its own device: from the driver's cache)"
            } else {
                " (adopted)"
            }
        );
    } else {
        println!(
            "(software adapter: the editor shows a CPU stand-in while compiling; \
             --universal measures the universal interpreter as hardware adapters use it)"
        );
    }
    // The editor's CPU stand-in (`ui::standin`), traced here on this thread.
    let stand_in = |scene: &zeno::scene::Scene, prog: &zeno::compile::Program| {
        let cancel = std::sync::atomic::AtomicBool::new(false);
        zeno::ui::standin::coarse_image(scene, prog, scene.camera.clone(), [1280, 720], &cancel)
            .expect("not cancelled")
    };
    if !interpret {
        let scene = doc.scene();
        let prog = compile(&scene.root, scene.render.max_distance());
        let t = Instant::now();
        let img = stand_in(scene, &prog);
        println!(
            "CPU stand-in alone: {:.1} ms ({} x {} rays)",
            t.elapsed().as_secs_f64() * 1e3,
            img.cols,
            img.rows
        );
    }
    let first_column = if interpret {
        "interp 1st"
    } else {
        "CPU stand-in"
    };
    println!(
        "{:<12} {:>12} {:>12} {:>12} {:>12} {:>12} {:>12}",
        "background", first_column, "interp 1/8", "longest", "own applied", "own 1st", "own 1/8"
    );
    for kind in ["sphere", "box", "torus", "sphere"] {
        let start = Instant::now();
        doc.add(&[], kind).expect("add");
        let scene = doc.scene();
        let prog = compile(&scene.root, scene.render.max_distance());
        let (mut first, mut coarse) = (None, None);
        if !interpret {
            // The editor builds a grid of pruned code on its grid thread, so the stand-in
            // does not wait for it.
            r.show_image(&stand_in(scene, &prog));
            r.present(PresentMode::Shaded, 1.0);
            first = Some(start.elapsed().as_secs_f64() * 1e3);
        }
        let fin = Arc::new(SceneUpload::new(scene, &prog));
        let hash = fin.shader.topology_hash;
        // The editor starts the compile once the stand-in is there.
        warmer.request(&fin);
        if interpret {
            let quick = SceneUpload::interpreted(scene, &prog).expect("interpretable");
            let report = r.set_scene(&quick);
            assert!(!report.rebuilt, "the universal pipeline is built once");
        }
        let mut longest = 0.0f64;
        while !r.has_pipelines(hash) && !warmer.settled(hash) {
            // A converged preview does no GPU work: this frame is the window's.
            let t = Instant::now();
            if interpret {
                let p = r.step(BUDGET, PresentMode::Shaded, 1.0);
                let ms = start.elapsed().as_secs_f64() * 1e3;
                first.get_or_insert(ms);
                if p.level >= 1 {
                    coarse.get_or_insert(ms);
                }
            }
            std::thread::sleep(Duration::from_millis(16));
            longest = longest.max(t.elapsed().as_secs_f64() * 1e3);
            warmer.poll(&mut r);
        }
        r.set_scene(&fin);
        let applied = start.elapsed().as_secs_f64() * 1e3;
        let mut own_first = None;
        let complete = loop {
            r.step(BUDGET, PresentMode::Shaded, 1.0);
            let ms = start.elapsed().as_secs_f64() * 1e3;
            own_first.get_or_insert(ms);
            if r.progress().level >= 1 {
                break ms;
            }
        };
        let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.1}"));
        println!(
            "{:<12} {:>12} {:>12} {longest:>12.1} {applied:>12.1} {:>12} {complete:>12.1}",
            format!("+{kind}"),
            f(first),
            f(coarse),
            f(own_first)
        );
    }
}
