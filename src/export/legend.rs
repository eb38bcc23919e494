//! The work image's legend drawn into an RGB image (`gpu-render --heatmap --legend`): the
//! colour ramp with its scale and the step-limit colour, on an opaque backing in the lower
//! left corner, sized from the image height.

use crate::export::png::srgb_encode;
use crate::gpu::heat::{STEP_LIMIT_COLOR, heat_color};
use plotters::prelude::*;
use std::sync::Once;

/// The name under which plotters draws zeno's text (pictures of `bench` and legends).
pub const FONT: &str = "sans-serif";

/// Plotters draws text with fonts registered by name; the editor's own font serves.
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in and valid; a failure would only lose the labels.
        let _ = plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

fn srgb(c: [f32; 3]) -> RGBColor {
    let e = |v: f32| (srgb_encode(v) * 255.0 + 0.5) as u8;
    RGBColor(e(c[0]), e(c[1]), e(c[2]))
}

/// Draws the legend of a heatmap whose counts were divided by `heat_scale` into `rgb`
/// (`width x height`, 8-bit sRGB, row 0 at the top).
pub fn draw(rgb: &mut [u8], width: u32, height: u32, heat_scale: f32) -> Result<(), String> {
    register_font();
    let err = |e: DrawingAreaErrorKind<_>| format!("drawing the legend: {e}");
    let font_px = (height as f64 / 30.0).clamp(9.0, 24.0);
    let u = font_px; // layout unit
    let ramp_w = (u * 10.0).min(width as f64 * 0.45);
    let box_w = (ramp_w + u * 12.0).min(width as f64 - 2.0);
    let box_h = u * 4.6;
    let (x0, y1) = (u * 0.4, height as f64 - u * 0.4);
    let y0 = (y1 - box_h).max(0.0);
    let root = BitMapBackend::with_buffer(rgb, (width, height)).into_drawing_area();
    root.draw(&Rectangle::new(
        [(x0 as i32, y0 as i32), ((x0 + box_w) as i32, y1 as i32)],
        RGBColor(20, 22, 26).filled(),
    ))
    .map_err(err)?;
    let text = TextStyle::from((FONT, font_px).into_font()).color(&RGBColor(235, 235, 235));
    let (rx, ry, rh) = (x0 + u * 0.5, y0 + u * 0.5, u * 0.9);
    let n = 64;
    for i in 0..n {
        let steps = i as f32 / (n - 1) as f32 * 100.0 * heat_scale;
        let c = srgb(heat_color(steps as u32, heat_scale));
        let a = rx + ramp_w * i as f64 / n as f64;
        let b = rx + ramp_w * (i + 1) as f64 / n as f64;
        root.draw(&Rectangle::new(
            [(a as i32, ry as i32), (b.ceil() as i32, (ry + rh) as i32)],
            c.filled(),
        ))
        .map_err(err)?;
    }
    for (frac, plus) in [(0.0, ""), (0.5, ""), (1.0, "+")] {
        let v = frac * 100.0 * heat_scale as f64;
        let label = format!("{v:.0}{plus}");
        let x = rx + ramp_w * frac - font_px * 0.3 * label.len() as f64 * frac;
        root.draw(&Text::new(
            label,
            (x as i32, (ry + rh + u * 0.15) as i32),
            text.clone(),
        ))
        .map_err(err)?;
    }
    root.draw(&Text::new(
        "evaluations per pixel",
        ((rx + ramp_w + u * 0.5) as i32, (ry - u * 0.05) as i32),
        text.clone(),
    ))
    .map_err(err)?;
    let sy = ry + rh + u * 1.4;
    root.draw(&Rectangle::new(
        [(rx as i32, sy as i32), ((rx + rh) as i32, (sy + rh) as i32)],
        srgb(STEP_LIMIT_COLOR).filled(),
    ))
    .map_err(err)?;
    root.draw(&Text::new(
        "stopped by the step limit",
        ((rx + rh + u * 0.5) as i32, (sy - u * 0.05) as i32),
        text,
    ))
    .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}
