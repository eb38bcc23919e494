//! Issue 19's mesh targets, measured: on each shape, at a tolerance of 1e-3 of its size (the
//! diagonal of its box), zeno's mesh as `zeno mesh --tolerance T` makes it (adaptive from 32
//! to 1024 cells per side, simplified) and with `--no-simplify`, beside uniform marching
//! cubes at equal tolerance: the triangles marching cubes makes on the coarsest uniform grid
//! (doubling from 32 cells per side, up to 512) where marching tetrahedra's triangles there,
//! unsharpened, have their centres within T (the same corner values; marching cubes'
//! triangles are larger, so this favours it). Every mesh is checked: closed, manifold,
//! oriented, genus and volume (against the exact volume where the shape has one), the largest
//! |f| at a vertex and at a triangle's centre, and on creased shapes the share of the area
//! more than 5 degrees off the surface's normal.
//!
//! `cargo bench --bench mesh [-- NAME...]` (names: substrings of the shapes' names; default
//! all seven). Times are whole meshes on this machine's cores, the best of `RUNS`.

#[path = "common/mesh_shapes.rs"]
mod mesh_shapes;

use glam::DVec3;
use mesh_shapes::{MESH_SHAPES, scene_of};
use std::time::Instant;
use zeno::compile::{Program, compile};
use zeno::mesh::{Mesh, Options, Report, mesh};

const RUNS: usize = 3;
const FINEST_UNIFORM: u32 = 512;

/// A shape: its name, program, and exact volume and genus where known.
struct Shape {
    name: String,
    prog: Program,
    exact: Option<(f64, i64)>,
}

fn shapes() -> Vec<Shape> {
    let mut out: Vec<Shape> = MESH_SHAPES
        .iter()
        .map(|&(name, root, volume, genus)| {
            let scene = zeno::scene::from_json_str(&scene_of(root), "bench.json").expect("scene");
            Shape {
                name: name.into(),
                prog: compile(&scene.root, 1e3),
                exact: Some((volume, genus)),
            }
        })
        .collect();
    for (name, path) in [
        (
            "molecule",
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../shared/bench/barbier2025-molecule.json"
            ),
        ),
        (
            "city",
            concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes/city.json"),
        ),
    ] {
        let Ok(scene) = zeno::scene::load_file(std::path::Path::new(path)) else {
            println!("{name}: {path} not found, left out");
            continue;
        };
        let prog = compile(&scene.root, scene.render.max_distance());
        // The city stands on a ground plane: its bounded part, as `--bounded-only`.
        let bounded = prog.root().info.bound.is_some_and(|b| b.radius.is_finite());
        let prog = if bounded {
            prog
        } else {
            zeno::mesh::bounded_part(&prog).expect("something bounded")
        };
        out.push(Shape {
            name: name.into(),
            prog,
            exact: None,
        });
    }
    out
}

/// The best time of `RUNS` meshes, and the last mesh.
fn timed(prog: &Program, opts: Options, runs: usize) -> (f64, Mesh, Report) {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..runs {
        let t = Instant::now();
        let m = mesh(prog, opts).expect("bounded");
        best = best.min(t.elapsed().as_secs_f64());
        last = Some(m);
    }
    let (m, r) = last.expect("a run");
    (best, m, r)
}

/// What the checks say of a mesh.
fn judged(s: &Shape, m: &Mesh, r: &Report) -> String {
    let c = &r.checks;
    // Where the surface has creases, the share of the area whose normal is more than 5
    // degrees off (on smooth shapes, only how coarse the facets are).
    let off = if zeno::mesh::sharpen::may_crease(&s.prog) {
        let mut ev = zeno::eval::Evaluator::new(&s.prog);
        let off =
            zeno::mesh::geometry::area_off_normal(&mut ev, (&m.vertices, &m.triangles), 5.0, 1e-6);
        format!(", {:.3} % of the area >5 deg off", 100.0 * off)
    } else {
        String::new()
    };
    // Flat triangles within T of the surface move the volume by at most the area times T.
    let area: f64 = (m.triangles.iter())
        .map(|t| {
            let [a, b, c] = t.map(|i| m.vertices[i as usize]);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    let exact = match s.exact {
        Some((v, g)) => format!(
            " (exact {v:.5}: {:+.2} %, within area x T = {:.2} %; genus {g} expected)",
            100.0 * (c.volume / v - 1.0),
            100.0 * area * r.tolerance / v
        ),
        None => String::new(),
    };
    format!(
        "closed {} manifold {} oriented {}, {} component(s), genus {}, volume {:.5}{exact}, \
         max |f| {:.2e}, centres {:.2e}{off}",
        c.closed,
        c.manifold,
        c.oriented,
        c.components,
        c.genus,
        c.volume,
        r.max_abs_f,
        r.max_centre_f,
    )
}

fn main() {
    let names: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    for s in shapes() {
        if !names.is_empty() && !names.iter().any(|n| s.name.contains(n.as_str())) {
            continue;
        }
        // The size: the diagonal of a coarse mesh's box.
        let (_, coarse, _) = timed(&s.prog, Options::at(&s.prog, 64), 1);
        let (lo, hi) = (coarse.vertices.iter())
            .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &p| {
                (lo.min(p), hi.max(p))
            });
        let t = 1e-3 * (hi - lo).length();
        let runs = if s.prog.code.len() > 64 { 1 } else { RUNS };
        let adaptive = Options {
            resolution: 1024,
            tolerance: t,
            simplify: true,
            coarsest: 32,
        };
        let (ts, ms, rs) = timed(&s.prog, adaptive, runs);
        let plain = Options {
            simplify: false,
            ..adaptive
        };
        let (tp, mp, rp) = timed(&s.prog, plain, runs);
        // Uniform marching cubes at equal tolerance: marching tetrahedra's centres on the
        // same grid, unsharpened (marching cubes chamfers creases as they do).
        let bound = s.prog.root().info.bound.expect("bounded");
        let mut cubes = None;
        let mut n = 32;
        while n <= FINEST_UNIFORM {
            let grid = zeno::mesh::grid_around(bound, n);
            let surface = zeno::mesh::tets::extract(&s.prog, grid, t, &Default::default())
                .expect("not cancelled");
            let mc = surface.cubes_triangles.unwrap_or(0);
            let centres = surface.centre_f.iter().fold(0.0f64, |m, &f| m.max(f));
            cubes = Some((n, mc, centres <= t));
            if centres <= t {
                break;
            }
            n *= 2;
        }
        let (n, mc, within) = cubes.expect("a uniform grid");
        let mc_text = if within {
            format!("{mc} at {n} cells")
        } else {
            format!("over {mc} (at {n} cells the centres are still over T)")
        };
        println!("{} (T = {t:.3e}): uniform marching cubes {mc_text}", s.name);
        for (what, seconds, (m, r)) in [
            ("--tolerance T", ts, (&ms, &rs)),
            ("--no-simplify", tp, (&mp, &rp)),
        ] {
            println!(
                "  zeno {what:<20} {:>9} triangles {seconds:>7.2} s  {:.3} of marching cubes  {}",
                m.triangles.len(),
                m.triangles.len() as f64 / mc as f64,
                judged(&s, m, r)
            );
        }
    }
}
