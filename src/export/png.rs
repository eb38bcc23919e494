//! PNG encoding of linear-RGB frames (sRGB transfer, 8 bits).

use image::{ImageEncoder, codecs::png::PngEncoder};

/// The sRGB transfer function of a linear value in [0, 1].
pub fn srgb_encode(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// 8-bit sRGB bytes of a linear-RGB image.
pub fn to_srgb8(color: &[[f32; 3]]) -> Vec<u8> {
    color
        .iter()
        .flat_map(|c| c.map(|v| (srgb_encode(v) * 255.0 + 0.5) as u8))
        .collect()
}

/// Encodes RGB8 pixels as a PNG file in memory.
pub fn encode_rgb8(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, image::ImageError> {
    let mut out = Vec::new();
    PngEncoder::new(&mut out).write_image(rgb, width, height, image::ExtendedColorType::Rgb8)?;
    Ok(out)
}

/// Decodes a PNG into RGB8 (for tests and golden images).
pub fn decode_rgb8(bytes: &[u8]) -> Result<(u32, u32, Vec<u8>), image::ImageError> {
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)?.to_rgb8();
    Ok((img.width(), img.height(), img.into_raw()))
}
