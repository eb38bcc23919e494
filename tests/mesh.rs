//! Mesh export: every mesh the tests make is closed, manifold, consistently oriented, free
//! of degenerate triangles, with every vertex within the tolerance of the surface, and of
//! the right volume and genus; the command line writes STL, OBJ and PLY atomically and
//! refuses bad input with exit code 2 and no file.

use std::process::Command;
use zeno::compile::compile;
use zeno::eval::Evaluator;
use zeno::mesh::{Options, mesh};

fn program(root: &str) -> zeno::compile::Program {
    let doc = format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {root}}}"#
    );
    let scene = zeno::scene::from_json_str(&doc, "mesh.json").expect("scene");
    compile(&scene.root, scene.render.max_distance())
}

/// The largest |f| at a vertex and at a triangle's centre, by the whole scene's evaluator.
fn farthest(ev: &mut Evaluator, m: &zeno::mesh::Mesh) -> (f64, f64) {
    let at_vertex = (m.vertices.iter())
        .map(|&v| ev.eval(v).abs())
        .fold(0.0, f64::max);
    let at_centre = (m.triangles.iter())
        .map(|t| {
            let [a, b, c] = t.map(|i| m.vertices[i as usize]);
            ev.eval((a + b + c) / 3.0).abs()
        })
        .fold(0.0, f64::max);
    (at_vertex, at_centre)
}

/// Meshes `root` at `resolution` and checks what every mesh must be; returns the volume,
/// the grid's cell side and the largest |f| at a triangle's centre.
fn checked(
    what: &str,
    root: &str,
    resolution: u32,
    genus: i64,
    components: usize,
) -> (f64, f64, f64) {
    let prog = program(root);
    let tolerance = 1e-5;
    let (m, r) = mesh(
        &prog,
        Options {
            resolution,
            tolerance,
            simplify: false,
            coarsest: resolution,
        },
    )
    .expect("a bounded solid");
    let c = &r.checks;
    assert!(c.closed && c.manifold && c.oriented, "{what}: {c:?}");
    assert!(c.least_area_ratio > 0.0, "{what}: a degenerate triangle");
    assert!(
        r.max_abs_f <= tolerance,
        "{what}: |f| {} at a vertex",
        r.max_abs_f
    );
    assert_eq!((c.genus, c.components), (genus, components), "{what}");
    assert!(
        r.blocks_skipped > 0,
        "{what}: no block proved empty or full"
    );
    // Every vertex lies on its own grid edge: the cell side is the grid's step.
    let bound = prog.nodes[0].info.bound.expect("bounded").radius;
    let h = 2.0 * bound / (resolution as f64 - 2.0);
    let mut ev = Evaluator::new(&prog);
    // The whole scene's evaluator agrees at every vertex.
    let (worst, off) = farthest(&mut ev, &m);
    assert!(worst <= tolerance, "{what}: |f| {worst} at a vertex");
    // The report's figure at the triangles' centres is the whole scene's.
    assert!(
        (r.max_centre_f - off).abs() <= 1e-9,
        "{what}: {} against {off}",
        r.max_centre_f
    );
    (c.volume, h, off)
}

#[test]
fn spheres_tori_boxes_and_csg_mesh_closed_with_the_right_volume_and_genus() {
    use std::f64::consts::PI;
    // A sphere: a chord's sagitta over a cell's diagonal is at most 3h²/(8r).
    let (v, h, off) = checked("sphere", r#"{"type": "sphere", "radius": 0.8}"#, 48, 0, 1);
    let sag = 3.0 * h * h / (8.0 * 0.8);
    assert!(
        off <= sag + 1e-5,
        "sphere: {off} off the surface, sagitta {sag}"
    );
    let exact = 4.0 / 3.0 * PI * 0.8f64.powi(3);
    assert!(
        (v - exact).abs() <= 4.0 * PI * 0.64 * (sag + 1e-5),
        "sphere: volume {v} against {exact}"
    );
    // A torus: genus 1.
    let (v, h, _) = checked(
        "torus",
        r#"{"type": "torus", "major_radius": 0.6, "minor_radius": 0.25}"#,
        64,
        1,
        1,
    );
    let exact = 2.0 * PI * PI * 0.6 * 0.25 * 0.25;
    let area = 4.0 * PI * PI * 0.6 * 0.25;
    assert!(
        (v - exact).abs() <= area * 3f64.sqrt() * h,
        "torus: volume {v} against {exact}"
    );
    // A rotated box, and two overlapping cubes (their union's volume is known).
    let (v, h, _) = checked(
        "rotated box",
        r#"{"type": "transform", "rotate": [20, 35, 10], "child": {"type": "box", "half_extents": [0.5, 0.3, 0.2]}}"#,
        64,
        0,
        1,
    );
    let (exact, area) = (8.0 * 0.5 * 0.3 * 0.2, 8.0 * (0.15 + 0.1 + 0.06));
    assert!(
        (v - exact).abs() <= area * 3f64.sqrt() * h,
        "box: volume {v} against {exact}"
    );
    let (v, h, _) = checked(
        "two cubes",
        r#"{"type": "union", "children": [{"type": "box", "half_extents": [0.4, 0.4, 0.4]},
            {"type": "transform", "translate": [0.4, 0.3, 0.2], "child": {"type": "box", "half_extents": [0.4, 0.4, 0.4]}}]}"#,
        64,
        0,
        1,
    );
    let exact = 2.0 * 0.512 - 0.4 * 0.5 * 0.6;
    assert!(
        (v - exact).abs() <= 2.0 * 6.0 * 0.64 * 3f64.sqrt() * h,
        "cubes: volume {v} against {exact}"
    );
    // A shell 0.02 thick (|f| - 0.01): two components, the inner one facing inward (the
    // volume is the shell's, not the ball's); each sphere's sagitta bounds its error.
    let (v, h, _) = checked(
        "shell",
        r#"{"type": "shell", "thickness": 0.01, "child": {"type": "sphere", "radius": 0.7}}"#,
        160,
        0,
        2,
    );
    assert!(h < 0.02, "the grid must resolve the shell: {h}");
    let exact = 4.0 / 3.0 * PI * (0.71f64.powi(3) - 0.69f64.powi(3));
    let err: f64 = [0.71f64, 0.69]
        .iter()
        .map(|r| 4.0 * PI * r * r * (3.0 * h * h / (8.0 * r) + 1e-5))
        .sum();
    assert!(
        (v - exact).abs() <= err,
        "shell: volume {v} against {exact} (within {err})"
    );
}

fn zeno(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_zeno"))
        .args(args)
        .output()
        .expect("zeno runs")
}

#[test]
fn the_command_line_writes_stl_obj_and_ply_and_refuses_bad_input() {
    let dir = std::env::temp_dir().join(format!("zeno-mesh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("torus.json");
    std::fs::write(
        &scene,
        r#"{"format": "zeno-scene", "version": 1, "camera": {"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40},
        "root": {"type": "torus", "major_radius": 0.6, "minor_radius": 0.25, "color": [0.9, 0.2, 0.1]}}"#,
    )
    .unwrap();
    let s = scene.to_str().unwrap();
    let out = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let report = out("report.json");
    // Runs `zeno mesh` with `args` and the report, and reads the report.
    let reported = |args: &[&str]| -> serde_json::Value {
        let o = zeno(&[args, &["--report", &report]].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap()
    };
    let json = reported(&["mesh", s, "-o", &out("t.stl"), "--resolution", "32"]);
    assert_eq!(json["closed"], true);
    assert_eq!(json["manifold"], true);
    assert_eq!(json["genus"], 1);
    // Simplified by default; `--no-simplify` keeps the mesher's triangles, the count the
    // default reports it simplified from (the last of the two flags given holds).
    let kept = reported(&[
        "mesh",
        s,
        "-o",
        &out("k.stl"),
        "--resolution",
        "32",
        "--no-simplify",
    ]);
    assert_eq!(kept["closed"], true);
    assert_eq!(kept["triangles"], json["triangles_uniform"]);
    assert!(
        2 * json["triangles"].as_u64().unwrap() <= kept["triangles"].as_u64().unwrap(),
        "{json} {kept}"
    );
    let last = ["--resolution", "32", "--no-simplify", "--simplify"];
    let again = reported(&[&["mesh", s, "-o", &out("k.stl")][..], &last].concat());
    assert_eq!(again["triangles"], json["triangles"]);
    // The STL reads back with as many triangles, every edge shared twice.
    let mut f = std::fs::File::open(out("t.stl")).unwrap();
    let stl = stl_io::read_stl(&mut f).expect("a valid STL");
    assert_eq!(stl.faces.len() as u64, json["triangles"].as_u64().unwrap());
    // (stl_io's own `validate` also refuses faces under an absolute f32 area, which the
    // thinnest triangles of a fine grid are below.)
    let mut open = std::collections::HashSet::new();
    for f in &stl.faces {
        for j in 0..3 {
            let (u, v) = (f.vertices[j], f.vertices[(j + 1) % 3]);
            if !open.remove(&(v, u)) {
                open.insert((u, v));
            }
        }
    }
    assert!(open.is_empty(), "{} edges without their twin", open.len());
    // OBJ and PLY with the node's colour.
    let o = zeno(&["mesh", s, "-o", &out("t.obj"), "--resolution", "32"]);
    assert!(o.status.success());
    let obj = std::fs::read_to_string(out("t.obj")).unwrap();
    assert_eq!(
        obj.lines().filter(|l| l.starts_with("f ")).count() as u64,
        json["triangles"].as_u64().unwrap()
    );
    // Its MTL beside it, with the node's colour (in 64 levels a channel).
    assert!(obj.contains("mtllib t.mtl\n") && obj.contains("usemtl "));
    let mtl = std::fs::read_to_string(out("t.mtl")).unwrap();
    assert!(mtl.contains("Kd 0.9048 0.2063 0.0952"), "{mtl}");
    let o = zeno(&["mesh", s, "-o", &out("t.ply"), "--resolution", "32"]);
    assert!(o.status.success());
    let ply = std::fs::read(out("t.ply")).unwrap();
    let end = b"end_header\n";
    let at = ply.windows(end.len()).position(|w| w == end).unwrap() + end.len();
    // The first vertex's colour: bytes 12..15 after the header.
    assert_eq!(&ply[at + 12..at + 15], &[229, 51, 26]);
    // GLB: a valid glTF 2.0 binary (the `gltf` crate's reader validates it) with positions,
    // colours and as many triangles.
    let o = zeno(&["mesh", s, "-o", &out("t.glb"), "--resolution", "32"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let glb = gltf::Gltf::from_slice(&std::fs::read(out("t.glb")).unwrap()).expect("a valid GLB");
    let prim = glb.meshes().next().unwrap().primitives().next().unwrap();
    assert_eq!(
        prim.indices().unwrap().count() as u64,
        3 * json["triangles"].as_u64().unwrap()
    );
    assert!(prim.get(&gltf::Semantic::Colors(0)).is_some());
    assert_eq!(
        prim.get(&gltf::Semantic::Positions).unwrap().count() as u64,
        json["vertices"].as_u64().unwrap()
    );
    // 3MF: reads back through `threemf` with as many triangles; its colour group holds the
    // node's colour.
    let o = zeno(&["mesh", s, "-o", &out("t.3mf"), "--resolution", "32"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let models = threemf::read(std::fs::File::open(out("t.3mf")).unwrap()).expect("a valid 3MF");
    let object = &models[0].resources.object[0];
    assert_eq!(
        object.mesh.as_ref().unwrap().triangles.triangle.len() as u64,
        json["triangles"].as_u64().unwrap()
    );
    let zip = std::fs::read(out("t.3mf")).unwrap();
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(zip)).unwrap();
    let mut model = String::new();
    let mut entry = archive.by_name("3D/3dmodel.model").unwrap();
    std::io::Read::read_to_string(&mut entry, &mut model).unwrap();
    assert!(
        model.contains("<m:color color=\"#E5331A\"/>"),
        "no colour group"
    );
    assert!(model.contains(" p1=\""), "no per-corner colours");
    // --tolerance alone refines the grid until the triangles' centres lie within it.
    let fine = reported(&["mesh", s, "-o", &out("fine.stl"), "--tolerance", "3e-4"]);
    assert!(fine["max_centre_f"].as_f64().unwrap() <= 3e-4, "{fine}");
    assert!(fine["resolution"].as_u64().unwrap() > 64, "{fine}");
    // --max-triangles halves the resolution until the mesh fits.
    let o = zeno(&[
        "mesh",
        s,
        "-o",
        &out("small.stl"),
        "--resolution",
        "64",
        "--max-triangles",
        "3000",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut f = std::fs::File::open(out("small.stl")).unwrap();
    assert!(stl_io::read_stl(&mut f).unwrap().faces.len() <= 3000);
    // Bad input: exit 2, a message naming the problem, no file.
    let plane = dir.join("plane.json");
    std::fs::write(
        &plane,
        r#"{"format": "zeno-scene", "version": 1, "camera": {"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40},
        "root": {"type": "plane", "normal": [0, 1, 0], "offset": 0}}"#,
    )
    .unwrap();
    for (args, says) in [
        (
            vec!["mesh", plane.to_str().unwrap(), "-o", &out("p.stl")],
            "unbounded",
        ),
        (vec!["mesh", s, "-o", &out("t.xyz")], "unknown mesh format"),
        (
            vec!["mesh", s, "-o", &out("t.stl"), "--tolerance", "0"],
            "--tolerance",
        ),
        (
            vec!["mesh", s, "-o", &out("t.stl"), "--resolution", "1"],
            "--resolution",
        ),
    ] {
        let before = std::fs::read_dir(&dir).unwrap().count();
        let o = zeno(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            before,
            "{args:?}: a file written"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A mesh reports its progress to the end, and a cancelled one stops with no mesh.
#[test]
fn meshing_reports_progress_and_can_be_cancelled() {
    use zeno::mesh::{MeshError, Progress, mesh_with};
    let prog = program(r#"{"type": "torus", "major_radius": 0.6, "minor_radius": 0.25}"#);
    let opts = Options {
        resolution: 32,
        tolerance: 1e-4,
        simplify: true,
        coarsest: 32,
    };
    let p = Progress::default();
    assert!(mesh_with(&prog, opts, &p).is_ok());
    assert_eq!(p.fraction(), 1.0);
    let p = Progress::default();
    p.cancel.store(true, std::sync::atomic::Ordering::Relaxed);
    assert_eq!(mesh_with(&prog, opts, &p).err(), Some(MeshError::Cancelled));
    // Ground planes left out: the bounded part alone is meshed.
    let with_ground = program(
        r#"{"type": "union", "children": [{"type": "plane", "normal": [0, 1, 0], "offset": -2},
            {"type": "sphere", "radius": 0.5}]}"#,
    );
    assert_eq!(mesh(&with_ground, opts).err(), Some(MeshError::Unbounded));
    let part = zeno::mesh::bounded_part(&with_ground).expect("a bounded part");
    let (_, r) = mesh(&part, opts).expect("the sphere");
    assert!(r.checks.closed && r.checks.genus == 0 && r.checks.components == 1);
}

/// No two triangles meet but along the edges and corners they share, by exact orientation
/// predicates (Shewchuk's, through `robust`), on small meshes of each shape.
#[test]
fn small_meshes_have_no_self_intersections() {
    for (what, root, res) in [
        ("sphere", r#"{"type": "sphere", "radius": 0.8}"#, 20),
        (
            "torus",
            r#"{"type": "torus", "major_radius": 0.6, "minor_radius": 0.25}"#,
            24,
        ),
        (
            "rotated box",
            r#"{"type": "transform", "rotate": [20, 35, 10], "child": {"type": "box", "half_extents": [0.5, 0.3, 0.2]}}"#,
            20,
        ),
        (
            "two cubes",
            r#"{"type": "union", "children": [{"type": "box", "half_extents": [0.4, 0.4, 0.4]},
                {"type": "transform", "translate": [0.4, 0.3, 0.2], "child": {"type": "box", "half_extents": [0.4, 0.4, 0.4]}}]}"#,
            24,
        ),
    ] {
        // Uniform, and adaptive (twice as fine, from a grid half as fine).
        for ((resolution, coarsest, tolerance), simplify) in
            [(res, res, 1e-4), (2 * res, res / 2, 1e-3)]
                .into_iter()
                .flat_map(|g| [(g, false), (g, true)])
        {
            let (m, _) = mesh(
                &program(root),
                Options {
                    resolution,
                    tolerance,
                    simplify,
                    coarsest,
                },
            )
            .unwrap();
            let bad = intersecting_pairs(&m.vertices, &m.triangles);
            assert_eq!(
                bad,
                0,
                "{what} (from {coarsest} to {resolution} cells, simplified: {simplify}): \
                 {bad} pairs of {} triangles meet",
                m.triangles.len()
            );
        }
    }
    // The test finds a crossing: a triangle pushed through its neighbours.
    let v = vec![
        glam::DVec3::new(0.0, 0.0, 0.0),
        glam::DVec3::new(1.0, 0.0, 0.0),
        glam::DVec3::new(0.0, 1.0, 0.0),
        glam::DVec3::new(0.2, 0.2, -1.0),
        glam::DVec3::new(0.3, 0.3, 1.0),
        glam::DVec3::new(0.5, 0.1, 1.0),
    ];
    assert_eq!(intersecting_pairs(&v, &[[0, 1, 2], [3, 4, 5]]), 1);
    assert_eq!(intersecting_pairs(&v, &[[0, 1, 2], [1, 2, 4]]), 0);
}

/// Pairs of triangles that meet anywhere but in what they share.
fn intersecting_pairs(v: &[glam::DVec3], tris: &[[u32; 3]]) -> usize {
    use robust::{Coord, Coord3D, orient2d, orient3d};
    let c = |i: u32| {
        let p = v[i as usize];
        Coord3D {
            x: p.x,
            y: p.y,
            z: p.z,
        }
    };
    // The sign, 0 for 0 (f64::signum gives 1 for +0).
    let sign = |x: f64| (x > 0.0) as i32 - (x < 0.0) as i32;
    let o3 = |a: u32, b: u32, p: u32, q: u32| sign(orient3d(c(a), c(b), c(p), c(q)));
    // Projections along the axis a triangle's normal leans on most, for coplanar cases.
    let flat = |t: &[u32; 3], i: u32| {
        let [a, b, d] = t.map(|i| v[i as usize]);
        let n = (b - a).cross(d - a).abs();
        let p = v[i as usize];
        if n.x >= n.y && n.x >= n.z {
            Coord { x: p.y, y: p.z }
        } else if n.y >= n.z {
            Coord { x: p.z, y: p.x }
        } else {
            Coord { x: p.x, y: p.y }
        }
    };
    // Closed segment (a, b) against closed triangle t, all in 3D, or in t's plane.
    let seg_tri = |a: u32, b: u32, t: &[u32; 3]| -> bool {
        let (sa, sb) = (o3(t[0], t[1], t[2], a), o3(t[0], t[1], t[2], b));
        if sa * sb > 0 {
            return false;
        }
        if sa == 0 && sb == 0 {
            let o2 = |p: u32, q: u32, r: u32| sign(orient2d(flat(t, p), flat(t, q), flat(t, r)));
            let inside = |p: u32| {
                let s = [o2(t[0], t[1], p), o2(t[1], t[2], p), o2(t[2], t[0], p)];
                s.iter().all(|&x| x >= 0) || s.iter().all(|&x| x <= 0)
            };
            let cross = |p: u32, q: u32, r: u32, s: u32| {
                let (a, b) = (o2(p, q, r), o2(p, q, s));
                if a == 0 && b == 0 {
                    // Collinear: their spans must overlap (along the line's longer axis).
                    let f = |i: u32| {
                        let c = flat(t, i);
                        (c.x, c.y)
                    };
                    let (fp, fq, fr, fs) = (f(p), f(q), f(r), f(s));
                    let along = |c: (f64, f64)| {
                        if (fq.0 - fp.0).abs() >= (fq.1 - fp.1).abs() {
                            c.0
                        } else {
                            c.1
                        }
                    };
                    let (lo1, hi1) = (along(fp).min(along(fq)), along(fp).max(along(fq)));
                    let (lo2, hi2) = (along(fr).min(along(fs)), along(fr).max(along(fs)));
                    return lo1 <= hi2 && lo2 <= hi1;
                }
                a * b <= 0 && o2(r, s, p) * o2(r, s, q) <= 0
            };
            return inside(a) || inside(b) || (0..3).any(|j| cross(a, b, t[j], t[(j + 1) % 3]));
        }
        let s = [
            o3(a, b, t[0], t[1]),
            o3(a, b, t[1], t[2]),
            o3(a, b, t[2], t[0]),
        ];
        s.iter().all(|&x| x >= 0) || s.iter().all(|&x| x <= 0)
    };
    // Sweep along x over bounding boxes.
    let bbox = |t: &[u32; 3]| {
        let p = t.map(|i| v[i as usize]);
        (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]))
    };
    let mut order: Vec<usize> = (0..tris.len()).collect();
    order.sort_by(|&a, &b| bbox(&tris[a]).0.x.total_cmp(&bbox(&tris[b]).0.x));
    let mut bad = 0;
    for (k, &i) in order.iter().enumerate() {
        let (lo, hi) = bbox(&tris[i]);
        for &j in &order[k + 1..] {
            let (lo2, hi2) = bbox(&tris[j]);
            if lo2.x > hi.x {
                break;
            }
            if lo2.cmpgt(hi).any() || lo.cmpgt(hi2).any() {
                continue;
            }
            let (t, u) = (&tris[i], &tris[j]);
            let shared: Vec<u32> = t.iter().copied().filter(|x| u.contains(x)).collect();
            let meets = match shared.len() {
                0 => (0..3)
                    .any(|e| seg_tri(t[e], t[(e + 1) % 3], u) || seg_tri(u[e], u[(e + 1) % 3], t)),
                // Only the edges that do not hold the shared corner can meet the other
                // triangle elsewhere (each other edge leaves the corner off the plane, or
                // lies in it: then its far end must stay outside).
                1 => {
                    let opp = |t: &[u32; 3]| -> (u32, u32) {
                        let r: Vec<u32> = t.iter().copied().filter(|x| *x != shared[0]).collect();
                        (r[0], r[1])
                    };
                    let ((a, b), (p, q)) = (opp(t), opp(u));
                    seg_tri(a, b, u) || seg_tri(p, q, t)
                }
                // Edge neighbours overlap only folded flat onto each other.
                2 => {
                    let (a, b) = (shared[0], shared[1]);
                    let x = *t.iter().find(|x| !shared.contains(x)).unwrap();
                    let y = *u.iter().find(|x| !shared.contains(x)).unwrap();
                    o3(a, b, x, y) == 0 && {
                        let o2 = |p: u32, q: u32, r: u32| {
                            sign(orient2d(flat(t, p), flat(t, q), flat(t, r)))
                        };
                        o2(a, b, x) == o2(a, b, y)
                    }
                }
                _ => true,
            };
            bad += meets as usize;
        }
    }
    bad
}

/// Simplified meshes keep every guarantee of the uniform one: closed, manifold, oriented,
/// no degenerate triangle, the same components and genus, every vertex within the
/// tolerance; no triangle's samples farther from the surface than the tolerance or the
/// farthest sample of the uniform mesh (a collapse may leave a chamfer across a crease no
/// worse than it was); so the volume within the mesh's area times that distance, twice
/// (both meshes lie within it). At equal tolerance, the uniform mesh's own distance from
/// the surface (its flat triangles' sagitta), they have fewer triangles: at most a third on
/// solids of flat faces and on the sphere, whose uniform triangles are marching
/// tetrahedra's.
#[test]
fn simplified_meshes_keep_every_guarantee_with_fewer_triangles() {
    let tolerance = 1e-4;
    for (what, root, res, at_most) in [
        ("sphere", r#"{"type": "sphere", "radius": 0.8}"#, 48, 3.0),
        (
            "torus",
            r#"{"type": "torus", "major_radius": 0.6, "minor_radius": 0.25}"#,
            48,
            1.5,
        ),
        (
            "rotated box",
            r#"{"type": "transform", "rotate": [20, 35, 10], "child": {"type": "box", "half_extents": [0.5, 0.3, 0.2]}}"#,
            48,
            3.0,
        ),
        (
            "two cubes",
            r#"{"type": "union", "children": [{"type": "box", "half_extents": [0.4, 0.4, 0.4]},
                {"type": "transform", "translate": [0.4, 0.3, 0.2], "child": {"type": "box", "half_extents": [0.4, 0.4, 0.4]}}]}"#,
            48,
            3.0,
        ),
        (
            "shell",
            r#"{"type": "shell", "thickness": 0.01, "child": {"type": "sphere", "radius": 0.7}}"#,
            128,
            1.5,
        ),
    ] {
        let prog = program(root);
        let mut ev = Evaluator::new(&prog);
        let tri = |mesh: &zeno::mesh::Mesh, t: &[u32; 3]| t.map(|i| mesh.vertices[i as usize]);
        let opts = Options {
            resolution: res,
            tolerance,
            simplify: false,
            coarsest: res,
        };
        let (u, _) = mesh(&prog, opts).expect("bounded");
        let far = |ev: &mut Evaluator, m: &zeno::mesh::Mesh| {
            (m.triangles.iter())
                .flat_map(|t| zeno::mesh::simplify::triangle_samples(tri(m, t)))
                .fold(0.0f64, |w, q| w.max(ev.eval(q).abs()))
        };
        // At equal tolerance: the one the uniform mesh keeps anyway.
        let tolerance = tolerance.max(far(&mut ev, &u));
        let opts = Options { tolerance, ..opts };
        let (u, ru) = mesh(&prog, opts).expect("bounded");
        let uniform_far = far(&mut ev, &u);
        let tol = tolerance.max(uniform_far);
        let opts = Options {
            simplify: true,
            ..opts
        };
        let (m, r) = mesh(&prog, opts).expect("bounded");
        let c = &r.checks;
        assert!(c.closed && c.manifold && c.oriented, "{what}: {c:?}");
        assert!(c.least_area_ratio > 0.0, "{what}: a degenerate triangle");
        let cu = &ru.checks;
        assert_eq!((c.genus, c.components), (cu.genus, cu.components), "{what}");
        let worst = (m.vertices.iter()).fold(0.0f64, |w, &v| w.max(ev.eval(v).abs()));
        assert!(worst <= tolerance, "{what}: |f| {worst} at a vertex");
        let bound = tol;
        let far = (m.triangles.iter())
            .flat_map(|t| zeno::mesh::simplify::triangle_samples(tri(&m, t)))
            .fold(0.0f64, |w, q| w.max(ev.eval(q).abs()));
        assert!(
            far <= bound + 1e-12,
            "{what}: a sample {far} off, bound {bound}"
        );
        assert_eq!(r.triangles_uniform, ru.triangles, "{what}");
        let area: f64 = (u.triangles.iter())
            .map(|t| {
                let [a, b, c] = tri(&u, t);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum();
        let dv = (c.volume - cu.volume).abs();
        assert!(
            dv <= 2.0 * area * bound,
            "{what}: volume {} against {}",
            c.volume,
            cu.volume
        );
        assert!(
            r.triangles as f64 * at_most <= ru.triangles as f64,
            "{what}: {} triangles of {}",
            r.triangles,
            ru.triangles
        );
    }
}

/// Box edges and CSG creases stay sharp (`mesh::sharpen`). Marching tetrahedra alone cut
/// every crease off by a chamfer up to a cell wide, whose triangles face between the two
/// sides: a band of area at most (crease length) x h, all of it more than 5 degrees off
/// the surface's normal (at 64 cells, 5.6 % of the two cubes' area and 4.8 % of the
/// rotated box's). With a vertex on the crease in each cell and the edges between them
/// flipped in, the triangles on either side lie in their own face: at most a fiftieth of
/// that band stays more than 5 degrees off where the creases run along the grid's axes, and
/// a twentieth on a box turned against them. The volume is the solid's to within the mesh's
/// area times the largest |f| at its triangles' centres, and every other guarantee holds.
#[test]
fn creases_stay_sharp() {
    // (what, scene, total crease length, surface area, volume, share of the band)
    for (what, root, length, area, volume, share) in [
        (
            "box off the grid's planes",
            r#"{"type": "transform", "translate": [0.0123, 0.0234, 0.0345], "child": {"type": "box", "half_extents": [0.5, 0.3, 0.2]}}"#,
            8.0,
            2.48,
            0.24,
            50.0,
        ),
        (
            "rotated box",
            r#"{"type": "transform", "rotate": [20, 35, 10], "child": {"type": "box", "half_extents": [0.5, 0.3, 0.2]}}"#,
            8.0,
            2.48,
            0.24,
            20.0,
        ),
        (
            // Two cubes of side 0.8 overlapping in a box 0.4 x 0.5 x 0.6: 12 edges each,
            // less the parts inside the other, plus the concave creases where they meet.
            "two cubes",
            r#"{"type": "union", "children": [{"type": "box", "half_extents": [0.4, 0.4, 0.4]},
                {"type": "transform", "translate": [0.4, 0.3, 0.2], "child": {"type": "box", "half_extents": [0.4, 0.4, 0.4]}}]}"#,
            2.0 * 9.6 - 2.0 * 1.5,
            2.0 * 3.84 - 2.0 * (0.4 * 0.5 + 0.5 * 0.6 + 0.4 * 0.6),
            2.0 * 0.512 - 0.4 * 0.5 * 0.6,
            50.0,
        ),
    ] {
        let prog = program(root);
        let resolution = 48;
        let opts = Options::at(&prog, resolution);
        let (m, r) = mesh(&prog, opts).expect("bounded");
        let c = &r.checks;
        assert!(c.closed && c.manifold && c.oriented, "{what}: {c:?}");
        assert!(c.least_area_ratio > 0.0, "{what}: a degenerate triangle");
        assert_eq!((c.genus, c.components), (0, 1), "{what}");
        assert!(r.max_abs_f <= opts.tolerance, "{what}: |f| {}", r.max_abs_f);
        assert!(r.sharpened > 0 && r.flips > 0, "{what}: nothing sharpened");
        let bound = prog.nodes[0].info.bound.expect("bounded").radius;
        let h = 2.0 * bound / (resolution as f64 - 2.0);
        let mut ev = Evaluator::new(&prog);
        let off =
            zeno::mesh::geometry::area_off_normal(&mut ev, (&m.vertices, &m.triangles), 5.0, 1e-6);
        let total: f64 = (m.triangles.iter())
            .map(|t| {
                let [a, b, c] = t.map(|i| m.vertices[i as usize]);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum();
        let band = length * h / area;
        assert!(
            off <= band / share,
            "{what}: {off:.4} of the area more than 5 degrees off, the chamfers' band {band:.4}"
        );
        assert!(
            (c.volume - volume).abs() <= total * r.max_centre_f,
            "{what}: volume {} against {volume}",
            c.volume
        );
        eprintln!(
            "{what}: {off:.5} of the area more than 5 degrees off (band {band:.4}); volume {} of {volume}",
            c.volume
        );
        // Simplified, the creases stay as sharp: edges between two crease vertices collapse
        // only along the crease, into one of their ends.
        let (s, rs) = mesh(
            &prog,
            Options {
                simplify: true,
                ..opts
            },
        )
        .expect("bounded");
        let cs = &rs.checks;
        assert!(cs.closed && cs.manifold && cs.oriented, "{what}: {cs:?}");
        assert_eq!((cs.genus, cs.components), (0, 1), "{what}");
        let off_s =
            zeno::mesh::geometry::area_off_normal(&mut ev, (&s.vertices, &s.triangles), 5.0, 1e-6);
        eprintln!(
            "{what}, simplified: {} triangles of {}, {off_s:.5} of the area more than 5 degrees off",
            rs.triangles, r.triangles
        );
        assert!(
            off_s <= band / share,
            "{what}, simplified: {off_s:.4} of the area more than 5 degrees off, the band {band:.4}"
        );
        assert!(
            rs.triangles * 8 <= r.triangles,
            "{what}: {} triangles simplified of {}",
            rs.triangles,
            r.triangles
        );
        // An axis-aligned box (its faces parallel to the grid's planes) comes down to about its 12 triangles
        // (682 when crease vertices could not merge).
        assert!(
            !what.starts_with("box off") || rs.triangles <= 24,
            "{what}: {} triangles simplified",
            rs.triangles
        );
    }
}

#[test]
fn adaptive_meshes_keep_every_guarantee_with_fewer_triangles() {
    use std::f64::consts::PI;
    let tolerance = 1e-3;
    // (what, scene, genus, components, exact volume, has creases)
    for (what, root, genus, components, volume, creased) in [
        (
            "sphere",
            r#"{"type": "sphere", "radius": 0.8}"#,
            0,
            1,
            4.0 / 3.0 * PI * 0.512,
            false,
        ),
        (
            "torus",
            r#"{"type": "torus", "major_radius": 0.6, "minor_radius": 0.25}"#,
            1,
            1,
            2.0 * PI * PI * 0.6 * 0.0625,
            false,
        ),
        (
            "rotated box",
            r#"{"type": "transform", "rotate": [20, 35, 10], "child": {"type": "box", "half_extents": [0.5, 0.3, 0.2]}}"#,
            0,
            1,
            0.24,
            true,
        ),
        (
            "two cubes",
            r#"{"type": "union", "children": [{"type": "box", "half_extents": [0.4, 0.4, 0.4]},
                {"type": "transform", "translate": [0.4, 0.3, 0.2], "child": {"type": "box", "half_extents": [0.4, 0.4, 0.4]}}]}"#,
            0,
            1,
            2.0 * 0.512 - 0.4 * 0.5 * 0.6,
            true,
        ),
        (
            // Thinner than a cell of the coarsest grid: caught by the centre's dip.
            "shell 0.02",
            r#"{"type": "shell", "thickness": 0.01, "child": {"type": "sphere", "radius": 0.7}}"#,
            0,
            2,
            4.0 / 3.0 * PI * (0.71f64.powi(3) - 0.69f64.powi(3)),
            false,
        ),
    ] {
        let prog = program(root);
        // The shell needs cells finer than its thickness where it is meshed.
        let fine = if what.starts_with("shell") { 160 } else { 96 };
        let at = |coarsest: u32| {
            let opts = Options {
                tolerance,
                coarsest,
                ..Options::at(&prog, fine)
            };
            mesh(&prog, opts).expect("bounded")
        };
        let (uniform, u) = at(fine);
        let (m, r) = at(12);
        let c = &r.checks;
        assert!(c.closed && c.manifold && c.oriented, "{what}: {c:?}");
        assert!(c.least_area_ratio > 0.0, "{what}: a degenerate triangle");
        assert_eq!((c.genus, c.components), (genus, components), "{what}");
        let mut ev = Evaluator::new(&prog);
        let (worst, off) = farthest(&mut ev, &m);
        assert!(worst <= tolerance, "{what}: |f| {worst} at a vertex");
        assert!(
            (r.max_centre_f - off).abs() <= 1e-9,
            "{what}: the report's centre |f|"
        );
        // Smooth surfaces: every centre within the tolerance (the checks split the leaves
        // of those that were not); creased ones only where sharpening left a chamfer.
        if !creased {
            assert!(off <= tolerance, "{what}: a centre {off} off");
        }
        let area: f64 = (m.triangles.iter())
            .map(|t| {
                let [a, b, c] = t.map(|i| m.vertices[i as usize]);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum();
        // Each flat triangle lies within about its centre's |f| of the surface (twice it
        // for the sagitta's peak away from the centre).
        assert!(
            (c.volume - volume).abs() <= 2.0 * area * off.max(tolerance),
            "{what}: volume {} against {volume}",
            c.volume
        );
        let most = if what.starts_with("shell") { 1.0 } else { 0.5 };
        assert!(
            (r.triangles as f64) <= most * u.triangles as f64,
            "{what}: {} triangles, uniform {}",
            r.triangles,
            u.triangles
        );
        if creased {
            let mut share = |m: &zeno::mesh::Mesh| {
                zeno::mesh::geometry::area_off_normal(
                    &mut ev,
                    (&m.vertices, &m.triangles),
                    5.0,
                    1e-6,
                )
            };
            let (a, b) = (share(&m), share(&uniform));
            assert!(r.sharpened > 0, "{what}: nothing sharpened");
            // The creases refine to the grid's cells and are sharpened there, as on the
            // uniform grid; what lies beside them may be coarser.
            assert!(
                a <= 3.0 * b + 1e-3,
                "{what}: {a:.4} of the area more than 5 degrees off, uniform {b:.4}"
            );
        }
        eprintln!(
            "{what}: {} triangles against {} uniform ({:?} marching cubes), centre |f| {off:.2e}, volume {:.5} of {volume:.5}",
            r.triangles, u.triangles, u.triangles_marching_cubes, c.volume
        );
    }
}

/// Features down to the tolerance thick are caught whole: a shell and a free plate exactly
/// T thick, on a grid whose cells are finer than T but whose coarsest tetrahedra are many
/// times thicker, mesh closed with the right components and genus 0 (not perforated where
/// a tetrahedron's edge crosses the sheet between two corners outside it).
#[test]
fn sheets_as_thin_as_the_tolerance_come_out_whole() {
    let t = 0.02;
    for (what, root, components) in [
        (
            "shell",
            format!(
                r#"{{"type": "shell", "thickness": {}, "child": {{"type": "sphere", "radius": 0.7}}}}"#,
                t / 2.0
            ),
            2,
        ),
        (
            "plate",
            format!(
                r#"{{"type": "transform", "rotate": [13, 27, 5], "child": {{"type": "box", "half_extents": [0.6, {}, 0.4]}}}}"#,
                t / 2.0
            ),
            1,
        ),
    ] {
        let prog = program(&root);
        let opts = Options {
            tolerance: t,
            coarsest: 8,
            ..Options::at(&prog, 128)
        };
        let bound = prog.nodes[0].info.bound.expect("bounded").radius;
        let h = 2.0 * bound / (128.0 - 2.0);
        assert!(
            h < 0.6 * t,
            "{what}: cells {h} must be finer than the sheet"
        );
        let (m, r) = mesh(&prog, opts).expect("bounded");
        let c = &r.checks;
        assert!(c.closed && c.manifold && c.oriented, "{what}: {c:?}");
        assert!(c.least_area_ratio > 0.0, "{what}: a degenerate triangle");
        assert_eq!((c.genus, c.components), (0, components), "{what}");
        let (worst, _) = farthest(&mut Evaluator::new(&prog), &m);
        assert!(worst <= t, "{what}: |f| {worst} at a vertex");
        eprintln!("{what}: {} triangles", r.triangles);
    }
}
