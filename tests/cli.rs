//! The `zeno` binary: outputs as SCENE_FORMAT.md defines them, and bad input refused with exit
//! code 2, a message naming the file, path and rule, and no output file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use zeno::export::npy;

fn zeno(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_zeno"))
        .args(args)
        .output()
        .expect("run zeno")
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("zeno-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn scene_path(name: &str) -> String {
    format!("{}/assets/scenes/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn render_writes_png_and_auxiliary_outputs() {
    let d = tmp("outputs");
    let (png, depth, steps, normal, stats) = (
        d.join("out.png"),
        d.join("depth.npy"),
        d.join("steps.npy"),
        d.join("normal.npy"),
        d.join("stats.json"),
    );
    let o = zeno(&[
        "render",
        &scene_path("nine-spheres.json"),
        "-o",
        s(&png),
        "--width",
        "40",
        "--height",
        "30",
        "--threads",
        "2",
        "--depth",
        s(&depth),
        "--steps",
        s(&steps),
        "--normal",
        s(&normal),
        "--stats",
        s(&stats),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (w, h, rgb) = zeno::export::png::decode_rgb8(&std::fs::read(&png).unwrap()).unwrap();
    assert_eq!((w, h, rgb.len()), (40, 30, 40 * 30 * 3));

    let bytes = std::fs::read(&depth).unwrap();
    let (dtype, shape, data) = npy::decode(&bytes).unwrap();
    assert_eq!((dtype.as_str(), shape), ("<f4", vec![30, 40]));
    let depths: Vec<f32> = data
        .chunks(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert!(depths.iter().all(|d| *d > 0.0 && !d.is_nan()));

    let bytes = std::fs::read(&steps).unwrap();
    let (dtype, shape, data) = npy::decode(&bytes).unwrap();
    assert_eq!((dtype.as_str(), shape), ("<u4", vec![30, 40]));
    let steps: Vec<u32> = data
        .chunks(4)
        .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert!(steps.iter().all(|&s| (1..=512).contains(&s)));

    let bytes = std::fs::read(&normal).unwrap();
    let (dtype, shape, data) = npy::decode(&bytes).unwrap();
    assert_eq!((dtype.as_str(), shape), ("<f4", vec![30, 40, 3]));
    let n: Vec<f32> = data
        .chunks(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    for (px, d) in n.chunks(3).zip(&depths) {
        let len = (px[0] * px[0] + px[1] * px[1] + px[2] * px[2]).sqrt();
        if d.is_finite() {
            assert!((len - 1.0).abs() < 1e-4, "normal length {len}");
        } else {
            assert_eq!(len, 0.0);
        }
    }

    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    for key in [
        "width",
        "height",
        "seconds",
        "primary_rays",
        "distance_evaluations",
        "mean_steps",
        "max_steps",
        "hit_fraction",
        "nonconverged_rays",
        "undecided_rays",
    ] {
        assert!(v.get(key).is_some(), "stats lack {key}");
    }
    assert_eq!(v["primary_rays"], 1200);
    let total: u64 = steps.iter().map(|&s| s as u64).sum();
    assert!((v["mean_steps"].as_f64().unwrap() - total as f64 / 1200.0).abs() < 1e-9);
    assert!(
        v["distance_evaluations"].as_u64().unwrap() > total,
        "shadow rays are counted"
    );
    // No temporary files are left behind.
    let names: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 5, "{names:?}");
}

#[test]
fn render_without_a_scene_uses_the_builtin_default() {
    let d = tmp("default");
    let png = d.join("default.png");
    let o = zeno(&["render", "-o", s(&png), "--width", "32", "--height", "24"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(png.exists());
}

#[test]
fn check_prints_node_count_and_bounds() {
    let o = zeno(&["check", &scene_path("default.json")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(out.contains("18 nodes"), "{out}");
    // The twist's rate 80 degrees per unit on bound_radius 1: k = 1.3963 and the Lipschitz
    // constant (k + √(k² + 4)) / 2 = 1.917717.
    assert!(out.contains("twist: lipschitz 1.917717"), "{out}");
    assert!(
        out.contains("sphere \"head\": lipschitz 1.000000, exact, convex"),
        "{out}"
    );
}

/// Runs a render that must be refused: exit code 2, the expected words, and no output file.
#[track_caller]
fn refused(args: &[&str], out: &Path, words: &[&str]) {
    let o = zeno(args);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    let err = stderr(&o);
    for w in words {
        assert!(err.contains(w), "{args:?}: stderr lacks {w:?}: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "{args:?} wrote {}", out.display());
    if let Some(dir) = out.parent() {
        let left: Vec<_> = std::fs::read_dir(dir)
            .map(|r| r.map(|e| e.unwrap().file_name()).collect())
            .unwrap_or_default();
        assert!(
            left.iter().all(|n| !n.to_string_lossy().contains(".tmp-")),
            "temporary files left: {left:?}"
        );
    }
}

#[test]
fn bad_input_is_refused_with_exit_code_2_and_no_output() {
    let d = tmp("bad");
    let out = d.join("out.png");
    let o = s(&out);
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let malformed = write("malformed.json", "{\"format\": \"zeno-scene\", ");
    refused(
        &["render", s(&malformed), "-o", o],
        &out,
        &["malformed.json", "invalid JSON"],
    );
    let unknown = write(
        "unknown.json",
        r#"{"format": "zeno-scene", "version": 1, "camera": {"eye": [0,0,5], "target": [0,0,0], "up": [0,1,0]},
            "root": {"type": "union", "children": [{"type": "sphere", "radius": 1, "colour": [1,0,0]}]}}"#,
    );
    refused(
        &["render", s(&unknown), "-o", o],
        &out,
        &["unknown.json", "root.children[0].colour", "unknown field"],
    );
    let negative = write(
        "negative.json",
        r#"{"format": "zeno-scene", "version": 1, "camera": {"eye": [0,0,5], "target": [0,0,0], "up": [0,1,0]},
            "root": {"type": "sphere", "radius": -1}}"#,
    );
    refused(
        &["render", s(&negative), "-o", o],
        &out,
        &["negative.json", "root.radius", "> 0"],
    );
    refused(&["check", s(&negative)], &out, &["root.radius"]);
    let missing = d.join("missing.json");
    refused(
        &["render", s(&missing), "-o", o],
        &out,
        &["missing.json", "cannot read"],
    );
    let scene = scene_path("sphere.json");
    refused(
        &["render", &scene, "-o", s(&d.join("no/such/dir/out.png"))],
        &d.join("no/such/dir/out.png"),
        &["does not exist"],
    );
    refused(
        &["render", &scene, "-o", s(&d)],
        &d.join("nothing"),
        &["is a directory"],
    );
    refused(
        &["render", &scene, "-o", o, "--width", "100000"],
        &out,
        &["--width"],
    );
    refused(
        &[
            "render", &scene, "-o", o, "--width", "16000", "--height", "16000",
        ],
        &out,
        &["pixels"],
    );
    refused(
        &["render", &scene, "-o", o, "--epsilon", "0"],
        &out,
        &["--epsilon"],
    );
    refused(
        &["render", &scene, "-o", o, "--max-steps", "0"],
        &out,
        &["--max-steps"],
    );
    refused(&["render", &scene, "-o", o, "--width", "-3"], &out, &[]);
    refused(&["render", &scene, "-o", o, "--bogus"], &out, &[]);
    refused(
        &["render", &scene, "-o", o, "--accel", "prune,warp"],
        &out,
        &["--accel", "unknown acceleration \"warp\""],
    );
    // An unwritable auxiliary output: nothing at all is written, not even the PNG.
    let depth_dir = d.join("depth-is-a-dir.npy");
    std::fs::create_dir_all(&depth_dir).unwrap();
    refused(
        &[
            "render",
            &scene,
            "-o",
            o,
            "--width",
            "8",
            "--height",
            "8",
            "--depth",
            s(&depth_dir),
        ],
        &out,
        &["--depth", "is a directory"],
    );
}

#[cfg(target_os = "linux")]
#[test]
fn a_failed_write_leaves_no_partial_output() {
    // /proc accepts no new files, not even from root: the depth map fails to stage after the
    // PNG was staged, and the PNG must not appear either.
    let d = tmp("partial");
    let out = d.join("out.png");
    refused(
        &[
            "render",
            &scene_path("sphere.json"),
            "-o",
            s(&out),
            "--width",
            "8",
            "--height",
            "8",
            "--depth",
            "/proc/zeno-depth.npy",
        ],
        &out,
        &["/proc/zeno-depth.npy", "cannot write"],
    );
}

#[test]
fn antialiased_transparent_sixteen_bit_output_with_alpha() {
    let d = tmp("aa");
    let (png, alpha) = (d.join("aa.png"), d.join("alpha.npy"));
    let o = zeno(&[
        "render",
        &scene_path("sphere.json"),
        "-o",
        s(&png),
        "--width",
        "48",
        "--height",
        "36",
        "--aa",
        "cone",
        "--alpha",
        s(&alpha),
        "--transparent",
        "--bit-depth",
        "16",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let img = image::load_from_memory(&std::fs::read(&png).unwrap()).unwrap();
    let rgba = match img {
        image::DynamicImage::ImageRgba16(b) => b,
        other => panic!("expected RGBA16, got {:?}", other.color()),
    };
    let bytes = std::fs::read(&alpha).unwrap();
    let (dtype, shape, data) = npy::decode(&bytes).unwrap();
    assert_eq!((dtype.as_str(), shape), ("<f4", vec![36, 48]));
    let a: Vec<f32> = data
        .chunks(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert!(a.iter().all(|x| (0.0..=1.0).contains(x)));
    assert!(
        a.iter().any(|&x| x > 0.0 && x < 1.0),
        "no partially covered pixel"
    );
    for (px, &cov) in rgba.pixels().zip(&a) {
        assert!((px[3] as f32 / 65535.0 - cov).abs() < 1e-4);
    }
}

#[test]
fn a_rendered_png_reopens_the_scene_that_made_it() {
    let d = tmp("reopen");
    let (first, second) = (d.join("first.png"), d.join("second.png"));
    let args = |scene: &str, out: &Path| {
        zeno(&[
            "render",
            scene,
            "-o",
            s(out),
            "--width",
            "40",
            "--height",
            "30",
        ])
    };
    let o = args(&scene_path("tori-blend.json"), &first);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = args(s(&first), &second);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read(&first).unwrap(),
        std::fs::read(&second).unwrap()
    );
    let o = zeno(&["check", s(&first)]);
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).contains("blend"));
    // A PNG from elsewhere carries no scene.
    let plain = d.join("plain.png");
    std::fs::write(
        &plain,
        zeno::export::png::encode_rgb8(1, 1, &[0, 0, 0]).unwrap(),
    )
    .unwrap();
    let out = d.join("never.png");
    refused(
        &["render", s(&plain), "-o", s(&out)],
        &out,
        &["plain.png", "carries no zeno scene"],
    );
}

#[test]
fn bad_antialiasing_options_are_refused() {
    let d = tmp("badaa");
    let out = d.join("out.png");
    let scene = scene_path("sphere.json");
    for (flag, value) in [
        ("--aa", "fancy"),
        ("--aa", "ss:0"),
        ("--aa", "ss:65"),
        ("--aa", "adaptive:x"),
        ("--bit-depth", "12"),
    ] {
        refused(
            &["render", &scene, "-o", s(&out), flag, value],
            &out,
            &[flag],
        );
    }
}

#[test]
fn bench_writes_csv_and_plot_and_reproduces_table2() {
    let d = tmp("bench");
    let (csv, plot, hist) = (d.join("b.csv"), d.join("b.png"), d.join("h.png"));
    let o = zeno(&[
        "bench",
        &scene_path("nine-spheres.json"),
        "--quick",
        "--no-gpu",
        "--repeat",
        "1",
        "--width",
        "32",
        "--height",
        "24",
        "--csv",
        s(&csv),
        "--plot",
        s(&plot),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // none, each acceleration alone, auto: one point each with --quick.
    let configs: Vec<&str> = rows.iter().map(|r| r[col("config")]).collect();
    assert_eq!(
        configs,
        [
            "none",
            "bounds",
            "hierarchy",
            "triangle",
            "convex",
            "relax",
            "prune",
            "segment",
            "tiles",
            "auto"
        ]
    );
    for r in &rows {
        assert_eq!(r.len(), header.len());
        let f = |name: &str| r[col(name)].parse::<f64>().unwrap();
        assert!(f("seconds") > 0.0);
        assert!(f("distance_evals_per_pixel") >= f("mean_steps"));
        // Against a reference with a hundredth of the epsilon, a converged configuration's
        // depths differ by at most the scene's threshold over the cosine of incidence, so
        // the median pixel stays far below one footprint.
        assert!(f("depth_err_mean") < 1.0, "{r:?}");
        assert!(f("hit_disagreement") <= 0.05, "{r:?}");
    }
    let png = std::fs::read(&plot).unwrap();
    let (w, h, _) = zeno::export::png::decode_rgb8(&png).unwrap();
    assert!(w >= 480 && h >= 360);

    let o = zeno(&[
        "bench",
        "--table2",
        "--repeat",
        "1",
        "--width",
        "24",
        "--height",
        "18",
        "--histograms",
        s(&hist),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    for row in [
        "Convexity",
        "Triangle inequality",
        "Both",
        "Bounding spheres",
    ] {
        assert!(out.contains(row), "{out}");
    }
    assert!(zeno::export::png::decode_rgb8(&std::fs::read(&hist).unwrap()).is_ok());
}

#[test]
fn bench_refuses_bad_input_before_writing() {
    let d = tmp("bench-bad");
    let csv = d.join("b.csv");
    refused(
        &[
            "bench",
            "--configs",
            "none;bogus",
            "--csv",
            s(&csv),
            "--no-gpu",
        ],
        &csv,
        &["--configs", "bogus"],
    );
    refused(
        &["bench", s(&d.join("missing.json")), "--csv", s(&csv)],
        &csv,
        &["missing.json"],
    );
}

#[test]
fn gpu_render_refuses_cpu_only_accelerations() {
    let d = tmp("gpu-accel");
    let out = d.join("g.png");
    refused(
        &["gpu-render", "--accel", "bounds,prune", "-o", s(&out)],
        &out,
        &["--accel", "prune", "CPU only"],
    );
    refused(
        &["gpu-render", "--accel", "sideways", "-o", s(&out)],
        &out,
        &["--accel", "sideways"],
    );
}

/// A PNG records how it was rendered (size, antialiasing): rendering it again with no
/// options reproduces it byte for byte.
#[test]
fn a_rendered_png_records_its_settings() {
    let d = tmp("settings");
    let (first, second) = (d.join("first.png"), d.join("second.png"));
    let o = zeno(&[
        "render",
        &scene_path("tori-blend.json"),
        "-o",
        s(&first),
        "--width",
        "36",
        "--height",
        "20",
        "--aa",
        "cone",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = zeno(&["render", s(&first), "-o", s(&second)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("36x20"), "{}", stderr(&o));
    assert_eq!(
        std::fs::read(&first).unwrap(),
        std::fs::read(&second).unwrap(),
        "the same image, antialiased the same way"
    );
    let embedded =
        zeno::export::png::embedded_scene(&std::fs::read(&first).unwrap()).expect("a scene");
    assert!(embedded.contains("\"zeno_render\""), "{embedded}");
    // Whole-file errors name the file and the rule, with no "$" for a path.
    let plain = d.join("plain.png");
    std::fs::write(
        &plain,
        zeno::export::png::encode_rgb8(1, 1, &[0, 0, 0]).unwrap(),
    )
    .unwrap();
    let o = zeno(&["edit", s(&plain)]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("plain.png: this PNG carries no zeno scene"),
        "{e}"
    );
    assert!(!e.contains("$"), "{e}");
}

/// `gpu-render --heatmap --legend` draws the legend into the lower left corner and leaves the
/// rest of the image alone; `--legend` alone is refused.
#[test]
fn gpu_render_draws_the_heat_legend() {
    if zeno::gpu::GpuContext::headless().is_err() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must provide a GPU adapter"
        );
        return;
    }
    let d = tmp("legend");
    let (plain, legend) = (d.join("heat.png"), d.join("legend.png"));
    let run = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "gpu-render",
            &scene_path("sphere.json"),
            "-o",
            s(out),
            "--width",
            "320",
            "--height",
            "240",
            "--heatmap",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        args.extend(extra.iter().map(|a| a.to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = zeno(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        zeno::export::png::decode_rgb8(&std::fs::read(out).unwrap()).unwrap()
    };
    let (w, h, a) = run(&plain, &[]);
    let (_, _, b) = run(&legend, &["--legend"]);
    let differ = |x0: u32, y0: u32, x1: u32, y1: u32| {
        (y0..y1)
            .flat_map(|y| (x0..x1).map(move |x| ((y * w + x) * 3) as usize))
            .filter(|&i| a[i..i + 3] != b[i..i + 3])
            .count()
    };
    assert!(differ(0, h * 3 / 4, w / 2, h) > 500, "the legend is drawn");
    assert_eq!(differ(w / 2, 0, w, h / 2), 0, "nothing else changes");
    let out = d.join("never.png");
    refused(
        &["gpu-render", "--legend", "-o", s(&out)],
        &out,
        &["--legend", "--heatmap"],
    );
}

/// A rendered PNG carries its scene minified and zlib-compressed (iTXt's compression flag):
/// Barbier's molecule, 1,000 blends deep, was 60.5 MB pretty-printed; its chunk is now the
/// compressed minified JSON plus the chunk's framing, under 100 KB, and `zeno render` of the
/// PNG reopens the same document.
#[test]
fn rendered_pngs_carry_their_scene_minified_and_compressed() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/bench/barbier2025-molecule.json"
    );
    if !Path::new(path).exists() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must provide ../shared/bench"
        );
        return;
    }
    let d = tmp("embedded-scene");
    let out = d.join("molecule.png");
    let o = zeno(&[
        "render",
        path,
        "-o",
        s(&out),
        "--width",
        "8",
        "--height",
        "6",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&out).unwrap();
    // The chunk as written: length, type, keyword, flags, stream, CRC.
    let at = bytes
        .windows(4)
        .position(|w| w == b"iTXt")
        .expect("an iTXt chunk");
    let len = u32::from_be_bytes(bytes[at - 4..at].try_into().unwrap()) as usize;
    let data = &bytes[at + 4..at + 4 + len];
    assert!(
        data.starts_with(b"zeno-scene\0\x01\0\0\0"),
        "compressed, zlib"
    );
    let text = zeno::export::png::embedded_scene(&bytes).expect("a scene");
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
    std::io::Write::write_all(&mut z, text.as_bytes()).unwrap();
    let zlib = z.finish().unwrap().len();
    assert!(
        len <= zlib + 16 && len < 100_000,
        "chunk {len} bytes, the compressed JSON {zlib}"
    );
    // Minified: the text is the compact serialisation of the document it parses to, which
    // is the molecule's (with the render settings added).
    let reopened = zeno::scene::from_json_str(&text, "molecule.png").unwrap();
    assert_eq!(text, zeno::scene::to_json_compact(&reopened));
    let original = zeno::scene::load_file(Path::new(path)).unwrap();
    let (a, b) = (
        zeno::scene::to_json_value(&reopened),
        zeno::scene::to_json_value(&original),
    );
    for key in ["root", "camera", "lights", "background"] {
        assert!(a.get(key) == b.get(key), "{key} differs after reopening");
    }
    // And through the command line: rendering the PNG gives the same image.
    let again = d.join("again.png");
    let o = zeno(&[
        "render",
        s(&out),
        "-o",
        s(&again),
        "--width",
        "8",
        "--height",
        "6",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let pixels = |p: &Path| image::open(p).unwrap().to_rgb8().into_raw();
    assert_eq!(pixels(&out), pixels(&again));
}
