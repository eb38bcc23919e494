//! The editor driven through egui_kittest: the real `App` state, rendered through wgpu (on
//! lavapipe in CI). Without an adapter these tests fail when `CI` is set and are skipped
//! otherwise, like the other GPU tests.

use eframe::egui;
use egui_kittest::Harness;
use serde_json::json;
use zeno::document::{Document, Step};
use zeno::scene::default_scene;
use zeno::ui::App;

/// The editor on `scene` in a `size` window, with `setup` applied to the new app; `None`
/// (after failing under CI) without an adapter.
fn harness_on(
    scene: zeno::scene::Scene,
    size: egui::Vec2,
    setup: impl FnOnce(&mut App),
) -> Option<Harness<'static, App>> {
    if zeno::gpu::GpuContext::headless().is_err() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but no GPU adapter was found"
        );
        eprintln!("no GPU adapter: editor tests skipped");
        return None;
    }
    // Autosaves of the machine's own editor sessions stay out of the tests.
    let data = std::env::temp_dir().join(format!("zeno-editor-data-{}", std::process::id()));
    // SAFETY: every test of this file sets the same value before any window exists.
    unsafe { std::env::set_var("XDG_DATA_HOME", &data) };
    // Frames a sixtieth of a second apart, as on screen (kittest's default is a quarter
    // second, which makes every held click a long press).
    let h = Harness::builder()
        .with_size(size)
        .with_step_dt(1.0 / 60.0)
        .wgpu()
        .build_eframe(|cc| {
            let mut app = App::new(cc, Document::new(scene));
            setup(&mut app);
            app
        });
    Some(h)
}

/// The editor on the built-in default scene.
fn harness() -> Option<Harness<'static, App>> {
    harness_on(default_scene(), egui::vec2(1100.0, 700.0), |_| {})
}

fn sphere_scene() -> zeno::scene::Scene {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes/sphere.json");
    zeno::scene::load_file(std::path::Path::new(path)).unwrap()
}

/// Frames until the scene's first pipeline is built. Its compile waits for the opening
/// stand-in, which takes longer on a busy machine (a liveness bound, not a timing).
fn until_first_build(h: &mut Harness<'static, App>) {
    for _ in 0..500 {
        if h.state().preview_status().builds > 0 {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
        h.run_steps(1);
        h.render().expect("wgpu render");
    }
}

#[test]
fn the_viewport_renders_and_edits_rebuild_only_on_structure() {
    let Some(mut h) = harness() else { return };
    // Paint callbacks run when the harness renders through wgpu.
    let frame = |h: &mut Harness<'static, App>, n: usize| {
        for _ in 0..n {
            h.run_steps(1);
            h.render().expect("wgpu render");
        }
    };
    frame(&mut h, 4);
    until_first_build(&mut h);
    let s = h.state().preview_status();
    assert!(s.error.is_none(), "{:?}", s.error);
    assert_eq!(s.builds, 1, "the default scene's pipeline");
    assert!(
        s.progress.level > 0 || s.progress.next_tile > 0,
        "the preview made progress"
    );

    // A value edit: new parameters, same pipeline.
    let app = h.state_mut();
    app.select(vec![]);
    let root = app.doc.root().clone();
    let first = match root.get("children") {
        Some(_) => vec![Step::Children(0)],
        None => vec![],
    };
    let field = app
        .doc
        .node(&first)
        .and_then(|n| n.as_object())
        .and_then(|m| {
            m.iter()
                .find(|(_, v)| v.is_number())
                .map(|(k, _)| k.clone())
        });
    if let Some(f) = field {
        let v = app.doc.node(&first).unwrap()[&f].as_f64().unwrap();
        app.doc.set_field(&first, &f, Some(json!(v * 1.01)), None);
    }
    frame(&mut h, 3);
    assert_eq!(
        h.state().preview_status().builds,
        1,
        "value edits keep the pipeline"
    );

    // A structural edit: a new node kind means a new shader, built on the pipeline thread
    // while the window goes on (a liveness bound, not a timing).
    let p = h.state_mut().doc.add(&[], "torus").expect("added");
    frame(&mut h, 1);
    for _ in 0..3000 {
        if !h.state().preview_status().compiling {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
        frame(&mut h, 1);
    }
    frame(&mut h, 2);
    let s = h.state().preview_status();
    assert_eq!(s.builds, 2, "structural edits rebuild");
    assert!(s.error.is_none());
    assert_eq!(h.state().doc.node(&p).unwrap()["type"], "torus");

    // Undo and redo (Ctrl+Z, Ctrl+Shift+Z).
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(2);
    assert!(h.state().doc.node(&p).is_none_or(|n| n["type"] != "torus"));
    h.key_press_modifiers(
        egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
        egui::Key::Z,
    );
    h.run_steps(2);
    assert_eq!(h.state().doc.node(&p).unwrap()["type"], "torus");
}

#[test]
fn wrap_unwrap_and_save_reopen() {
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    let app = h.state_mut();
    assert!(app.doc.wrap(&[], "transform"));
    assert_eq!(app.doc.root()["type"], "transform");
    app.doc.unwrap(&[]).unwrap();
    assert_ne!(app.doc.root()["type"], "transform");
    let dir = std::env::temp_dir().join(format!("zeno-editor-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("saved.json");
    assert!(!app.doc.save(&path).unwrap());
    let again = Document::open(&path).unwrap();
    assert_eq!(again.value(), app.doc.value());
    assert_eq!(again.scene(), app.doc.scene());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn clicking_the_viewport_selects_the_node_under_the_cursor() {
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    let (rect, size) = h.state().viewport_rect.expect("the viewport was laid out");
    // The default scene's sculpture stands in the middle of the view: the first point up the
    // middle column, from the centre, where a primitive nested in it lies.
    let pick_at = |h: &Harness<'static, App>, at: egui::Pos2| {
        let local = (at - rect.min) * (size[0] as f32 / rect.width());
        h.state()
            .pick(local.x as u32, local.y as u32, size[0], size[1])
    };
    let (centre, expected) = (0..40)
        .map(|k| rect.center() - egui::vec2(0.0, k as f32 * rect.height() / 80.0))
        .find_map(|at| pick_at(&h, at).filter(|p| p.len() >= 3).map(|p| (at, p)))
        .expect("the middle of the view shows the sculpture");
    let node = h.state().doc.node(&expected).unwrap().clone();
    assert!(
        node.get("child").is_none() && node.get("children").is_none(),
        "a leaf is picked"
    );
    assert!(expected.len() >= 2, "the sculpture's primitives lie deeper");
    h.state_mut().select(vec![]);
    h.hover_at(centre);
    h.run_steps(1);
    let click = |h: &mut Harness<'static, App>| {
        for pressed in [true, false] {
            h.event(egui::Event::PointerButton {
                pos: centre,
                button: egui::PointerButton::Primary,
                pressed,
                modifiers: egui::Modifiers::NONE,
            });
        }
        h.run_steps(2);
    };
    click(&mut h);
    assert_eq!(
        h.state().selected(),
        &expected[..1],
        "the first click selects the top-level object"
    );
    click(&mut h);
    assert_eq!(
        h.state().selected(),
        &expected[..2],
        "clicking again goes one level deeper"
    );
    for _ in 2..expected.len() {
        click(&mut h);
    }
    assert_eq!(h.state().selected(), &expected, "down to the primitive");
    assert_eq!(h.state().doc.node(&expected).unwrap()["type"], node["type"]);
}

/// The whole window on the sphere scene once the progressive preview has converged (64
/// jittered samples: the image no longer depends on frame timing), against
/// `tests/snapshots/editor-sphere.png` (`UPDATE_SNAPSHOTS=1` rewrites it).
#[test]
fn the_converged_editor_matches_its_snapshot() {
    let Some(mut h) = harness_on(sphere_scene(), egui::vec2(900.0, 520.0), |app| {
        app.prefs.timings = false;
    }) else {
        return;
    };
    for _ in 0..4000 {
        h.run_steps(1);
        h.render().expect("wgpu render");
        if h.state().preview_status().progress.finished() {
            break;
        }
    }
    assert!(
        h.state().preview_status().progress.finished(),
        "the preview converges"
    );
    h.run_steps(1);
    // Lavapipe's f32 shading may differ in the last bit between CPUs (FMA or not): the
    // per-pixel colour tolerance absorbs that, and at most a handful of silhouette pixels,
    // where one of 64 samples may flip between hit and miss, may fail it.
    let options = egui_kittest::SnapshotOptions::new().max_failed_pixels(8);
    h.snapshot_options("editor-sphere", &options);
}

/// Editing a value through the inspector's real widget: click the radius, type, press Enter.
#[test]
fn typing_into_the_inspector_edits_the_document_in_one_undo_step() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness_on(sphere_scene(), egui::vec2(900.0, 520.0), |_| {}) else {
        return;
    };
    h.run_steps(2);
    h.get_by_role_and_label(egui::accesskit::Role::SpinButton, "radius")
        .click();
    h.run_steps(2);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.event(egui::Event::Text("0.75".into()));
    h.key_press(egui::Key::Enter);
    h.run_steps(3);
    assert_eq!(h.state().doc.root()["radius"], 0.75);
    assert!(h.state().doc.problem.is_none());
    // The typed edit is one undo step, through the real shortcut.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(2);
    assert_eq!(h.state().doc.root()["radius"], 1.0);
    assert!(!h.state().doc.can_undo(), "one step, not one per key");
}

/// An invalid value typed into a field is shown with the parser's message, but it is never
/// an undo step: Ctrl+Z returns to the value before it, and redo never brings it back.
#[test]
fn invalid_values_are_shown_but_never_undo_steps() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness_on(sphere_scene(), egui::vec2(900.0, 520.0), |_| {}) else {
        return;
    };
    h.run_steps(2);
    let type_radius = |h: &mut Harness<'static, App>, text: &str| {
        h.get_by_role_and_label(egui::accesskit::Role::SpinButton, "radius")
            .click();
        h.run_steps(2);
        h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
        h.event(egui::Event::Text(text.into()));
        h.key_press(egui::Key::Enter);
        h.run_steps(3);
    };
    type_radius(&mut h, "0.35");
    assert_eq!(h.state().doc.root()["radius"], 0.35);
    type_radius(&mut h, "-2");
    assert_eq!(
        h.state().doc.root()["radius"],
        -2.0,
        "the invalid value is shown"
    );
    let problem = h.state().doc.problem.clone().expect("the parser's message");
    assert!(problem.contains("root.radius"), "{problem}");
    assert!(!problem.contains("$:"), "{problem}");
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(2);
    assert_eq!(
        h.state().doc.root()["radius"],
        0.35,
        "undo discards the draft"
    );
    assert!(h.state().doc.problem.is_none());
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(2);
    assert_eq!(
        h.state().doc.root()["radius"],
        1.0,
        "then the value before 0.35"
    );
    for _ in 0..3 {
        h.key_press_modifiers(
            egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
            egui::Key::Z,
        );
        h.run_steps(2);
        assert!(h.state().doc.problem.is_none(), "redo never reaches -2");
    }
    assert_eq!(h.state().doc.root()["radius"], 0.35);
}

/// Wrapping from the tree's menu selects the new wrapper, whose fields the inspector shows.
#[test]
fn wrapping_selects_the_new_wrapper() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness_on(sphere_scene(), egui::vec2(900.0, 520.0), |_| {}) else {
        return;
    };
    h.run_steps(2);
    h.get_by_label("Wrap").click();
    h.run_steps(2);
    h.get_by_label("Transforms and deformations").click();
    h.run_steps(2);
    h.get_by_label("transform").click();
    h.run_steps(3);
    assert_eq!(h.state().doc.root()["type"], "transform");
    assert!(
        h.state().selected().is_empty(),
        "the wrapper (the root) is selected"
    );
    h.get_by_label("transform at root");
}

/// Add puts a new primitive where the view looks, in front of the surface there, sized to
/// the view, and selects it: the ray through the view's centre then hits the new node first.
#[test]
fn add_places_the_new_primitive_in_view() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness_on(sphere_scene(), egui::vec2(1100.0, 700.0), |_| {}) else {
        return;
    };
    h.run_steps(2);
    let before = h.state().doc.scene().root.count();
    h.get_by_label("Add").click();
    h.run_steps(2);
    h.get_by_label("Primitives").click();
    h.run_steps(2);
    h.get_by_label("box").click();
    h.run_steps(3);
    let app = h.state();
    // The root sphere is wrapped in a union with the new transform and its box.
    assert_eq!(app.doc.scene().root.count(), before + 3);
    let sel = app.selected().clone();
    let node = app.doc.node(&sel).unwrap();
    assert_eq!(node["type"], "transform");
    assert_eq!(node["name"], "box");
    assert_eq!(node["child"]["type"], "box");
    let scale = node["scale"].as_f64().unwrap();
    assert!(
        scale > 0.1 && scale < 10.0,
        "sized to the view: scale {scale}"
    );
    let picked = app.pick(50, 50, 101, 101).expect("the centre ray hits");
    assert!(
        picked.starts_with(&sel),
        "the view's centre sees the new box first: {picked:?} not under {sel:?}"
    );
}

/// A structural edit through the Add menu on a software adapter: while the new pipeline
/// compiles in the background, the viewport shows a CPU stand-in of the new scene, and the
/// scene's own frames replace it once the pipeline is there.
#[test]
fn structural_edits_show_a_cpu_stand_in_while_compiling() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness() else { return };
    let frame = |h: &mut Harness<'static, App>| {
        h.run_steps(1);
        h.render().expect("wgpu render");
    };
    for _ in 0..4 {
        frame(&mut h);
    }
    if !h.state().stands_in() {
        eprintln!("a hardware adapter: the universal interpreter stands in instead");
        return;
    }
    until_first_build(&mut h);
    h.get_by_label("Add").click();
    h.run_steps(2);
    h.get_by_label("Primitives").click();
    h.run_steps(2);
    h.get_by_label("capsule").click();
    frame(&mut h);
    // Liveness bounds, not timings: the stand-in (about 2,000 CPU rays) comes long before
    // lavapipe's compile (a second or two).
    // It shows while the pipeline compiles and until the scene's own first pass has drawn
    // over it.
    let mut stood_in = None;
    for _ in 0..3000 {
        let s = h.state().preview_status();
        if s.stand_in_after.is_some() && stood_in.is_none() {
            assert!(s.compiling, "the stand-in came after the compile");
            stood_in = s.stand_in_after;
        }
        if stood_in.is_some() && !s.compiling && s.stand_in_after.is_none() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
        frame(&mut h);
    }
    assert!(stood_in.is_some(), "the CPU stand-in was shown");
    let s = h.state().preview_status();
    assert!(!s.compiling && s.error.is_none(), "{:?}", s.error);
    assert_eq!(s.builds, 2, "the capsule's pipeline");
    assert!(
        s.stand_in_after.is_none(),
        "the scene's own frames replaced it"
    );
}

/// The scene as opened shows a CPU stand-in while its pipeline compiles (on a software
/// adapter), before the preview's own first pass.
#[test]
fn the_opened_scene_shows_a_cpu_stand_in_first() {
    let Some(mut h) = harness() else { return };
    let mut stood_in = false;
    for _ in 0..3000 {
        h.run_steps(1);
        h.render().expect("wgpu render");
        let s = h.state().preview_status();
        if !h.state().stands_in() {
            eprintln!("a hardware adapter: the universal interpreter stands in instead");
            return;
        }
        stood_in |= s.stand_in_after.is_some();
        if s.progress.level >= 1 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(stood_in, "a stand-in showed before the first pass was done");
}

/// The status bar's lines come and go with its labels ("CPU preview after ...", timings;
/// at 1000 points the label wraps the bar to a second line): the bar never gives a line
/// back, so the viewport never grows again at a fixed window size. Each resize restarts
/// the preview and puts the stand-in up again, whose label then resized it back: without
/// the rule the heights here alternate 511, 496, 511, ..., as the city's preview did, never
/// getting past its first level.
#[test]
fn status_bar_labels_do_not_resize_the_viewport_back() {
    let Some(mut h) = harness_on(default_scene(), egui::vec2(1000.0, 600.0), |_| {}) else {
        return;
    };
    let mut heights: Vec<f32> = Vec::new();
    let mut labelled = false;
    for _ in 0..3000 {
        h.run_steps(1);
        h.render().expect("wgpu render");
        let app = h.state();
        if !app.stands_in() {
            eprintln!("a hardware adapter: no stand-in, no label");
            return;
        }
        if let Some((r, _)) = app.viewport_rect
            && heights.last() != Some(&r.height())
        {
            heights.push(r.height());
        }
        let s = app.preview_status();
        labelled |= s.stand_in_after.is_some();
        if labelled && s.stand_in_after.is_none() && s.progress.level >= 2 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(labelled, "the stand-in's label showed");
    assert!(
        heights.windows(2).all(|w| w[1] < w[0]),
        "the viewport's heights in turn: {heights:?}"
    );
}

/// Selecting a node whose inspector rows are wide (a box: a long path, three numbers and a
/// remove button per row) leaves the viewport's size alone: the right panel had
/// widened to fit them, and the resize restarted the preview.
#[test]
fn selecting_a_wide_node_keeps_the_viewport_size() {
    use egui_kittest::kittest::Queryable;
    let mut node = String::from(
        r#"{"type": "transform", "translate": [0.1234, 0.5678, 0.9012], "child": {"type": "box", "name": "the box", "half_extents": [0.151678, 0.198712, 0.151634], "rounding": 0.0234}}"#,
    );
    for _ in 0..2 {
        node = format!(
            r#"{{"type": "union", "children": [{{"type": "sphere", "radius": 0.1}}, {node}]}}"#
        );
    }
    let json = format!(
        r#"{{"format": "zeno-scene", "version": 1,
        "camera": {{"eye": [0, 2, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 45}},
        "root": {node}}}"#
    );
    let scene = zeno::scene::from_json_str(&json, "deep.json").unwrap();
    let Some(mut h) = harness_on(scene, egui::vec2(1100.0, 700.0), |_| {}) else {
        return;
    };
    for _ in 0..6 {
        h.run_steps(1);
        h.render().expect("wgpu render");
    }
    // Its left and right edges: the panels beside it (the status bar below may gain a line
    // as its timings come in).
    let span = |h: &Harness<'static, App>| h.state().viewport_rect.map(|(r, _)| r.x_range());
    let before = span(&h);
    h.get_by_label_contains("the box").click();
    for _ in 0..4 {
        h.run_steps(1);
        h.render().expect("wgpu render");
    }
    assert!(
        h.state().selected().len() == 3,
        "the box is selected: {:?}",
        h.state().selected()
    );
    assert_eq!(span(&h), before, "the viewport's left and right edges");
}

/// The node tree never covers the viewport: a primitive 60 unions deep, picked with Alt in
/// the viewport, is revealed in the tree (every ancestor opened) without the indentation
/// widening the panel (the molecule's spheres, 1,000 blends deep, pushed the viewport and
/// the inspector out of the window so): its rows scroll sideways.
#[test]
fn revealing_a_deep_node_leaves_the_viewport_its_room() {
    let mut node = String::from(r#"{"type": "sphere", "radius": 0.8}"#);
    for k in 0..60 {
        node = format!(
            r#"{{"type": "union", "children": [{node}, {{"type": "transform", "translate": [{}, 5, 0], "child": {{"type": "sphere", "radius": 0.01}}}}]}}"#,
            k as f64 * 0.1
        );
    }
    let json = format!(
        r#"{{"format": "zeno-scene", "version": 1,
        "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 45}},
        "root": {node}}}"#
    );
    let scene = zeno::scene::from_json_str(&json, "deep.json").unwrap();
    let width = 1100.0;
    let Some(mut h) = harness_on(scene, egui::vec2(width, 700.0), |_| {}) else {
        return;
    };
    h.run_steps(2);
    let (rect, _) = h.state().viewport_rect.expect("a viewport");
    click_with(&mut h, rect.center(), egui::Modifiers::ALT);
    for _ in 0..4 {
        h.run_steps(1);
        h.render().expect("wgpu render");
    }
    assert_eq!(
        h.state().selected().len(),
        60,
        "the deep sphere is selected"
    );
    let (after, _) = h.state().viewport_rect.expect("a viewport");
    assert!(
        after.min.x <= 0.45 * width + 20.0 && after.width() > 0.25 * width,
        "the viewport spans {:?} of a {width}-wide window",
        after.x_range()
    );
}

/// A structural edit of a large union whose pipeline is already there (looped code keeps it
/// when no new kind comes in, and the grid's and the stopgap's pipelines stay built) also
/// gets the CPU stand-in, shown until the preview's first pass has drawn over it: that pass
/// takes lavapipe hundreds of milliseconds on such scenes.
#[test]
fn structural_edits_of_large_unions_show_a_cpu_stand_in() {
    use egui_kittest::kittest::Queryable;
    let spheres: Vec<String> = (0..70)
        .map(|i| {
            let (x, z) = ((i % 10) as f64 - 4.5, (i / 10) as f64 - 3.0);
            format!(
                r#"{{"type": "transform", "translate": [{x}, 0, {z}], "child": {{"type": "sphere", "radius": 0.3}}}}"#
            )
        })
        .collect();
    let json = format!(
        r#"{{"format": "zeno-scene", "version": 1,
        "camera": {{"eye": [0, 6, 9], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 45}},
        "root": {{"type": "union", "children": [{}]}}}}"#,
        spheres.join(",")
    );
    let scene = zeno::scene::from_json_str(&json, "spheres.json").unwrap();
    let Some(mut h) = harness_on(scene, egui::vec2(1100.0, 700.0), |_| {}) else {
        return;
    };
    let frame = |h: &mut Harness<'static, App>| {
        h.run_steps(1);
        h.render().expect("wgpu render");
    };
    // Until the scene's own pipelines (and grid) are there: 20 settled frames in a row.
    let settle = |h: &mut Harness<'static, App>| {
        let mut settled = 0;
        for _ in 0..3000 {
            frame(h);
            let s = h.state().preview_status();
            settled = if !s.compiling && s.progress.level >= 1 {
                settled + 1
            } else {
                0
            };
            if settled == 20 {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    };
    settle(&mut h);
    if !h.state().stands_in() {
        eprintln!("a hardware adapter: the universal interpreter stands in instead");
        return;
    }
    // Copies of the first sphere: no new kind. The second finds every pipeline there.
    h.get_all_by_label("transform")
        .next()
        .expect("a sphere's transform row")
        .click();
    h.run_steps(2);
    let mut stood_in = false;
    for copies in [71, 72] {
        h.get_by_label("Duplicate").click();
        frame(&mut h);
        assert_eq!(
            h.state().doc.node(&[]).unwrap()["children"]
                .as_array()
                .map(Vec::len),
            Some(copies),
            "a sphere was duplicated"
        );
        let mut compiled = false;
        stood_in = false;
        for _ in 0..3000 {
            let s = h.state().preview_status();
            compiled |= s.compiling;
            stood_in |= s.stand_in_after.is_some();
            if stood_in && s.stand_in_after.is_none() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
            frame(&mut h);
        }
        settle(&mut h);
        if copies == 72 {
            assert!(!compiled, "the second copy needs no new pipeline");
        }
    }
    assert!(stood_in, "the CPU stand-in was shown");
    let s = h.state().preview_status();
    assert!(s.error.is_none(), "{:?}", s.error);
    assert!(
        s.progress.level >= 1,
        "the scene's own first pass replaced it"
    );
}

/// Ctrl+C puts the selected node's JSON on the clipboard; Ctrl+V of that JSON inserts an
/// equal node after it; Ctrl+V of something that is not a valid node changes nothing and
/// says why; Ctrl+X removes the node after copying it; Ctrl+D duplicates.
#[test]
fn copy_cut_paste_and_duplicate_nodes_as_json() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    // The floor, a child of the root union: pasting puts the copy beside it.
    let floor = row(&h, "floor (plane)").center();
    slow_click(&mut h, floor);
    let sel = h.state().selected().clone();
    let node = h.state().doc.node(&sel).unwrap().clone();
    assert_eq!(node["type"], "plane");
    h.event(egui::Event::Copy);
    h.run_steps(1);
    let copied = h
        .output()
        .platform_output
        .commands
        .iter()
        .find_map(|c| match c {
            egui::OutputCommand::CopyText(t) => Some(t.clone()),
            _ => None,
        })
        .expect("Copy put text on the clipboard");
    let parsed: serde_json::Value = serde_json::from_str(&copied).unwrap();
    assert_eq!(parsed, node, "the clipboard holds the node's JSON");
    let count = h.state().doc.scene().root.count();
    h.event(egui::Event::Paste(copied.clone()));
    h.run_steps(2);
    let pasted = h.state().selected().clone();
    assert_ne!(pasted, sel, "the pasted node is selected");
    assert_eq!(h.state().doc.node(&pasted).unwrap(), &node);
    assert_eq!(h.state().doc.scene().root.count(), count + 1);
    h.event(egui::Event::Paste(
        r#"{"type": "sphere", "radius": -1}"#.into(),
    ));
    h.run_steps(2);
    assert_eq!(
        h.state().doc.scene().root.count(),
        count + 1,
        "nothing inserted"
    );
    // The status bar shows the parser's message.
    h.get_by_label_contains("clipboard: node.radius: must be > 0");
    h.event(egui::Event::Paste("not json".into()));
    h.run_steps(2);
    h.get_by_label_contains("clipboard: not JSON");
    h.event(egui::Event::Cut);
    h.run_steps(2);
    assert_eq!(
        h.state().doc.scene().root.count(),
        count,
        "cut removed the pasted node"
    );
    let floor = row(&h, "floor (plane)").center();
    slow_click(&mut h, floor);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::D);
    h.run_steps(2);
    assert_eq!(
        h.state().doc.scene().root.count(),
        count + 1,
        "Ctrl+D duplicated"
    );
}

/// Convert from the tree's menu: the head sphere becomes a box with its name and colour.
#[test]
fn convert_a_sphere_to_a_box_through_the_menu() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    let head = row(&h, "head (sphere)").center();
    slow_click(&mut h, head);
    let sel = h.state().selected().clone();
    let before = h.state().doc.node(&sel).unwrap().clone();
    h.get_by_label("Convert").click();
    h.run_steps(2);
    h.get_by_label("Primitives").click();
    h.run_steps(2);
    // The menu's entry, not the tree's "box" row further down.
    h.get_all_by_label("box")
        .min_by(|a, b| a.rect().min.y.total_cmp(&b.rect().min.y))
        .unwrap()
        .click();
    h.run_steps(3);
    let after = h.state().doc.node(&sel).unwrap();
    assert_eq!(after["type"], "box");
    assert_eq!(after["name"], before["name"]);
    assert_eq!(after["color"], before["color"]);
    h.get_by_label("head (box)");
}

/// A click as a person makes it: press, hold for a few frames, release.
fn slow_click(h: &mut Harness<'static, App>, pos: egui::Pos2) {
    click_with(h, pos, egui::Modifiers::NONE);
}

/// A held click with `modifiers` down (Ctrl-click, Shift-click).
fn click_with(h: &mut Harness<'static, App>, pos: egui::Pos2, modifiers: egui::Modifiers) {
    h.hover_at(pos);
    h.run_steps(1);
    h.event(egui::Event::PointerButton {
        pos,
        button: egui::PointerButton::Primary,
        pressed: true,
        modifiers,
    });
    h.run_steps(9);
    h.event(egui::Event::PointerButton {
        pos,
        button: egui::PointerButton::Primary,
        pressed: false,
        modifiers,
    });
    h.run_steps(2);
}

/// A scene of a sphere `ball`, a box `crate` under a transform and a torus `ring`.
fn three_objects() -> zeno::scene::Scene {
    let v = json!({"format": "zeno-scene", "version": 1,
    "camera": {"eye": [0, 1, 5], "target": [0, 0, 0], "up": [0, 1, 0]},
    "root": {"type": "union", "name": "scene", "children": [
        {"type": "sphere", "radius": 0.5, "name": "ball"},
        {"type": "transform", "translate": [1.2, 0, 0], "name": "crate",
         "child": {"type": "box", "half_extents": [0.4, 0.4, 0.4]}},
        {"type": "torus", "major_radius": 0.5, "minor_radius": 0.1, "name": "ring"}
    ]}});
    zeno::scene::from_json_value(&v, "three").unwrap()
}

/// Ctrl-click two rows, then Combine > Smooth union: both move under one blend in the
/// first's place, in one undo step; Shift-click selects the siblings in between.
#[test]
fn multi_select_and_smooth_union_in_two_clicks() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness_on(three_objects(), egui::vec2(1100.0, 700.0), |_| {}) else {
        return;
    };
    h.run_steps(2);
    let ball = row(&h, "ball (sphere)").center();
    slow_click(&mut h, ball);
    let crate_row = row(&h, "crate (transform)").center();
    click_with(&mut h, crate_row, egui::Modifiers::COMMAND);
    assert_eq!(h.state().selection().len(), 2, "Ctrl-click added the crate");
    let undo_before = h.state().doc.value().clone();
    h.get_by_label("Combine").click();
    h.run_steps(2);
    h.get_by_label("Smooth union").click();
    h.run_steps(3);
    let root = h.state().doc.root().clone();
    let kids = root["children"].as_array().unwrap();
    assert_eq!(kids.len(), 2, "{root}");
    assert_eq!(kids[0]["type"], "blend");
    assert_eq!(kids[0]["op"], "union");
    assert_eq!(kids[0]["children"][0]["name"], "ball");
    assert_eq!(kids[0]["children"][1]["name"], "crate");
    assert!(kids[0]["radius"].as_f64().unwrap() > 0.0);
    assert_eq!(kids[1]["name"], "ring");
    assert_eq!(
        zeno::document::json_path(h.state().selected()),
        "root.children[0]"
    );
    // The blend is selected: its radius is in the inspector at once.
    h.get_by_label("radius");
    h.state_mut().doc.undo();
    assert_eq!(h.state().doc.value(), &undo_before, "one undo step");
    h.run_steps(2);
    // Shift-click from the ball to the ring selects all three.
    let ball = row(&h, "ball (sphere)").center();
    slow_click(&mut h, ball);
    let ring = row(&h, "ring (torus)").center();
    click_with(&mut h, ring, egui::Modifiers::SHIFT);
    assert_eq!(h.state().selection().len(), 3);
    assert_eq!(
        zeno::document::json_path(h.state().selected()),
        "root.children[2]"
    );
    h.get_by_label("Combine").click();
    h.run_steps(2);
    h.get_by_label("Subtract").click();
    h.run_steps(3);
    let root = h.state().doc.root();
    assert_eq!(root["children"].as_array().unwrap().len(), 1);
    assert_eq!(root["children"][0]["type"], "difference");
    assert_eq!(
        root["children"][0]["children"][0]["name"], "ball",
        "the first minus the rest"
    );
    // Delete removes every selected node, in one step.
    h.state_mut().doc.undo();
    h.run_steps(2);
    let ball = row(&h, "ball (sphere)").center();
    slow_click(&mut h, ball);
    let ring = row(&h, "ring (torus)").center();
    click_with(&mut h, ring, egui::Modifiers::COMMAND);
    h.key_press(egui::Key::Delete);
    h.run_steps(2);
    let kids = h.state().doc.root()["children"].as_array().unwrap().clone();
    assert_eq!(kids.len(), 1, "{kids:?}");
    assert_eq!(kids[0]["name"], "crate");
    h.state_mut().doc.undo();
    assert_eq!(
        h.state().doc.root()["children"].as_array().unwrap().len(),
        3
    );
}

fn row(h: &Harness<'static, App>, label: &str) -> egui::Rect {
    use egui_kittest::kittest::Queryable;
    h.get_by_label(label).rect()
}

/// A click on a tree row selects it (root, group, transform, leaf alike); the inspector
/// shows that node, and the document never changes.
#[test]
fn clicking_tree_rows_selects_every_kind_of_node() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    let before = h.state().doc.value().clone();
    for (label, path, kind) in [
        ("sculpture (blend)", "root.children[1]", "blend"),
        ("floor (plane)", "root.children[0]", "plane"),
        ("rock (transform)", "root.children[2]", "transform"),
        ("scene (union)", "root", "union"),
        (
            "head (sphere)",
            "root.children[1].children[1].child",
            "sphere",
        ),
    ] {
        // Both a quick click (press and release in one frame) and a held one select.
        for quick in [true, false] {
            h.state_mut().select(vec![Step::Children(3)]);
            h.run_steps(1);
            if quick {
                h.get_by_label(label).click();
                h.run_steps(2);
            } else {
                let c = row(&h, label).center();
                slow_click(&mut h, c);
            }
            let sel = h.state().selected().clone();
            assert_eq!(
                zeno::document::json_path(&sel),
                path,
                "{label} (quick: {quick})"
            );
            h.get_by_label(&format!("{kind} at {path}"));
        }
    }
    assert_eq!(
        h.state().doc.value(),
        &before,
        "clicks never change the document"
    );
    assert!(!h.state().doc.dirty);
    assert!(!h.state().doc.can_undo());
}

/// A drag of several pixels onto a union moves the node into it, in one undo step; a drag
/// dropped onto the node itself does nothing.
#[test]
fn dragging_a_row_onto_a_union_reparents_it() {
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    let drag = |h: &mut Harness<'static, App>, from: egui::Pos2, to: egui::Pos2| {
        h.hover_at(from);
        h.run_steps(1);
        h.event(egui::Event::PointerButton {
            pos: from,
            button: egui::PointerButton::Primary,
            pressed: true,
            modifiers: egui::Modifiers::NONE,
        });
        h.run_steps(1);
        for i in 1..=8 {
            h.hover_at(from + (to - from) * (i as f32 / 8.0));
            h.run_steps(1);
        }
        h.event(egui::Event::PointerButton {
            pos: to,
            button: egui::PointerButton::Primary,
            pressed: false,
            modifiers: egui::Modifiers::NONE,
        });
        h.run_steps(2);
    };
    // Onto itself (a few pixels along its own row): nothing changes.
    let floor = row(&h, "floor (plane)");
    let before = h.state().doc.value().clone();
    drag(
        &mut h,
        floor.center(),
        floor.center() + egui::vec2(20.0, 0.0),
    );
    assert_eq!(h.state().doc.value(), &before);
    // The floor onto the carved cube (a difference): it becomes its last child.
    let floor = row(&h, "floor (plane)").center();
    let target = row(&h, "carved cube (difference)").center();
    drag(&mut h, floor, target);
    let doc = &h.state().doc;
    assert!(doc.problem.is_none(), "{:?}", doc.problem);
    let cube = doc
        .node(&[Step::Children(2)])
        .expect("the cube moved up one");
    assert_eq!(cube["name"], "carved cube");
    assert_eq!(cube["children"][2]["name"], "floor");
    assert_eq!(doc.root()["children"].as_array().unwrap().len(), 3);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(2);
    assert_eq!(h.state().doc.value(), &before, "one undo step");
}

/// File > New gives the empty scene: a ground plane under one key light.
#[test]
fn new_gives_an_empty_scene() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    h.get_by_label("File").click();
    h.run_steps(2);
    h.get_by_label("New (Ctrl+N)").click();
    h.run_steps(3);
    let doc = &h.state().doc;
    let root = doc.root();
    assert_eq!(root["type"], "union");
    let kids = root["children"].as_array().unwrap();
    assert_eq!(kids.len(), 1);
    assert_eq!(kids[0]["type"], "plane");
    assert_eq!(doc.scene().lights().len(), 1);
    assert!(!doc.dirty);
    assert_eq!(doc.display_name(), "untitled");
}

/// Renaming in the tree: double-click the row, type, Enter; one undo step.
#[test]
fn double_click_renames_a_node() {
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    let r = row(&h, "floor (plane)").center();
    h.hover_at(r);
    h.run_steps(1);
    for _ in 0..2 {
        for pressed in [true, false] {
            h.event(egui::Event::PointerButton {
                pos: r,
                button: egui::PointerButton::Primary,
                pressed,
                modifiers: egui::Modifiers::NONE,
            });
        }
        h.run_steps(1);
    }
    h.run_steps(2);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.event(egui::Event::Text("ground".into()));
    h.key_press(egui::Key::Enter);
    h.run_steps(3);
    assert_eq!(h.state().doc.root()["children"][0]["name"], "ground");
    row(&h, "ground (plane)");
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(2);
    assert_eq!(h.state().doc.root()["children"][0]["name"], "floor");
}

/// The editor opens the scene a zeno PNG carries, and Save does not overwrite the PNG.
#[test]
fn an_exported_png_opens_its_scene() {
    let scene = sphere_scene();
    let png = zeno::export::png::encode_frame(
        2,
        1,
        &[[0.5; 3]; 2],
        &[1.0; 2],
        [0.0; 3],
        &zeno::export::png::PngOptions {
            bit_depth: 8,
            transparent: false,
            scene_json: Some(zeno::scene::to_json_string(&scene)),
        },
    )
    .unwrap();
    let dir = std::env::temp_dir().join(format!("zeno-editor-png-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("exported.png");
    std::fs::write(&path, png).unwrap();
    let doc = Document::open(&path).unwrap();
    assert_eq!(doc.scene(), &scene);
    assert!(doc.path.is_none(), "Save must not write JSON over the PNG");
    assert_eq!(doc.suggested_path(), dir.join("exported.json"));
    let Some(mut h) = harness_on(doc.scene().clone(), egui::vec2(900.0, 520.0), |_| {}) else {
        std::fs::remove_dir_all(&dir).ok();
        return;
    };
    h.run_steps(2);
    assert_eq!(h.state().doc.root()["type"], "sphere");
    std::fs::remove_dir_all(&dir).ok();
}

/// The viewport's pipelines (the image copy, the blit) and the preview renderer build on GL
/// without a validation error: GL's fragment stages have no storage buffers, and the blit
/// that read one made the editor panic there. Skipped where no GL adapter exists (GL needs
/// EGL and a Mesa driver: CI installs them).
#[test]
fn the_viewport_builds_on_gl() {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    desc.backends = wgpu::Backends::GL;
    let instance = wgpu::Instance::new(desc);
    let adapter = match pollster::block_on(instance.request_adapter(&Default::default())) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("no GL adapter ({e}): skipped");
            return;
        }
    };
    let ctx = match zeno::gpu::GpuContext::from_adapter(adapter) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("GL adapter unusable for the preview ({e}): skipped");
            return;
        }
    };
    eprintln!("GL adapter: {}", ctx.describe());
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
    let _res = zeno::ui::viewport::ViewportResources::with_context(
        &ctx,
        wgpu::TextureFormat::Rgba8UnormSrgb,
    );
    let err = pollster::block_on(scope.pop());
    assert!(err.is_none(), "{err:?}");
}

/// The inspector's text fields are wide enough for a name (the root's was cut to "scen").
#[test]
fn name_fields_show_whole_names() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness() else { return };
    h.run_steps(3);
    let field = h.get_by_role_and_label(egui::accesskit::Role::TextInput, "name");
    let w = field.rect().width();
    assert!(w >= 120.0, "the name field is {w} points wide");
}

/// The colour picker opens and draws every symbol it uses (the copy button's glyph was
/// missing: egui panics on a missing glyph in tests, and showed a box on screen).
#[test]
fn the_colour_picker_draws_every_glyph() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness_on(sphere_scene(), egui::vec2(900.0, 620.0), |_| {}) else {
        return;
    };
    h.run_steps(2);
    h.get_by_label("color").click();
    h.run_steps(3);
    h.render().expect("the open picker renders");
}

/// A pick in the viewport opens the tree down to the picked node: its row, collapsed away
/// eight levels deep before, is shown afterwards.
#[test]
fn picking_opens_the_tree_at_the_node() {
    use egui_kittest::kittest::Queryable;
    let mut node = json!({"type": "sphere", "name": "deep", "radius": 1.0});
    for _ in 0..8 {
        node = json!({"type": "transform", "translate": [0, 0, 0], "child": node});
    }
    let doc = json!({
        "format": "zeno-scene", "version": 1,
        "camera": {"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0]},
        "root": node,
    });
    let scene = zeno::scene::from_json_str(&doc.to_string(), "deep.json").unwrap();
    let Some(mut h) = harness_on(scene, egui::vec2(900.0, 520.0), |_| {}) else {
        return;
    };
    h.run_steps(2);
    assert!(
        h.query_by_label("deep (sphere)").is_none(),
        "rows this deep start collapsed"
    );
    let (rect, _) = h.state().viewport_rect.expect("the viewport was laid out");
    // Alt-click reaches the primitive in one click.
    h.hover_at(rect.center());
    h.run_steps(1);
    for pressed in [true, false] {
        h.event(egui::Event::PointerButton {
            pos: rect.center(),
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::ALT,
        });
    }
    h.run_steps(3);
    assert_eq!(h.state().selected().len(), 8, "the sphere is picked");
    h.get_by_label("deep (sphere)");
}

/// Drags from `from` by `by` points in `steps` pointer moves, with `modifiers` held.
fn drag_with(
    h: &mut Harness<'static, App>,
    from: egui::Pos2,
    by: egui::Vec2,
    steps: usize,
    modifiers: egui::Modifiers,
) {
    h.hover_at(from);
    h.run_steps(1);
    h.event(egui::Event::ModifiersChanged(modifiers));
    h.event(egui::Event::PointerButton {
        pos: from,
        button: egui::PointerButton::Primary,
        pressed: true,
        modifiers,
    });
    h.run_steps(2);
    for k in 1..=steps {
        h.event(egui::Event::PointerMoved(
            from + by * (k as f32 / steps as f32),
        ));
        h.run_steps(1);
    }
    h.event(egui::Event::PointerButton {
        pos: from + by,
        button: egui::PointerButton::Primary,
        pressed: false,
        modifiers,
    });
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::NONE));
    h.run_steps(2);
}

/// The viewport's camera as the gizmo sees it.
fn gizmo_view(h: &Harness<'static, App>) -> zeno::ui::gizmo::View {
    let (rect, size) = h.state().viewport_rect.unwrap();
    zeno::ui::gizmo::View {
        cam: zeno::trace::RayCamera::new(&h.state().orbit.camera(), size[0], size[1]),
        rect,
    }
}

/// Dragging the gizmo's x arrow moves the selected object by the pointer's motion projected
/// onto the axis, in one undo step; with Ctrl the move snaps to 0.1; Esc cancels a drag; a
/// bare primitive gets a transform inserted by its first drag.
#[test]
fn gizmo_drags_move_rotate_and_scale_the_selection() {
    use glam::DVec3;
    let Some(mut h) = harness_on(three_objects(), egui::vec2(1100.0, 700.0), |_| {}) else {
        return;
    };
    h.run_steps(2);
    let crate_row = row(&h, "crate (transform)").center();
    slow_click(&mut h, crate_row);
    let tx = |h: &Harness<'static, App>| h.state().doc.root()["children"][1]["translate"].clone();
    let v = gizmo_view(&h);
    let centre = DVec3::new(1.2, 0.0, 0.0);
    let upp = v.units_per_point(centre);
    // The x arrow, 60 % of its 90-point length out from the centre.
    let grab = v.project(centre + DVec3::X * 54.0 * upp).unwrap();
    let undo_depth = |h: &Harness<'static, App>| h.state().doc.history_len();
    let depth = undo_depth(&h);
    drag_with(
        &mut h,
        grab,
        egui::vec2(-80.0, 3.0),
        8,
        egui::Modifiers::NONE,
    );
    let x = tx(&h)[0].as_f64().unwrap();
    // The arrow lies at constant depth (the camera's right is x): 80 points are 80 upp.
    let want = 1.2 - 80.0 * upp;
    assert!(
        ((x - 1.2) / (want - 1.2) - 1.0).abs() < 0.02,
        "moved to {x}, expected {want}"
    );
    assert_eq!(tx(&h)[1], 0.0);
    assert_eq!(
        undo_depth(&h),
        depth + 1,
        "one undo step for the whole drag"
    );

    // Ctrl snaps the move to multiples of 0.1.
    let grab = v
        .project(DVec3::new(x, 0.0, 0.0) + DVec3::X * 54.0 * upp)
        .unwrap();
    drag_with(
        &mut h,
        grab,
        egui::vec2(-47.0, 0.0),
        5,
        egui::Modifiers::COMMAND,
    );
    let x2 = tx(&h)[0].as_f64().unwrap();
    let moved = x2 - x;
    assert!(
        ((moved / 0.1) - (moved / 0.1).round()).abs() < 1e-6,
        "snapped: {moved}"
    );
    assert!((moved + 47.0 * upp).abs() <= 0.05 + 1e-9, "{moved}");

    // Esc during a drag puts everything back, with nothing to undo or redo.
    let before = h.state().doc.value().clone();
    let grab = v
        .project(DVec3::new(x2, 0.0, 0.0) + DVec3::X * 54.0 * upp)
        .unwrap();
    h.hover_at(grab);
    h.run_steps(1);
    h.event(egui::Event::PointerButton {
        pos: grab,
        button: egui::PointerButton::Primary,
        pressed: true,
        modifiers: egui::Modifiers::NONE,
    });
    h.run_steps(1);
    for k in 1..=4 {
        h.event(egui::Event::PointerMoved(
            grab + egui::vec2(15.0 * k as f32, 0.0),
        ));
        h.run_steps(1);
    }
    assert_ne!(h.state().doc.value(), &before, "the drag moved it");
    h.key_press(egui::Key::Escape);
    h.run_steps(1);
    h.event(egui::Event::PointerMoved(grab + egui::vec2(90.0, 0.0)));
    h.run_steps(1);
    h.event(egui::Event::PointerButton {
        pos: grab + egui::vec2(90.0, 0.0),
        button: egui::PointerButton::Primary,
        pressed: false,
        modifiers: egui::Modifiers::NONE,
    });
    h.run_steps(2);
    assert_eq!(h.state().doc.value(), &before, "Esc cancelled the drag");
    assert!(!h.state().doc.can_redo());

    // R, then a drag of the centre square outward: uniform scale on the transform.
    h.key_press(egui::Key::R);
    h.run_steps(1);
    // The panels beside the viewport may have changed width: the view as it is now.
    let v = gizmo_view(&h);
    let c = v.project(DVec3::new(x2, 0.0, 0.0)).unwrap();
    // The box has per-axis sizes: its axes stretch, the centre scales it all.
    drag_with(
        &mut h,
        c + egui::vec2(4.0, 0.0),
        egui::vec2(36.0, 0.0),
        4,
        egui::Modifiers::NONE,
    );
    let s = h.state().doc.root()["children"][1]["scale"]
        .as_f64()
        .unwrap();
    assert!((s - 10.0).abs() < 0.6, "40 / 4 points from the centre: {s}");
    h.state_mut().doc.undo();
    h.run_steps(1);

    // E and the ball: its first drag wraps it in a transform (one step) and turns it.
    h.key_press(egui::Key::E);
    h.run_steps(1);
    let ball = row(&h, "ball (sphere)").center();
    slow_click(&mut h, ball);
    let v = gizmo_view(&h);
    let size = 90.0 * v.units_per_point(DVec3::ZERO);
    // The z ring (facing the viewer) at 45 degrees (where no other ring passes), dragged
    // up and around.
    let on_ring = v
        .project((DVec3::X + DVec3::Y) * (size / 2f64.sqrt()))
        .unwrap();
    let depth = undo_depth(&h);
    drag_with(
        &mut h,
        on_ring,
        egui::vec2(-30.0, -60.0),
        6,
        egui::Modifiers::COMMAND,
    );
    let t = h.state().doc.root()["children"][0].clone();
    assert_eq!(t["type"], "transform", "{t}");
    assert_eq!(t["child"]["name"], "ball");
    let rz = t["rotate"][2].as_f64().unwrap();
    assert!(
        rz > 0.0 && (rz / 15.0 - (rz / 15.0).round()).abs() < 1e-6,
        "{rz}"
    );
    assert_eq!(undo_depth(&h), depth + 1);
    assert_eq!(
        zeno::document::json_path(h.state().selected()),
        "root.children[0].child"
    );
}

/// The selection's subtree and the hovered tree row's node reach the preview as program
/// index ranges: a leaf's is its one index, a group's covers its descendants, the whole
/// scene (the root) is not tinted.
#[test]
fn selection_and_hovered_rows_are_highlighted() {
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    assert_eq!(
        &h.state_mut().highlight()[..2],
        &[0, 0],
        "the root: no tint"
    );
    let ring = row(&h, "ring (torus)").center();
    slow_click(&mut h, ring);
    let prog = h.state().program();
    let [lo, hi, ..] = h.state_mut().highlight();
    assert_eq!(hi, lo + 1);
    assert_eq!(prog.nodes[lo as usize].type_name, "torus");
    let sculpture = row(&h, "sculpture (blend)").center();
    h.hover_at(sculpture);
    h.run_steps(2);
    let [_, _, a, b] = h.state_mut().highlight();
    assert_eq!(prog.nodes[a as usize].type_name, "blend");
    let kinds: Vec<&str> = (a..b).map(|i| prog.nodes[i as usize].type_name).collect();
    for k in ["box", "sphere", "torus", "twist"] {
        assert!(kinds.contains(&k), "{k} in the sculpture's range {kinds:?}");
    }
    assert!(
        (lo..hi).all(|i| (a..b).contains(&i)),
        "the ring is part of it"
    );
    // Ctrl-click the rock: it becomes the primary selection, and the ring stays highlighted
    // beside it (the walkthrough saw only the last one tinted).
    let rock = row(&h, "rock (transform)").center();
    click_with(&mut h, rock, egui::Modifiers::COMMAND);
    let [rl, rh, ..] = h.state_mut().highlight();
    assert_eq!(prog.nodes[rl as usize].type_name, "transform");
    assert!(rh > rl + 1, "the rock's subtree");
    assert_eq!(
        h.state_mut().more_selected(),
        vec![[lo, hi]],
        "the ring too"
    );
}

/// Orbiting does not take the camera under the default scene's floor: a long upward drag in
/// the viewport (which lowers the eye) stops a hundredth of the distance above it, and a
/// downward drag then raises it again.
#[test]
fn orbiting_stops_above_the_floor() {
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    let (rect, _) = h.state().viewport_rect.expect("the viewport was laid out");
    let floor = -0.5;
    let start = h.state().orbit.camera().eye.y;
    assert!(start > floor);
    drag_with(
        &mut h,
        rect.center() + egui::vec2(0.0, 150.0),
        egui::vec2(0.0, -300.0),
        12,
        egui::Modifiers::NONE,
    );
    let o = h.state().orbit.clone();
    let eye = o.camera().eye.y;
    assert!(eye >= floor, "the eye went under the floor: {eye}");
    assert!(
        (eye - (floor + 0.01 * o.distance)).abs() < 1e-9,
        "it stops at the floor: {eye}"
    );
    drag_with(
        &mut h,
        rect.center(),
        egui::vec2(0.0, 100.0),
        5,
        egui::Modifiers::NONE,
    );
    assert!(
        h.state().orbit.camera().eye.y > eye + 0.1,
        "and rises again"
    );
}

/// The triangles of the STL at `path`, which must be a closed, manifold, outward mesh.
fn closed_triangles(path: &std::path::Path) -> usize {
    let (vertices, tris) = read_stl(path);
    let c = zeno::mesh::check::check(&vertices, &tris);
    assert!(
        c.closed && c.manifold && c.oriented && c.volume > 0.0,
        "{}: {c:?}",
        path.display()
    );
    tris.len()
}

/// An STL file's vertices and triangles.
fn read_stl(path: &std::path::Path) -> (Vec<glam::DVec3>, Vec<[u32; 3]>) {
    let mut f = std::fs::File::open(path).expect("the mesh file");
    let stl = stl_io::read_stl(&mut f).expect("an STL");
    let vertices = (stl.vertices.iter())
        .map(|v| glam::DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64))
        .collect();
    let tris = (stl.faces.iter())
        .map(|f| f.vertices.map(|i| i as u32))
        .collect();
    (vertices, tris)
}

/// In the open mesh tab: types `out` as the mesh file, exports, and waits up to `tries`
/// frames (20 ms apart) for the status bar to say `says`.
fn export_mesh_to(
    h: &mut Harness<'static, App>,
    out: &std::path::Path,
    says: &str,
    tries: u32,
) -> bool {
    use egui_kittest::kittest::{NodeT, Queryable};
    h.get_by_role_and_label(egui::accesskit::Role::TextInput, "mesh file")
        .click();
    h.run_steps(2);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.event(egui::Event::Text(out.display().to_string()));
    h.run_steps(2);
    h.get_by_label("Export the mesh").click();
    let name = out.file_name().unwrap().to_string_lossy();
    for _ in 0..tries {
        h.run_steps(1);
        // The status bar names this export's file: an earlier export's words do not count.
        let status = h
            .query_by_label_contains(&format!("exported {name}:"))
            .and_then(|n| n.accesskit_node().value());
        if status.is_some_and(|s| s.contains(says)) {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    false
}

/// File > Export mesh...: the mesh tab writes the file off the UI thread, and the status
/// bar says so; the file is a closed, manifold mesh of the scene, adaptive and simplified by
/// default; with "fewer triangles" unticked at least twice the triangles, and with
/// "adaptive" unticked too at least twice that again.
#[test]
fn the_export_dialog_writes_a_closed_mesh() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness_on(sphere_scene(), egui::vec2(1000.0, 600.0), |_| {}) else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("zeno-editor-mesh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("sphere.stl");
    h.run_steps(2);
    h.get_by_label("File").click();
    h.run_steps(2);
    h.get_by_label("Export mesh...").click();
    h.run_steps(3);
    // By default adaptive and simplified: the status bar says from how many triangles.
    assert!(
        export_mesh_to(&mut h, &out, "before simplifying", 1500),
        "the status bar reports the export"
    );
    let simplified = closed_triangles(&out);
    assert!(
        h.query_by_label_contains("adaptive, 16 to 128 cells")
            .is_some(),
        "the status bar says the mesh is adaptive"
    );
    // Unticked, the mesher's own triangles: at least twice as many, as closed.
    let out = dir.join("sphere-adaptive.stl");
    h.get_by_label("fewer triangles (simplify)").click();
    assert!(
        export_mesh_to(&mut h, &out, "adaptive, 16 to 128 cells", 600),
        "the status bar reports the unsimplified export"
    );
    assert!(
        h.query_by_label_contains("before simplifying").is_none(),
        "the status bar says nothing of simplifying"
    );
    let adaptive = closed_triangles(&out);
    assert!(
        2 * simplified <= adaptive,
        "{simplified} triangles simplified, {adaptive} not"
    );
    // Adaptive unticked too, the grid is uniform: more triangles, as closed.
    let out = dir.join("sphere-uniform.stl");
    h.get_by_label("adaptive (fine cells only where needed)")
        .click();
    assert!(
        export_mesh_to(&mut h, &out, "manifold, 128 cells", 600),
        "the status bar reports the uniform export"
    );
    let uniform = closed_triangles(&out);
    assert!(
        2 * adaptive <= uniform,
        "{adaptive} triangles adaptive, {uniform} uniform"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// F frames the selection where it is in the world: the ring of the default scene sits in a
/// transform 1.08 above the origin, its own bound centred in its own space.
#[test]
fn frame_selection_looks_at_the_node_where_its_transforms_place_it() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    h.get_by_label("ring (torus)").click();
    h.run_steps(2);
    h.key_press(egui::Key::F);
    h.run_steps(2);
    let app = h.state();
    assert_eq!(app.doc.node(app.selected()).unwrap()["name"], "ring");
    let target = app.orbit.target;
    assert!(
        (target - glam::DVec3::new(0.0, 1.08, 0.0)).length() < 1e-9,
        "framed at {target}"
    );
    // The ring's bound (major plus minor radius) fills two thirds of the view's height.
    let half = (app.orbit.fov_y.unwrap_or(40.0).to_radians() * 0.5).sin();
    let radius = app.orbit.distance * half / zeno::ui::FRAME_MARGIN;
    assert!((radius - 0.89).abs() < 1e-9, "framed a radius of {radius}");
}

/// File > Open recent: the newest first, once each however it was spelled, ten at most.
#[test]
fn recent_files_keep_the_newest_first_once_each() {
    let dir = std::env::temp_dir().join(format!("zeno-recent-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let files: Vec<_> = (0..12)
        .map(|i| {
            let p = dir.join(format!("s{i}.json"));
            std::fs::write(&p, "{}").unwrap();
            p
        })
        .collect();
    let mut prefs = zeno::ui::Prefs::default();
    for p in &files {
        prefs.remember(p);
    }
    // The same file again, spelled through its folder's parent.
    let name = dir.file_name().unwrap();
    prefs.remember(&dir.join("..").join(name).join("s5.json"));
    let canon = |i: usize| files[i].canonicalize().unwrap();
    assert_eq!(prefs.recent.len(), 10);
    assert_eq!(prefs.recent[0], canon(5));
    assert_eq!(prefs.recent[1], canon(11));
    assert_eq!(prefs.recent.iter().filter(|p| **p == canon(5)).count(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}
