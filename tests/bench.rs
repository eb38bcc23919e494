//! The benchmark's measures: errors against a reference, Pareto fronts, histograms, and the
//! built-in asset list that `zeno bench` measures without arguments.

use zeno::bench::hart::histogram;
use zeno::bench::plot::pareto_front;
use zeno::bench::{Image, compare};

fn image(depth: &[f32], grey: f32) -> Image {
    Image {
        depth: depth.to_vec(),
        srgb: vec![[grey; 3]; depth.len()],
        steps: vec![1; depth.len()],
    }
}

#[test]
fn compare_measures_depth_in_footprints_flips_and_psnr() {
    let inf = f32::INFINITY;
    let a = image(&[1.0, 2.0, inf, inf], 0.5);
    let same = compare(&a, &a, 0.01);
    assert_eq!(same.hit_disagreement, 0.0);
    assert_eq!(same.depth_max, 0.0);
    assert!(same.psnr.is_infinite());
    // Depth 1 off by 0.001 at pixel angle 0.01: a tenth of a footprint; one flip of four.
    let b = image(&[1.001, 2.0, 3.0, inf], 0.6);
    let e = compare(&a, &b, 0.01);
    assert_eq!(e.hit_disagreement, 0.25);
    assert!((e.depth_max - 0.1).abs() < 1e-4, "{e:?}");
    assert!((e.depth_mean - 0.05).abs() < 1e-4, "{e:?}");
    // A uniform 0.1 difference in sRGB: PSNR = 20 dB.
    assert!((e.psnr - 20.0).abs() < 1e-3, "{e:?}");
}

#[test]
fn pareto_front_keeps_points_no_faster_point_beats() {
    let pts = [(3.0, 1.0), (1.0, 5.0), (2.0, 2.0), (2.5, 3.0), (4.0, 1.5)];
    assert_eq!(pareto_front(&pts), vec![(1.0, 5.0), (2.0, 2.0), (3.0, 1.0)]);
}

#[test]
fn histogram_counts_in_range_only() {
    let c = histogram(&[0.0, 0.24, 0.25, 0.99, 1.0, f64::INFINITY, -1.0], 1.0, 4);
    assert_eq!(c, vec![2, 1, 0, 1]);
}

#[test]
fn every_asset_scene_is_built_in() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes");
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    files.sort();
    let built_in: Vec<String> = zeno::scene::ASSET_SCENES
        .iter()
        .map(|(n, _)| n.to_string())
        .collect();
    assert_eq!(files, built_in);
    for (name, _) in zeno::scene::ASSET_SCENES {
        assert!(zeno::scene::asset_scene(name).is_some(), "{name} parses");
    }
}
