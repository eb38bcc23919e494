//! `zeno bench`: the sweep of `crate::bench` printed as a table, written as CSV and plotted;
//! Hart's Table 2 and the histograms of Figs. 11 and 12.

use super::{BenchArgs, Failure, bad_input, check_output, check_size, load_scene};
use crate::accel::AccelChoice;
use crate::bench::{self, Config, Device, Row, hart, plot};
use crate::export::atomic;
use crate::gpu::GpuContext;
use crate::scene::{ASSET_SCENES, Scene, from_json_str};
use std::path::Path;

fn io_failure(p: &Path, e: impl std::fmt::Display) -> Failure {
    bad_input(format!("{}: cannot write: {e}", p.display()))
}

pub(super) fn run(a: &BenchArgs) -> Result<(), Failure> {
    check_size(a.width, a.height)?;
    for (p, flag) in [
        (&a.csv, "--csv"),
        (&a.plot, "--plot"),
        (&a.histograms, "--histograms"),
    ] {
        if let Some(p) = p {
            check_output(p, flag)?;
        }
    }
    // Everything is loaded and parsed before anything runs: bad input writes nothing.
    let mut scenes: Vec<(String, Scene)> = Vec::new();
    for p in &a.scenes {
        let name = p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| p.display().to_string());
        scenes.push((name, load_scene(Some(p))?));
    }
    if scenes.is_empty() && !a.table2 && a.histograms.is_none() {
        for (name, json) in ASSET_SCENES {
            let scene = from_json_str(json, &format!("<built-in {name}.json>"))
                .map_err(|e| bad_input(e.to_string()))?;
            scenes.push((name.to_string(), scene));
        }
    }
    let sets: Option<Vec<(String, AccelChoice)>> = match &a.configs {
        Some(list) => Some(
            list.split([' ', ';'])
                .filter(|s| !s.is_empty())
                .map(|s| {
                    AccelChoice::parse(s)
                        .map(|c| (s.to_string(), c))
                        .map_err(|e| bad_input(format!("--configs: {e}")))
                })
                .collect::<Result<_, _>>()?,
        ),
        None => None,
    };

    let mut rows: Vec<Row> = Vec::new();
    if !scenes.is_empty() {
        let gpu = if a.no_gpu {
            None
        } else {
            match GpuContext::headless() {
                Ok(ctx) => {
                    eprintln!("zeno bench: GPU {}", ctx.describe());
                    Some(ctx)
                }
                Err(e) => {
                    eprintln!("zeno bench: no GPU configuration ({e})");
                    None
                }
            }
        };
        println!(
            "{:<18} {:<9} {:<4} {:<26} {:>8} {:>6} {:>9} {:>9} {:>9} {:>7} {:>6} {:>8} {:>9} {:>9} {:>7}",
            "scene",
            "config",
            "dev",
            "accel",
            "epsilon",
            "steps",
            "time s",
            "evals/px",
            "nodes/px",
            "mean",
            "p99",
            "hit dis",
            "depth p99",
            "depth max",
            "PSNR"
        );
        for (name, scene) in &scenes {
            let prog = bench::program(scene);
            let size = bench::Size {
                width: a.width,
                height: a.height,
                repeats: a.repeat,
            };
            let reference = bench::reference(scene, &prog, a.width, a.height);
            let cpu: Vec<(String, crate::accel::Accel)> = match &sets {
                Some(s) => s
                    .iter()
                    .map(|(n, c)| {
                        (
                            n.clone(),
                            c.resolve(&prog, a.width as u64 * a.height as u64),
                        )
                    })
                    .collect(),
                None => bench::cpu_sets(&prog, a.width as u64 * a.height as u64),
            };
            let mut configs: Vec<Config> = cpu
                .iter()
                .flat_map(|(label, accel)| bench::sweep(label, Device::Cpu(*accel), a.quick))
                .collect();
            if gpu.is_some() {
                configs.extend(bench::sweep("gpu", Device::Gpu, a.quick));
            }
            let first = rows.len();
            for cfg in &configs {
                if let Some(r) =
                    bench::measure(name, scene, &prog, cfg, size, &reference, gpu.as_ref())
                {
                    print_row(&r);
                    rows.push(r);
                }
            }
            print_ratios(&rows[first..]);
        }
    }
    if let Some(p) = &a.csv {
        let mut text = String::from(Row::CSV_HEADER);
        text.push('\n');
        for r in &rows {
            text.push_str(&r.csv());
            text.push('\n');
        }
        atomic::write(p, text.as_bytes()).map_err(|e| io_failure(p, e))?;
        eprintln!("zeno bench: wrote {} ({} rows)", p.display(), rows.len());
    }
    if let Some(p) = &a.plot {
        let png = plot::pareto_png(&rows).map_err(|e| io_failure(p, e))?;
        atomic::write(p, &png).map_err(|e| io_failure(p, e))?;
        eprintln!("zeno bench: wrote {}", p.display());
    }
    if a.table2 {
        print_table2(&hart::table2(a.width, a.height, a.repeat));
    }
    if let Some(p) = &a.histograms {
        let samples = hart::step_samples(a.width, a.height);
        let png = plot::histograms_png(&samples).map_err(|e| io_failure(p, e))?;
        atomic::write(p, &png).map_err(|e| io_failure(p, e))?;
        eprintln!(
            "zeno bench: wrote {} (steps: {} unenhanced, {} convex, {} halved)",
            p.display(),
            samples.plain.len(),
            samples.convex.len(),
            samples.halved.len()
        );
    }
    Ok(())
}

fn print_row(r: &Row) {
    println!(
        "{:<18} {:<9} {:<4} {:<26} {:>8.2e} {:>6} {:>9.4} {:>9.1} {:>9.1} {:>7.1} {:>6} {:>8.5} {:>9.4} {:>9.3} {:>7.2}",
        r.scene,
        r.config,
        r.device,
        r.accel,
        r.epsilon,
        r.max_steps,
        r.seconds,
        r.distance_evals,
        r.node_evals,
        r.mean_steps,
        r.p99_steps,
        r.hit_disagreement,
        r.depth_p99,
        r.depth_max,
        r.psnr
    );
}

/// Each configuration against `none` at the scene's own settings, as ratios of one run.
fn print_ratios(rows: &[Row]) {
    let at_scene: Vec<&Row> = rows
        .iter()
        .filter(|r| r.epsilon_scale == 1.0 && r.steps_scale == 1.0)
        .collect();
    let Some(none) = at_scene.iter().find(|r| r.config == "none") else {
        return;
    };
    let parts: Vec<String> = at_scene
        .iter()
        .filter(|r| r.config != "none")
        .map(|r| {
            let nodes = if r.node_evals.is_finite() {
                format!(", {:.2}x nodes", r.node_evals / none.node_evals)
            } else {
                String::new()
            };
            format!("{} {:.2}x time{nodes}", r.config, r.seconds / none.seconds)
        })
        .collect();
    println!("  {} vs none: {}", none.scene, parts.join("; "));
}

fn print_table2(rows: &[hart::Table2Row]) {
    println!(
        "Hart 1996, Table 2 (primary rays only; relative to each scene's None)\n\
         {:<14} {:<20} {:>9} {:>8} {:>9} {:>8} {:>7} {:>7}",
        "scene", "enhancement", "time s", "time %", "nodes/px", "nodes %", "steps", "Hart %"
    );
    for r in rows {
        println!(
            "{:<14} {:<20} {:>9.4} {:>8.1} {:>9.1} {:>8.1} {:>7.2} {:>7.0}",
            r.scene,
            r.enhancement,
            r.seconds,
            r.time_percent,
            r.node_evals,
            r.evals_percent,
            r.mean_steps,
            r.hart_percent
        );
    }
}
