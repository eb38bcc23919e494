//! Mesh files: binary STL through `stl_io`; OBJ (with an MTL file of the faces' colours) and
//! binary PLY (with vertex colours) by hand, being trivial text and binary layouts. Each is
//! built in memory and written atomically by the caller.

use super::Mesh;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The formats, by file extension.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Format {
    Stl,
    Obj,
    Ply,
}

impl Format {
    /// The format of `path`'s extension; `Err` names the extensions there are.
    pub fn of(path: &std::path::Path) -> Result<Format, String> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        match ext.as_str() {
            "stl" => Ok(Format::Stl),
            "obj" => Ok(Format::Obj),
            "ply" => Ok(Format::Ply),
            "3mf" | "glb" => Err(format!(
                "the .{ext} writer is not built yet (.stl, .obj and .ply are)"
            )),
            _ => Err(format!(
                "unknown mesh format '.{ext}' (expected .stl, .obj or .ply)"
            )),
        }
    }
}

/// The files to write for `out` (OBJ's MTL beside it), with their bytes.
pub fn files(mesh: &Mesh, format: Format, out: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    match format {
        Format::Stl => vec![(out.to_path_buf(), stl(mesh))],
        Format::Obj => {
            let mtl = out.with_extension("mtl");
            let name = mtl
                .file_name()
                .map_or("mesh.mtl".into(), |n| n.to_string_lossy());
            let (obj, materials) = obj(mesh, &name);
            vec![
                (out.to_path_buf(), obj.into_bytes()),
                (mtl, materials.into_bytes()),
            ]
        }
        Format::Ply => vec![(out.to_path_buf(), ply(mesh))],
    }
}

fn stl(mesh: &Mesh) -> Vec<u8> {
    let tris: Vec<stl_io::Triangle> = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
            let n = (b - a).cross(c - a).normalize_or_zero();
            let v = |p: glam::DVec3| stl_io::Vector::new([p.x as f32, p.y as f32, p.z as f32]);
            stl_io::Triangle {
                normal: v(n),
                vertices: [v(a), v(b), v(c)],
            }
        })
        .collect();
    let mut out = Vec::with_capacity(84 + 50 * tris.len());
    stl_io::write_stl(&mut out, tris.iter()).expect("writing to memory");
    out
}

/// The OBJ text and its MTL: one material per face colour (the mean of its vertices',
/// in 64 levels a channel, so blends give a bounded number), faces grouped by material.
fn obj(mesh: &Mesh, mtl_name: &str) -> (String, String) {
    let level = |c: f64| (c.clamp(0.0, 1.0) * 63.0).round() as u32;
    let key = |t: &[u32; 3]| {
        let c = t
            .iter()
            .map(|&i| mesh.colors[i as usize])
            .sum::<glam::DVec3>()
            / 3.0;
        level(c.x) << 12 | level(c.y) << 6 | level(c.z)
    };
    let mut faces: Vec<(u32, usize)> = (mesh.triangles.iter().map(key))
        .enumerate()
        .map(|(i, k)| (k, i))
        .collect();
    faces.sort_unstable();
    let mut s = String::with_capacity(40 * (mesh.vertices.len() + mesh.triangles.len()));
    let _ = writeln!(s, "# zeno mesh\nmtllib {mtl_name}");
    for v in &mesh.vertices {
        let _ = writeln!(s, "v {} {} {}", v.x, v.y, v.z);
    }
    let mut m = String::from("# zeno mesh colours\n");
    let mut last = None;
    for &(k, i) in &faces {
        if last != Some(k) {
            let c = |shift: u32| (k >> shift & 63) as f64 / 63.0;
            let _ = writeln!(m, "newmtl c{k}\nKd {:.4} {:.4} {:.4}", c(12), c(6), c(0));
            let _ = writeln!(s, "usemtl c{k}");
            last = Some(k);
        }
        let t = mesh.triangles[i];
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    (s, m)
}

fn ply(mesh: &Mesh) -> Vec<u8> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment zeno mesh\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.triangles.len()
    );
    let mut out = header.into_bytes();
    let byte = |c: f64| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
    for (v, c) in mesh.vertices.iter().zip(&mesh.colors) {
        for x in [v.x, v.y, v.z] {
            out.extend((x as f32).to_le_bytes());
        }
        out.extend([byte(c.x), byte(c.y), byte(c.z)]);
    }
    for t in &mesh.triangles {
        out.push(3);
        for i in t {
            out.extend((*i as i32).to_le_bytes());
        }
    }
    out
}
