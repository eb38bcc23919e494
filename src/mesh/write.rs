//! Mesh files: binary STL through `stl_io`; OBJ and binary PLY (with vertex colours) by
//! hand, being trivial. Each is built in memory and written atomically by the caller.

use super::Mesh;
use std::fmt::Write as _;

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

/// The file's bytes.
pub fn bytes(mesh: &Mesh, format: Format) -> Vec<u8> {
    match format {
        Format::Stl => stl(mesh),
        Format::Obj => obj(mesh).into_bytes(),
        Format::Ply => ply(mesh),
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

fn obj(mesh: &Mesh) -> String {
    let mut s = String::with_capacity(40 * (mesh.vertices.len() + mesh.triangles.len()));
    s.push_str("# zeno mesh\n");
    for v in &mesh.vertices {
        let _ = writeln!(s, "v {} {} {}", v.x, v.y, v.z);
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s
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
