//! PNG encoding of linear-RGB frames (sRGB transfer, 8 bits).

use image::{ImageEncoder, codecs::png::PngEncoder};
use rayon::prelude::*;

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

/// The iTXt keyword under which zeno stores the scene that made an image.
pub const SCENE_KEYWORD: &str = "zeno-scene";

/// How to encode a rendered frame.
#[derive(Clone, Debug)]
pub struct PngOptions {
    /// 8 (dithered) or 16 bits per channel.
    pub bit_depth: u8,
    /// RGBA with the pixel coverage as (straight) alpha.
    pub transparent: bool,
    /// The scene document, stored in an iTXt chunk.
    pub scene_json: Option<String>,
}

/// A deterministic per-pixel, per-channel offset in [0, 1) (integer hash), for dithering.
fn dither(i: usize, c: usize) -> f32 {
    let mut h = (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ (c as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f);
    h ^= h >> 31;
    h = h.wrapping_mul(0x94d0_49bb_1331_11eb);
    h ^= h >> 29;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// Encodes linear RGB (composited over `background`) and coverage as a PNG: sRGB transfer,
/// 8 bits with dithering or 16 bits, optionally RGBA with straight alpha, optionally carrying
/// the scene document.
pub fn encode_frame(
    width: u32,
    height: u32,
    color: &[[f32; 3]],
    alpha: &[f32],
    background: [f32; 3],
    opts: &PngOptions,
) -> Result<Vec<u8>, String> {
    let channels = if opts.transparent { 4 } else { 3 };
    let wide = opts.bit_depth == 16;
    let bytes = channels * if wide { 2 } else { 1 };
    // Rows in parallel: the transfer function per channel was a seventh of a small render.
    let row = (width as usize).max(1);
    let mut data = vec![0u8; color.len() * bytes];
    data.par_chunks_mut(row * bytes)
        .enumerate()
        .for_each(|(y, out)| {
            // The last pixel's values and their encodings: a background or a flat surface
            // repeats them, and the transfer function was most of an empty frame's encoding.
            let mut memo = ([f32::NAN; 4], [0.0f32; 4]);
            for (x, px_out) in out.chunks_exact_mut(bytes).enumerate() {
                let i = y * row + x;
                let (c, a) = (color[i], alpha[i]);
                let mut px = [c[0], c[1], c[2], 1.0];
                if opts.transparent {
                    // The colour is composited over the background; take the background
                    // back out.
                    for ch in 0..3 {
                        px[ch] = if a > 0.0 {
                            (c[ch] - (1.0 - a) * background[ch]) / a
                        } else {
                            0.0
                        };
                    }
                    px[3] = a;
                }
                if px != memo.0 {
                    let e = [0, 1, 2].map(|ch| srgb_encode(px[ch]));
                    memo = (px, [e[0], e[1], e[2], px[3].clamp(0.0, 1.0)]);
                }
                for (ch, &e) in memo.1.iter().enumerate().take(channels) {
                    if wide {
                        let b = ((e * 65535.0 + 0.5) as u16).to_be_bytes();
                        px_out[2 * ch..2 * ch + 2].copy_from_slice(&b);
                    } else {
                        // e in [0, 1] and the dither in [0, 1): the cast's truncation is
                        // the floor, and it saturates at 255.
                        px_out[ch] = (e * 255.0 + dither(i, ch)) as u8;
                    }
                }
            }
        });
    let mut out = Vec::new();
    {
        let mut enc = ::png::Encoder::new(&mut out, width, height);
        // fdeflate: the default (zlib's level) took 18 % of a 512x512 render's process.
        enc.set_compression(::png::Compression::Fast);
        enc.set_color(if opts.transparent {
            ::png::ColorType::Rgba
        } else {
            ::png::ColorType::Rgb
        });
        enc.set_depth(if wide {
            ::png::BitDepth::Sixteen
        } else {
            ::png::BitDepth::Eight
        });
        let mut writer = enc.write_header().map_err(|e| e.to_string())?;
        if let Some(json) = &opts.scene_json {
            writer
                .write_chunk(::png::chunk::iTXt, &scene_chunk(json)?)
                .map_err(|e| e.to_string())?;
        }
        writer.write_image_data(&data).map_err(|e| e.to_string())?;
        writer.finish().map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// The data of the iTXt chunk that carries `json`, zlib-compressed at the best level (the
/// png crate's own compression is its fastest): keyword, NUL, compression flag 1, method 0
/// (zlib), an empty language tag and translated keyword (each NUL-terminated), the stream.
fn scene_chunk(json: &str) -> Result<Vec<u8>, String> {
    use std::io::Write;
    let mut data = SCENE_KEYWORD.as_bytes().to_vec();
    data.extend_from_slice(&[0, 1, 0, 0, 0]);
    let mut z = flate2::write::ZlibEncoder::new(data, flate2::Compression::best());
    z.write_all(json.as_bytes()).map_err(|e| e.to_string())?;
    z.finish().map_err(|e| e.to_string())
}

/// Whether `bytes` are a PNG file.
pub fn is_png(bytes: &[u8]) -> bool {
    bytes.starts_with(b"\x89PNG\r\n\x1a\n")
}

/// The scene document stored in a PNG written by zeno, if any.
pub fn embedded_scene(bytes: &[u8]) -> Option<String> {
    let dec = ::png::Decoder::new(std::io::Cursor::new(bytes));
    let reader = dec.read_info().ok()?;
    let info = reader.info();
    info.utf8_text
        .iter()
        .find(|t| t.keyword == SCENE_KEYWORD)
        .and_then(|t| t.get_text().ok())
}

/// Loads a scene file: JSON, or a PNG that zeno rendered (it carries its scene). The flag
/// says the scene came from a PNG.
pub fn load_scene(
    path: &std::path::Path,
) -> Result<(crate::scene::Scene, bool), crate::scene::LoadError> {
    use crate::scene::{LoadError, SceneError};
    let file = path.display().to_string();
    let fail = |rule: String| LoadError {
        file: file.clone(),
        errors: vec![SceneError {
            path: "$".into(),
            rule,
        }],
    };
    let head = std::fs::File::open(path).and_then(|mut f| {
        let mut head = [0u8; 8];
        std::io::Read::read_exact(&mut f, &mut head).map(|_| head)
    });
    if !head.is_ok_and(|h| is_png(&h)) {
        return crate::scene::load_file(path).map(|s| (s, false));
    }
    let bytes = std::fs::read(path).map_err(|e| fail(format!("cannot read file: {e}")))?;
    let text = embedded_scene(&bytes).ok_or_else(|| {
        fail(format!(
            "this PNG carries no zeno scene (an iTXt chunk \"{SCENE_KEYWORD}\")"
        ))
    })?;
    crate::scene::from_json_str(&text, &file).map(|s| (s, true))
}
