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
    Glb,
    ThreeMf,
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
            "glb" => Ok(Format::Glb),
            "3mf" => Ok(Format::ThreeMf),
            _ => Err(format!(
                "unknown mesh format '.{ext}' (expected .stl, .obj, .ply, .glb or .3mf)"
            )),
        }
    }
}

/// Stages the files of `mesh` for `out` (`files`) in `staged`; `Err` names the file that
/// could not be written.
pub fn stage(
    mesh: &Mesh,
    format: Format,
    out: &Path,
    staged: &mut crate::export::atomic::Staged,
) -> Result<(), (PathBuf, std::io::Error)> {
    for (path, bytes) in files(mesh, format, out) {
        staged.stage(&path, &bytes).map_err(|e| (path, e))?;
    }
    Ok(())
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
        Format::Glb => vec![(out.to_path_buf(), glb(mesh))],
        Format::ThreeMf => vec![(out.to_path_buf(), three_mf(mesh))],
    }
}

/// 3MF: the zip package (`zip`) with the core model and the materials extension's colour
/// group, one colour per distinct vertex colour (8 bits a channel), each triangle's corners
/// naming theirs (p1, p2, p3). Written here: `threemf` has no per-triangle properties, and
/// writes base materials after the objects that use them, which the specification forbids.
fn three_mf(mesh: &Mesh) -> Vec<u8> {
    use std::io::Write as _;
    let byte = |c: f64| (c.clamp(0.0, 1.0) * 255.0).round() as u32;
    let mut palette: std::collections::HashMap<u32, u32> = Default::default();
    let mut colours = String::new();
    let index: Vec<u32> = (mesh.colors.iter())
        .map(|c| {
            let rgb = byte(c.x) << 16 | byte(c.y) << 8 | byte(c.z);
            let next = palette.len() as u32;
            *palette.entry(rgb).or_insert_with(|| {
                let _ = writeln!(colours, "   <m:color color=\"#{rgb:06X}\"/>");
                next
            })
        })
        .collect();
    let mut xml = String::with_capacity(80 * (mesh.vertices.len() + mesh.triangles.len()));
    xml.push_str(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<model unit=\"millimeter\" \
         xml:lang=\"en-US\" xmlns=\"http://schemas.microsoft.com/3dmanufacturing/core/2015/02\" \
         xmlns:m=\"http://schemas.microsoft.com/3dmanufacturing/material/2015/02\">\n \
         <resources>\n  <m:colorgroup id=\"1\">\n",
    );
    xml.push_str(&colours);
    xml.push_str(
        "  </m:colorgroup>\n  <object id=\"2\" type=\"model\" pid=\"1\" pindex=\"0\">\n   \
         <mesh>\n    <vertices>\n",
    );
    for v in &mesh.vertices {
        let _ = writeln!(
            xml,
            "     <vertex x=\"{}\" y=\"{}\" z=\"{}\"/>",
            v.x, v.y, v.z
        );
    }
    xml.push_str("    </vertices>\n    <triangles>\n");
    for t in &mesh.triangles {
        let p = t.map(|i| index[i as usize]);
        let _ = writeln!(
            xml,
            "     <triangle v1=\"{}\" v2=\"{}\" v3=\"{}\" pid=\"1\" p1=\"{}\" p2=\"{}\" p3=\"{}\"/>",
            t[0], t[1], t[2], p[0], p[1], p[2]
        );
    }
    xml.push_str(
        "    </triangles>\n   </mesh>\n  </object>\n </resources>\n <build>\n  \
         <item objectid=\"2\"/>\n </build>\n</model>\n",
    );
    let content_types = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<Types \
        xmlns=\"http://schemas.openxmlformats.org/package/2006/content-types\">\n <Default \
        Extension=\"rels\" ContentType=\"application/vnd.openxmlformats-package.relationships+xml\"/>\n \
        <Default Extension=\"model\" \
        ContentType=\"application/vnd.ms-package.3dmanufacturing-3dmodel+xml\"/>\n</Types>\n";
    let rels = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<Relationships \
        xmlns=\"http://schemas.openxmlformats.org/package/2006/relationships\">\n \
        <Relationship Target=\"/3D/3dmodel.model\" Id=\"rel0\" \
        Type=\"http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel\"/>\n</Relationships>\n";
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default();
    for (name, text) in [
        ("[Content_Types].xml", content_types),
        ("_rels/.rels", rels),
        ("3D/3dmodel.model", xml.as_str()),
    ] {
        zip.start_file(name, opts).expect("a zip entry in memory");
        zip.write_all(text.as_bytes()).expect("writing to memory");
    }
    zip.finish().expect("writing to memory").into_inner()
}

/// Binary glTF 2.0: the document through `gltf_json`, one buffer of positions, vertex
/// colours (COLOR_0) and indices, in the GLB container (header, JSON chunk, BIN chunk).
fn glb(mesh: &Mesh) -> Vec<u8> {
    use gltf_json as json;
    use json::validation::Checked::Valid;
    use json::validation::USize64;
    let f32s = |v: glam::DVec3| [v.x as f32, v.y as f32, v.z as f32];
    let mut bin: Vec<u8> = Vec::new();
    let mut put = |words: &mut dyn Iterator<Item = [u8; 4]>| {
        let start = bin.len();
        for w in words {
            bin.extend(w);
        }
        (start, bin.len() - start)
    };
    let pos = put(&mut mesh
        .vertices
        .iter()
        .flat_map(|&v| f32s(v))
        .map(f32::to_le_bytes));
    let col = put(&mut mesh
        .colors
        .iter()
        .flat_map(|&c| f32s(c.clamp(glam::DVec3::ZERO, glam::DVec3::ONE)))
        .map(f32::to_le_bytes));
    let idx = put(&mut mesh.triangles.iter().flatten().map(|i| i.to_le_bytes()));
    let (lo, hi) = mesh.vertices.iter().fold(
        (glam::DVec3::INFINITY, glam::DVec3::NEG_INFINITY),
        |(a, b), &v| (a.min(v), b.max(v)),
    );
    let mut root = json::Root::default();
    let buffer = root.push(json::Buffer {
        byte_length: USize64::from(bin.len()),
        uri: None,
        extensions: None,
        extras: Default::default(),
    });
    let view = |(start, len): (usize, usize), target| json::buffer::View {
        buffer,
        byte_length: USize64::from(len),
        byte_offset: Some(USize64::from(start)),
        byte_stride: None,
        target: Some(Valid(target)),
        extensions: None,
        extras: Default::default(),
    };
    let views = [
        view(pos, json::buffer::Target::ArrayBuffer),
        view(col, json::buffer::Target::ArrayBuffer),
        view(idx, json::buffer::Target::ElementArrayBuffer),
    ];
    let views: Vec<_> = views.into_iter().map(|v| root.push(v)).collect();
    let accessor =
        |view, count: usize, kind, ty, bounds: Option<(glam::DVec3, glam::DVec3)>| json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(kind)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(ty),
            min: bounds.map(|(a, _)| json::Value::from(f32s(a).to_vec())),
            max: bounds.map(|(_, b)| json::Value::from(f32s(b).to_vec())),
            normalized: false,
            sparse: None,
        };
    use json::accessor::{ComponentType, Type};
    let n = mesh.vertices.len();
    let positions = root.push(accessor(
        views[0],
        n,
        ComponentType::F32,
        Type::Vec3,
        Some((lo, hi)),
    ));
    let colors = root.push(accessor(views[1], n, ComponentType::F32, Type::Vec3, None));
    let indices = root.push(accessor(
        views[2],
        3 * mesh.triangles.len(),
        ComponentType::U32,
        Type::Scalar,
        None,
    ));
    let primitive = json::mesh::Primitive {
        attributes: [
            (Valid(json::mesh::Semantic::Positions), positions),
            (Valid(json::mesh::Semantic::Colors(0)), colors),
        ]
        .into_iter()
        .collect(),
        extensions: None,
        extras: Default::default(),
        indices: Some(indices),
        material: None,
        mode: Valid(json::mesh::Mode::Triangles),
        targets: None,
    };
    let m = root.push(json::Mesh {
        extensions: None,
        extras: Default::default(),
        primitives: vec![primitive],
        weights: None,
    });
    let node = root.push(json::Node {
        mesh: Some(m),
        ..Default::default()
    });
    let scene = root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        nodes: vec![node],
    });
    root.scene = Some(scene);
    let mut text = root.to_vec().expect("a glTF document serialises");
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + text.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((text.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(text);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    out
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
