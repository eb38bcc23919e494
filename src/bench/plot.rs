//! The benchmark's pictures (plotters, drawn into a buffer and saved as PNG by `export`):
//! time against image error per scene with each configuration's Pareto front, and the
//! step-size histograms of Hart Figs. 11 and 12.

use super::Row;
use super::hart::{StepSamples, histogram};
use crate::export::legend::{FONT, register_font};
use plotters::prelude::*;

const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Image error of a row: the RMS sRGB difference from the reference (10^(−PSNR/20)),
/// floored so that identical images stay on a log axis.
pub fn image_error(r: &Row) -> f64 {
    10f64.powf(-r.psnr / 20.0).max(1e-5)
}

/// Points of `pts` (time, error) that no faster point beats in error, by time.
pub fn pareto_front(pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut sorted = pts.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut front: Vec<(f64, f64)> = Vec::new();
    for p in sorted {
        if front.last().is_none_or(|l| p.1 < l.1) {
            front.push(p);
        }
    }
    front
}

fn range_log(vals: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = vals
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo.is_finite() {
        // At least a decade, so that a log axis has labels.
        let mid = (lo * hi).sqrt();
        (lo / 1.5).min(mid / 4.0)..(hi * 1.5).max(mid * 4.0)
    } else {
        1e-3..1.0
    }
}

type DrawResult = Result<(), String>;

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Time against image error, one panel per scene, one colour per configuration, a line
/// through each configuration's Pareto front. Returns PNG bytes.
pub fn pareto_png(rows: &[Row]) -> Result<Vec<u8>, String> {
    register_font();
    let mut scenes: Vec<&str> = Vec::new();
    let mut configs: Vec<&str> = Vec::new();
    for r in rows {
        if !scenes.contains(&r.scene.as_str()) {
            scenes.push(&r.scene);
        }
        if !configs.contains(&r.config.as_str()) {
            configs.push(&r.config);
        }
    }
    let cols = scenes.len().clamp(1, 3);
    let grid_rows = scenes.len().div_ceil(cols).max(1);
    let (w, h) = (480 * cols as u32, 360 * grid_rows as u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let panels = root.split_evenly((grid_rows, cols));
        for (scene, area) in scenes.iter().zip(panels.iter()) {
            let mine: Vec<&Row> = rows.iter().filter(|r| r.scene == *scene).collect();
            draw_pareto_panel(area, scene, &mine, &configs)?;
        }
        root.present().map_err(err)?;
    }
    crate::export::png::encode_rgb8(w, h, &buf).map_err(err)
}

fn draw_pareto_panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    scene: &str,
    rows: &[&Row],
    configs: &[&str],
) -> DrawResult {
    let xr = range_log(rows.iter().map(|r| r.seconds));
    let yr = range_log(rows.iter().map(|r| image_error(r)));
    let mut chart = ChartBuilder::on(area)
        .caption(scene, (FONT, 18))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(xr.log_scale(), yr.log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("wall time (s)")
        .y_desc("RMS sRGB error")
        .x_label_formatter(&|v| format!("{v:.3}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style((FONT, 12))
        .draw()
        .map_err(err)?;
    for (k, cfg) in configs.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.config == *cfg && r.seconds > 0.0)
            .map(|r| (r.seconds, image_error(r)))
            .collect();
        if pts.is_empty() {
            continue;
        }
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(pareto_front(&pts), color.stroke_width(2)))
            .map_err(err)?
            .label(*cfg)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 11))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(err)
}

/// Two named sample sets drawn in one histogram panel.
type Pair<'a> = [(&'a str, &'a [f64]); 2];

/// Hart Fig. 11 (plain against convexity) and Fig. 12 (plain against halved steps) side by
/// side. Returns PNG bytes.
pub fn histograms_png(s: &StepSamples) -> Result<Vec<u8>, String> {
    register_font();
    let (w, h) = (1000u32, 400u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let panels = root.split_evenly((1, 2));
        let figs: [(&str, Pair); 2] = [
            (
                "Fig. 11: step sizes, sphere",
                [("unenhanced", &s.plain), ("convexity", &s.convex)],
            ),
            (
                "Fig. 12: halving step sizes",
                [("unenhanced", &s.plain), ("halved steps", &s.halved)],
            ),
        ];
        for ((title, series), area) in figs.iter().zip(panels.iter()) {
            draw_histogram(area, title, series, s.range)?;
        }
        root.present().map_err(err)?;
    }
    crate::export::png::encode_rgb8(w, h, &buf).map_err(err)
}

fn draw_histogram(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    title: &str,
    series: &Pair,
    hi: f64,
) -> DrawResult {
    const BINS: usize = 60;
    let counts: Vec<Vec<u64>> = series.iter().map(|(_, v)| histogram(v, hi, BINS)).collect();
    let top = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 18))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..hi, 0.0..top * 1.05)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("step size (scene units)")
        .y_desc("steps")
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style((FONT, 12))
        .draw()
        .map_err(err)?;
    let width = hi / BINS as f64;
    for (k, ((name, _), c)) in series.iter().zip(&counts).enumerate() {
        let color = PALETTE[k];
        let pts: Vec<(f64, f64)> = c
            .iter()
            .enumerate()
            .flat_map(|(b, &n)| {
                let x = b as f64 * width;
                [(x, n as f64), (x + width, n as f64)]
            })
            .collect();
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(err)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)
}
