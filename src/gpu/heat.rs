//! The work image's colour ramp (Hart Fig. 7, lower right): dark blue through blue (about 10
//! evaluations), green (about 50) to red (100 and more); counts are divided by `scale`;
//! rays stopped by the step limit are magenta. CPU twin of `heat_color` in
//! `shaders/trace.wgsl` (keep in sync), used for legends and tests.

/// Bit set in a step count when the ray stopped at the step limit.
pub const STEP_LIMIT_FLAG: u32 = 0x8000_0000;

/// Linear RGB of rays stopped by the step limit (magenta).
pub const STEP_LIMIT_COLOR: [f32; 3] = [1.0, 0.0, 1.0];

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// Linear RGB of a step count.
pub fn heat_color(steps: u32, scale: f32) -> [f32; 3] {
    if steps & STEP_LIMIT_FLAG != 0 {
        return STEP_LIMIT_COLOR;
    }
    let s = (steps & !STEP_LIMIT_FLAG) as f32 / scale.max(1e-6);
    const DARK: [f32; 3] = [0.0, 0.0, 0.15];
    const BLUE: [f32; 3] = [0.0, 0.1, 1.0];
    const GREEN: [f32; 3] = [0.0, 0.9, 0.1];
    const RED: [f32; 3] = [1.0, 0.0, 0.0];
    if s <= 10.0 {
        mix(DARK, BLUE, s / 10.0)
    } else if s <= 50.0 {
        mix(BLUE, GREEN, (s - 10.0) / 40.0)
    } else if s <= 100.0 {
        mix(GREEN, RED, (s - 50.0) / 50.0)
    } else {
        RED
    }
}
