//! zeno beside Fidget (mkeeter/fidget: interval tape simplification and a JIT, f32) on the
//! same shapes: Fidget renders a 512x512 heightmap with normals (512 voxels deep), zeno
//! sphere-traces the same object framed alike through a near-orthographic camera (fov 5°
//! from far away), shaded with shadows and with no lights. Both get a pool of two threads
//! and run in alternation; medians of five runs and their ratio are printed.
//!
//! With `--mesh`, the two meshers side by side instead (`meshes`).
//!
//! Fidget's crate is built only for this bench (CI does not build it):
//! `cargo bench --features fidget-bench --bench fidget [-- SCENE.json ...]`,
//! `cargo bench --features fidget-bench --bench fidget -- --mesh`
//! (default: the nine spheres of the Hart asset without its floor, and Barbier's molecule).
//! Scenes may hold spheres, translations, rigid transforms, hard CSG and polynomial smooth
//! unions: the nodes both engines have.

#[path = "common/mesh_shapes.rs"]
mod mesh_shapes;

use fidget::context::Tree;
use glam::DVec3;
use mesh_shapes::{MESH_SHAPES, scene_of};
use std::sync::atomic::AtomicBool;
use std::time::Instant;
use zeno::compile::{Op, Prim, Program, compile};
use zeno::scene::{BlendMode, BlendOp, Camera, NodeKind, Scene, load_file};
use zeno::trace::{AaMode, RenderOptions, render};

const SIZE: u32 = 512;
const RUNS: usize = 5;
const THREADS: usize = 2;

/// The point a node sees, as Fidget expressions of the world point.
type Point = [Tree; 3];

/// Node `i` of `prog` as a Fidget expression of `p`; `None` for nodes Fidget's bench does
/// not translate.
fn to_tree(prog: &Program, i: usize, p: &Point) -> Option<Tree> {
    stacker::maybe_grow(256 * 1024, 64 << 20, || node_tree(prog, i, p))
}

fn node_tree(prog: &Program, i: usize, p: &Point) -> Option<Tree> {
    let kids = prog.kids(i);
    let kid = |k: usize, q: &Point| to_tree(prog, kids[k] as usize, q);
    let fold = |f: &dyn Fn(Tree, Tree) -> Tree| -> Option<Tree> {
        let mut acc = kid(0, p)?;
        for k in 1..kids.len() {
            acc = f(acc, kid(k, p)?);
        }
        Some(acc)
    };
    match &*prog.code[i].op {
        Op::Prim(Prim::Sphere { r }) => {
            let [x, y, z] = p.clone();
            Some((x.square() + y.square() + z.square()).sqrt() - *r as f32)
        }
        Op::Translate { t } => {
            let q = [0, 1, 2].map(|a| p[a].clone() - t[a] as f32);
            kid(0, &q)
        }
        Op::Transform {
            rot_inv,
            t,
            inv_s,
            s,
        } => {
            let d = [0, 1, 2].map(|a| p[a].clone() - t[a] as f32);
            let q = [0, 1, 2].map(|r| {
                let row = rot_inv.row(r) * *inv_s;
                d[0].clone() * row.x as f32
                    + d[1].clone() * row.y as f32
                    + d[2].clone() * row.z as f32
            });
            Some(kid(0, &q)? * *s as f32)
        }
        Op::Prim(Prim::Box { h, r }) => {
            let q = [0, 1, 2].map(|a| p[a].clone().abs() - (h[a] - r) as f32);
            let out = [0, 1, 2].map(|a| q[a].clone().max(0.0));
            let [ox, oy, oz] = out;
            let inside = q[0].clone().max(q[1].clone()).max(q[2].clone()).min(0.0);
            Some((ox.square() + oy.square() + oz.square()).sqrt() + inside - *r as f32)
        }
        Op::Prim(Prim::Torus { major, minor }) => {
            let [x, y, z] = p.clone();
            let ring = (x.square() + z.square()).sqrt() - *major as f32;
            Some((ring.square() + y.square()).sqrt() - *minor as f32)
        }
        Op::Shell { t } => Some(kid(0, p)?.abs() - *t as f32),
        Op::Union => fold(&|a, b| a.min(b)),
        Op::Intersection => fold(&|a, b| a.max(b)),
        Op::Difference => fold(&|a, b| a.max(-b)),
        Op::Blend {
            r,
            mode: BlendMode::Polynomial,
            op: BlendOp::Union,
            inv_lip,
            ..
        } => {
            let r = *r as f32;
            let smin = |a: Tree, b: Tree| {
                let h = (r - (a.clone() - b.clone()).abs()).max(0.0);
                a.min(b) - h.square() / (4.0 * r)
            };
            Some(fold(&smin)? * *inv_lip as f32)
        }
        _ => None,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    if std::env::args().any(|a| a == "--mesh") {
        return meshes();
    }
    let mut paths: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    if paths.is_empty() {
        paths = vec![
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/assets/scenes/nine-spheres.json"
            )
            .into(),
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../shared/bench/barbier2025-molecule.json"
            )
            .into(),
        ];
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(THREADS)
        .stack_size(64 << 20)
        .build()
        .expect("thread pool");
    let fidget_pool = fidget::render::ThreadPool::Custom(
        rayon::ThreadPoolBuilder::new()
            .num_threads(THREADS)
            .build()
            .expect("thread pool"),
    );
    println!(
        "{:<28} {:>10} {:>12} {:>14} {:>12} {:>14}",
        "scene", "fidget s", "zeno s", "zeno no-light", "zeno/fidget", "no-light/fidget"
    );
    for path in paths {
        let name = std::path::Path::new(&path)
            .file_name()
            .map_or(path.clone(), |n| n.to_string_lossy().into_owned());
        let Ok(mut scene) = load_file(std::path::Path::new(&path)) else {
            println!("{name:<28} (does not load)");
            continue;
        };
        // Heightmaps are of bounded objects: floors go.
        if let NodeKind::Union { children } = &mut scene.root.kind {
            children.retain(|c| !matches!(c.kind, NodeKind::Plane { .. }));
        }
        let prog = compile(&scene.root, 1e3);
        let Some(bound) = prog.root().info.bound else {
            println!("{name:<28} (unbounded)");
            continue;
        };
        let (c, r) = (bound.center, bound.radius);
        let xyz = [Tree::x(), Tree::y(), Tree::z()];
        let Some(tree) = pool.install(|| to_tree(&prog, 0, &xyz)) else {
            println!("{name:<28} (holds nodes the bench does not translate)");
            continue;
        };
        let shape = pool.install(|| fidget::jit::JitShape::from(tree));
        let bound_shape = fidget::shape::BoundShape::try_from(shape).expect("no variables");
        // World [-1, 1]^3 onto the bounding sphere's cube.
        let world_to_model = nalgebra::Matrix4::new_translation(&nalgebra::Vector3::new(
            c.x as f32, c.y as f32, c.z as f32,
        )) * nalgebra::Matrix4::new_scaling(r as f32);
        let cfg = fidget::raster::voxel::RenderConfig {
            image_size: fidget::render::VoxelSize::from(SIZE),
            world_to_model,
        };
        let eval = fidget::raster::voxel::EvalConfig {
            threads: Some(&fidget_pool),
            ..Default::default()
        };
        // zeno: the same square, seen along −z from far away.
        let fov = 5f64;
        let distance = r / (fov.to_radians() * 0.5).tan();
        scene.camera = Camera {
            eye: c + DVec3::Z * distance,
            target: c,
            up: DVec3::Y,
            fov_y: Some(fov),
        };
        let mut opts = RenderOptions::from_scene(&scene);
        (opts.width, opts.height) = (SIZE, SIZE);
        opts.max_distance = distance + 3.0 * r;
        opts.aa = AaMode::None;
        opts.threads = Some(THREADS);
        let dark = Scene {
            lights: Some(Vec::new()),
            ..scene.clone()
        };
        let zprog = compile(&scene.root, opts.max_distance);
        // What `zeno render` does by default.
        opts.accel = zeno::accel::Accel::auto(&zprog, opts.width as u64 * opts.height as u64);
        let (mut f, mut z, mut zd) = (Vec::new(), Vec::new(), Vec::new());
        let no = AtomicBool::new(false);
        for _ in 0..RUNS {
            let t = Instant::now();
            let img = fidget::raster::voxel::render(bound_shape.clone(), &cfg, &eval);
            f.push(t.elapsed().as_secs_f64());
            assert!(img.is_some(), "not cancelled");
            let t = Instant::now();
            render(&scene, &zprog, &opts, &no).expect("render");
            z.push(t.elapsed().as_secs_f64());
            let t = Instant::now();
            render(&dark, &zprog, &opts, &no).expect("render");
            zd.push(t.elapsed().as_secs_f64());
        }
        let (f, z, zd) = (median(f), median(z), median(zd));
        println!(
            "{name:<28} {f:>10.3} {z:>12.3} {zd:>14.3} {:>12.2} {:>14.2}",
            z / f,
            zd / f
        );
    }
}

/// What a mesh is, by zeno's checks (`mesh::check`), its largest |f| at a vertex (zeno's
/// f64 evaluator), and the share of its area whose normal is more than 5 degrees off the
/// surface's at the triangle's centre.
fn judged(prog: &Program, v: &[DVec3], t: &[[u32; 3]]) -> String {
    let c = zeno::mesh::check::check(v, t);
    let mut ev = zeno::eval::Evaluator::new(prog);
    let worst = v.iter().fold(0.0f64, |m, &p| m.max(ev.eval(p).abs()));
    let off = zeno::mesh::geometry::area_off_normal(&mut ev, (v, t), 5.0, 1e-6);
    format!(
        "closed {} manifold {} oriented {} volume {:.5} genus {} max|f| {:.1e} >5deg {:.4}",
        c.closed, c.manifold, c.oriented, c.volume, c.genus, worst, off
    )
}

/// zeno's mesher beside Fidget's (Manifold Dual Contouring over its octree) on the same
/// shapes: a grid of 2^depth cells per side over the bounding cube for both (zeno's has a
/// cell to spare on each side), two threads each, medians of `RUNS` alternating runs; the
/// triangles, time, and zeno's checks applied to both meshes.
fn meshes() {
    let fidget_pool = fidget::render::ThreadPool::Custom(
        rayon::ThreadPoolBuilder::new()
            .num_threads(THREADS)
            .build()
            .expect("thread pool"),
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(THREADS)
        .build()
        .expect("thread pool");
    for (name, root, _, _) in MESH_SHAPES {
        let scene = zeno::scene::from_json_str(&scene_of(root), "bench.json").expect("scene");
        let prog = compile(&scene.root, 1e3);
        let bound = prog.root().info.bound.expect("bounded");
        let (c, r) = (bound.center, bound.radius);
        let xyz = [Tree::x(), Tree::y(), Tree::z()];
        let tree = to_tree(&prog, 0, &xyz).expect("translated");
        let shape = fidget::jit::JitShape::from(tree);
        let bound_shape = fidget::shape::BoundShape::try_from(shape).expect("no variables");
        for depth in [6u8, 7] {
            let settings = fidget::mesh::Settings {
                depth,
                world_to_model: nalgebra::Matrix4::new_translation(&nalgebra::Vector3::new(
                    c.x as f32, c.y as f32, c.z as f32,
                )) * nalgebra::Matrix4::new_scaling(r as f32),
                threads: Some(&fidget_pool),
                ..Default::default()
            };
            let opts = zeno::mesh::Options::at(&prog, 1 << depth);
            let (mut ft, mut zt) = (Vec::new(), Vec::new());
            let (mut fm, mut zm) = (None, None);
            for _ in 0..RUNS {
                let t = Instant::now();
                let o = fidget::mesh::Octree::build(&bound_shape, &settings).expect("built");
                fm = Some(o.walk_dual());
                ft.push(t.elapsed().as_secs_f64());
                let t = Instant::now();
                zm = Some(
                    pool.install(|| zeno::mesh::mesh(&prog, opts))
                        .expect("bounded"),
                );
                zt.push(t.elapsed().as_secs_f64());
            }
            let (fm, (zm, zr)) = (fm.expect("run"), zm.expect("run"));
            let fv: Vec<DVec3> = (fm.vertices.iter())
                .map(|p| DVec3::new(p.x as f64, p.y as f64, p.z as f64))
                .collect();
            let ftri: Vec<[u32; 3]> = (fm.triangles.iter())
                .map(|t| [t.x as u32, t.y as u32, t.z as u32])
                .collect();
            println!(
                "{name:<12} 2^{depth}  fidget {:>8} tris {:>7.3} s  {}",
                ftri.len(),
                median(ft),
                judged(&prog, &fv, &ftri)
            );
            println!(
                "{name:<12} 2^{depth}  zeno   {:>8} tris {:>7.3} s  {}  (uniform marching cubes {})",
                zm.triangles.len(),
                median(zt),
                judged(&prog, &zm.vertices, &zm.triangles),
                zr.triangles_marching_cubes.unwrap_or(0)
            );
            // Adaptive, from a grid a quarter as fine, at the uniform mesh's own tolerance
            // (the farthest of its triangles' centres): equal tolerance, fewer triangles.
            let adaptive = zeno::mesh::Options {
                tolerance: zr.max_centre_f.max(opts.tolerance),
                coarsest: 1 << (depth - 2),
                ..opts
            };
            let mut at = Vec::new();
            let mut am = None;
            for _ in 0..RUNS {
                let t = Instant::now();
                am = Some(
                    pool.install(|| zeno::mesh::mesh(&prog, adaptive))
                        .expect("bounded"),
                );
                at.push(t.elapsed().as_secs_f64());
            }
            let (am, ar) = am.expect("run");
            println!(
                "{name:<12} 2^{depth}  zeno adaptive from 2^{} {:>8} tris {:>7.3} s  {}  (tolerance {:.1e}, centres within {:.1e}; {:.2} of uniform marching cubes)",
                depth - 2,
                am.triangles.len(),
                median(at),
                judged(&prog, &am.vertices, &am.triangles),
                adaptive.tolerance,
                ar.max_centre_f,
                am.triangles.len() as f64 / zr.triangles_marching_cubes.unwrap_or(1) as f64
            );
        }
    }
}
