//! Small golden images of asset scenes, compared in 8-bit sRGB with a tolerance that absorbs
//! rounding differences between machines but not a changed surface, light or colour.
//! Regenerate deliberately with `ZENO_BLESS=1 cargo test --release --test golden`.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use zeno::compile::compile;
use zeno::export::png;
use zeno::scene::load_file;
use zeno::trace::{RenderOptions, render};

const SCENES: &[&str] = &[
    "sphere",
    "nine-spheres",
    "tori-blend",
    "creases-cube",
    "lava",
    "logo",
    "default",
];

fn render_small(name: &str) -> Vec<u8> {
    let dir = env!("CARGO_MANIFEST_DIR");
    let scene = load_file(&PathBuf::from(format!("{dir}/assets/scenes/{name}.json"))).unwrap();
    let mut opts = RenderOptions::from_scene(&scene);
    opts.width = 80;
    opts.height = 60;
    let prog = compile(&scene.root, opts.max_distance);
    let frame = render(&scene, &prog, &opts, &AtomicBool::new(false)).unwrap();
    png::to_srgb8(&frame.color)
}

#[test]
fn asset_scenes_match_their_golden_images() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let bless = std::env::var_os("ZENO_BLESS").is_some();
    for name in SCENES {
        let got = render_small(name);
        let path = dir.join(format!("{name}.png"));
        if bless {
            std::fs::write(&path, png::encode_rgb8(80, 60, &got).unwrap()).unwrap();
            continue;
        }
        let bytes = std::fs::read(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (bless with ZENO_BLESS=1)", path.display()));
        let (w, h, want) = png::decode_rgb8(&bytes).unwrap();
        assert_eq!((w, h), (80, 60), "{name}");
        let diffs: Vec<i32> = got
            .iter()
            .zip(&want)
            .map(|(a, b)| (*a as i32 - *b as i32).abs())
            .collect();
        let mean = diffs.iter().sum::<i32>() as f64 / diffs.len() as f64;
        let large = diffs.iter().filter(|&&d| d > 8).count() as f64 / diffs.len() as f64;
        assert!(
            mean <= 1.0 && large <= 0.01,
            "{name}: mean difference {mean:.3} / 255, {:.2}% of channels differ by more than 8",
            large * 100.0
        );
    }
}

/// The README's picture is of the built-in default scene as it is now: the scene the PNG
/// carries (zeno embeds it) has the default scene's camera, lights, background and tree.
/// Re-render it with the command under the picture when the default scene changes.
#[test]
fn the_readme_picture_shows_the_default_scene() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/readme/default-scene.png"
    );
    let bytes = std::fs::read(path).expect("the README's picture");
    let text = zeno::export::png::embedded_scene(&bytes).expect("zeno wrote it");
    let shown = zeno::scene::from_json_str(&text, path).unwrap();
    let (a, b) = (
        zeno::scene::to_json_value(&shown),
        zeno::scene::to_json_value(&zeno::scene::default_scene()),
    );
    for key in ["root", "camera", "lights", "background"] {
        assert!(
            a.get(key) == b.get(key),
            "the picture's {key} is not the default scene's"
        );
    }
}
