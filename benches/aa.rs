//! Antialiasing: run time against image error for none, cone, ss:2, ss:4, ss:8 and adaptive:4
//! on asset scenes, against a supersampled reference; a table on stdout, a CSV and an SVG plot
//! (time against error, log-log) in target/.
//!
//! Run: `cargo bench --bench aa [-- --size WxH --reference N SCENE ...]`
//! (defaults: 320x180, reference ss:16; the ss:32 at 1280x720 takes hours here).

use std::fmt::Write;
use std::sync::atomic::AtomicBool;
use zeno::compile::compile;
use zeno::export::png::srgb_encode;
use zeno::scene::load_file;
use zeno::trace::{AaMode, Frame, RenderOptions, render};

fn rmse(a: &Frame, b: &Frame) -> f64 {
    let mut se = 0.0;
    for (p, q) in a.color.iter().zip(&b.color) {
        for c in 0..3 {
            se += (srgb_encode(p[c]) as f64 - srgb_encode(q[c]) as f64).powi(2);
        }
    }
    (se / (a.color.len() * 3) as f64).sqrt()
}

fn main() {
    let mut args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let mut take = |flag: &str, default: &str| -> String {
        match args.iter().position(|a| a == flag) {
            Some(i) if i + 1 < args.len() => {
                let v = args.remove(i + 1);
                args.remove(i);
                v
            }
            _ => default.to_string(),
        }
    };
    let size = take("--size", "320x180");
    let reference: u32 = take("--reference", "16").parse().expect("--reference N");
    let (w, h) = size.split_once('x').expect("--size WxH");
    let (w, h): (u32, u32) = (w.parse().expect("width"), h.parse().expect("height"));
    let scenes = if args.is_empty() {
        vec![
            "sphere".to_string(),
            "nine-spheres".into(),
            "tori-blend".into(),
            "creases-cube".into(),
        ]
    } else {
        args
    };
    let modes = [
        AaMode::None,
        AaMode::Cone,
        AaMode::Supersample(2),
        AaMode::Supersample(4),
        AaMode::Supersample(8),
        AaMode::Adaptive(4),
    ];
    let mut csv = String::from("scene,mode,seconds,rmse,psnr_db\n");
    let mut points: Vec<(String, String, f64, f64)> = Vec::new();
    println!("{w}x{h}, reference ss:{reference}");
    println!(
        "{:<14} {:<11} {:>9} {:>8} {:>9} {:>10}",
        "scene", "mode", "seconds", "x none", "rmse", "PSNR dB"
    );
    for name in &scenes {
        let path = format!("{}/assets/scenes/{name}.json", env!("CARGO_MANIFEST_DIR"));
        let scene = load_file(std::path::Path::new(&path)).expect("asset scene");
        let prog = compile(&scene.root, scene.render.max_distance());
        let run = |aa: AaMode| {
            let mut o = RenderOptions::from_scene(&scene);
            o.width = w;
            o.height = h;
            o.aa = aa;
            render(&scene, &prog, &o, &AtomicBool::new(false)).expect("render")
        };
        let truth = run(AaMode::Supersample(reference));
        let mut none_s = 0.0;
        for aa in modes {
            let f = run(aa);
            let secs = f.stats.seconds;
            if aa == AaMode::None {
                none_s = secs;
            }
            let e = rmse(&f, &truth);
            let psnr = 20.0 * (1.0 / e.max(1e-9)).log10();
            println!(
                "{:<14} {:<11} {:>9.3} {:>8.2} {:>9.5} {:>10.2}",
                name,
                aa.to_string(),
                secs,
                secs / none_s,
                e,
                psnr
            );
            let _ = writeln!(csv, "{name},{aa},{secs},{e},{psnr}");
            points.push((name.clone(), aa.to_string(), secs, e));
        }
    }
    let target = concat!(env!("CARGO_MANIFEST_DIR"), "/target");
    let _ = std::fs::create_dir_all(target);
    let _ = std::fs::write(format!("{target}/aa-bench.csv"), &csv);
    let _ = std::fs::write(format!("{target}/aa-bench.svg"), svg(&points));
    println!("wrote {target}/aa-bench.csv and {target}/aa-bench.svg");
}

/// A log-log scatter of seconds against RMSE, one colour per scene, labelled by mode.
fn svg(points: &[(String, String, f64, f64)]) -> String {
    let (pw, ph, m) = (720.0, 480.0, 60.0);
    let lx = |v: f64| v.max(1e-6).log10();
    let (x0, x1) = points.iter().fold((f64::MAX, f64::MIN), |(a, b), p| {
        (a.min(lx(p.2)), b.max(lx(p.2)))
    });
    let (y0, y1) = points.iter().fold((f64::MAX, f64::MIN), |(a, b), p| {
        (a.min(lx(p.3)), b.max(lx(p.3)))
    });
    let sx = |v: f64| m + (lx(v) - x0) / (x1 - x0).max(1e-9) * (pw - 2.0 * m);
    let sy = |v: f64| ph - m - (lx(v) - y0) / (y1 - y0).max(1e-9) * (ph - 2.0 * m);
    let colours = [
        "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
    ];
    let mut scenes: Vec<&String> = points.iter().map(|p| &p.0).collect();
    scenes.dedup();
    let mut s = format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{pw}' height='{ph}' font-family='sans-serif' font-size='11'>\n<rect width='100%' height='100%' fill='white'/>\n<line x1='{m}' y1='{}' x2='{}' y2='{}' stroke='black'/>\n<line x1='{m}' y1='{m}' x2='{m}' y2='{}' stroke='black'/>\n<text x='{}' y='{}' text-anchor='middle'>seconds (log)</text>\n<text x='14' y='{}' transform='rotate(-90 14 {})' text-anchor='middle'>RMSE vs reference (log)</text>\n",
        ph - m,
        pw - m,
        ph - m,
        ph - m,
        pw / 2.0,
        ph - 15.0,
        ph / 2.0,
        ph / 2.0
    );
    for (si, scene) in scenes.iter().enumerate() {
        let c = colours[si % colours.len()];
        let _ = writeln!(
            s,
            "<text x='{}' y='{}' fill='{c}'>{scene}</text>",
            pw - m - 90.0,
            m + 14.0 * si as f64
        );
        for p in points.iter().filter(|p| &p.0 == *scene) {
            let (x, y) = (sx(p.2), sy(p.3));
            let _ = writeln!(
                s,
                "<circle cx='{x:.1}' cy='{y:.1}' r='4' fill='{c}'/><text x='{:.1}' y='{:.1}' fill='{c}'>{}</text>",
                x + 6.0,
                y - 4.0,
                p.1
            );
        }
    }
    s.push_str("</svg>\n");
    s
}
