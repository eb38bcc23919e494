//! Mesh export: a closed, manifold triangle mesh of a scene's solid whose vertices lie within
//! a tolerance of its surface, with per-node colours, checked and reported.
//!
//! - `bisect`: marching tetrahedra on a conforming bisection hierarchy of the grid, fine
//!   only where flat triangles would leave the surface by more than the tolerance.
//! - `tets`: marching tetrahedra over a grid whose empty and full blocks the Lipschitz bound
//!   proves and skips (`accel::prune` per block).
//! - `sharpen`: a vertex on the crease or corner in each cell the surface bends sharply
//!   through, and edges flipped along the creases (after Kobbelt et al. 2001).
//! - `simplify`: edge collapses that keep the mesh closed and manifold, its vertices within
//!   the tolerance, its triangles within it (or no farther than they were) and off the
//!   creases.
//! - `geometry`: triangle normals, quality, overlap and facing, and the QEF, which the
//!   passes share.
//! - `check`: closedness, manifoldness, orientation, degenerate triangles, volume, genus.
//! - `write`: STL, OBJ with MTL, PLY, GLB and 3MF.

pub mod bisect;
pub mod check;
pub mod geometry;
pub mod polish;
pub mod sharpen;
pub mod simplify;
pub mod tets;
pub mod write;

use crate::compile::Program;
use crate::eval::Evaluator;
use glam::DVec3;

/// A triangle mesh, triangles ordered outward, a colour per vertex.
pub struct Mesh {
    pub vertices: Vec<DVec3>,
    pub colors: Vec<DVec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// What to mesh at: cells per side of the bounding cube, and the largest |f| at a vertex.
#[derive(Copy, Clone, Debug)]
pub struct Options {
    pub resolution: u32,
    pub tolerance: f64,
    /// Collapse edges where the checks allow (`simplify`): several times fewer triangles
    /// on smooth and flat parts, at a few times the meshing time.
    pub simplify: bool,
    /// The coarsest grid (cells per side) the mesh may use where the surface passes: below
    /// `resolution`, cells are refined only where the flat triangles would leave the
    /// surface by more than the tolerance (`bisect`); at it, the grid is uniform (`tets`).
    pub coarsest: u32,
}

/// The share of a simplified mesh's progress that extraction takes: simplifying took 3 to
/// 30 times as long on the assets.
const EXTRACT_SHARE: f64 = 0.2;

/// Programs of more nodes than this are simplified through the octree (`mesh_with`).
const SIMPLIFY_THROUGH_GRID: usize = 64;

/// The most cells per side (vertex keys hold 21 bits per axis).
pub const MAX_RESOLUTION: u32 = 4096;

/// What a mesh is and what it took (printed, and as JSON with `--report`).
#[derive(Clone, Debug)]
pub struct Report {
    pub triangles: usize,
    pub vertices: usize,
    pub checks: check::Checks,
    /// The largest |f| at a vertex (f64, each vertex by its block's pruned program, which is
    /// the scene's there).
    pub max_abs_f: f64,
    /// The largest |f| at a triangle's centre: how far the flat triangles leave the
    /// surface, sampled (a finer grid brings it down as the cell side squared).
    pub max_centre_f: f64,
    /// Triangles of the uniform mesh before simplification.
    pub triangles_uniform: usize,
    /// Triangles uniform marching cubes would make on the same grid (its table's count
    /// from the same corner values): the usual measure of a mesher's economy. Counted on
    /// uniform grids only (an adaptive mesh never evaluates the whole fine grid).
    pub triangles_marching_cubes: Option<usize>,
    pub resolution: u32,
    /// The coarsest grid where the surface passes: `resolution` for a uniform mesh.
    pub coarsest: u32,
    pub tolerance: f64,
    /// Cells given a vertex on their crease or corner, and edges flipped to run along a
    /// crease (`sharpen`).
    pub sharpened: usize,
    pub flips: usize,
    /// Blocks meshed (leaf tetrahedra the surface crosses, adaptively), and blocks (leaves)
    /// the bound proved empty or full.
    pub blocks: usize,
    pub blocks_skipped: usize,
    pub seconds: f64,
    /// The process's peak resident memory, in MB (Linux; 0 elsewhere).
    pub peak_mb: f64,
}

impl Report {
    pub fn json(&self) -> serde_json::Value {
        let c = &self.checks;
        serde_json::json!({
            "triangles": self.triangles,
            "triangles_uniform": self.triangles_uniform,
            "triangles_marching_cubes": self.triangles_marching_cubes,
            "vertices": self.vertices,
            "closed": c.closed,
            "manifold": c.manifold,
            "oriented": c.oriented,
            "least_area_ratio": c.least_area_ratio,
            "max_abs_f": self.max_abs_f,
            "max_centre_f": self.max_centre_f,
            "volume": c.volume,
            "components": c.components,
            "genus": c.genus,
            "resolution": self.resolution,
            "coarsest": self.coarsest,
            "tolerance": self.tolerance,
            "sharpened_cells": self.sharpened,
            "crease_flips": self.flips,
            "blocks": self.blocks,
            "blocks_skipped": self.blocks_skipped,
            "seconds": self.seconds,
            "peak_mb": self.peak_mb,
        })
    }

    /// The uniform mesh's triangles, where simplification removed some.
    pub fn simplified_from(&self) -> Option<usize> {
        (self.triangles < self.triangles_uniform).then_some(self.triangles_uniform)
    }

    pub fn text(&self) -> String {
        let c = &self.checks;
        let before = (self.simplified_from())
            .map_or(String::new(), |n| format!(" ({n} before simplification)"));
        let before = match self.triangles_marching_cubes {
            Some(n) => format!("{before} (uniform marching cubes: {n})"),
            None => before,
        };
        let (grid, blocks) = if self.coarsest < self.resolution {
            (
                format!("from {} to {}", self.coarsest, self.resolution),
                "tetrahedra",
            )
        } else {
            (self.resolution.to_string(), "blocks")
        };
        format!(
            "{} triangles{before}, {} vertices; closed {}, manifold {}, oriented {}; largest |f| \
             at a vertex {:.3e} (tolerance {:.3e}), at a triangle's centre {:.3e}; volume {:.6}; \
             {} component(s), genus {}; {} cells sharpened, {} edges flipped along creases; \
             {grid} cells per side, {} {blocks} meshed, {} proved empty or full; {:.2} s, peak \
             {:.0} MB",
            self.triangles,
            self.vertices,
            c.closed,
            c.manifold,
            c.oriented,
            self.max_abs_f,
            self.tolerance,
            self.max_centre_f,
            c.volume,
            c.components,
            c.genus,
            self.sharpened,
            self.flips,
            self.blocks,
            self.blocks_skipped,
            self.seconds,
            self.peak_mb
        )
    }
}

/// Why a scene has no mesh.
#[derive(Debug, PartialEq)]
pub enum MeshError {
    /// The solid reaches to infinity (a plane, an infinite cylinder...).
    Unbounded,
    /// `Progress::cancel` was set.
    Cancelled,
}

/// A mesh's progress, for a caller on another thread, and its cancel switch (shared with
/// whoever offers the cancel: `Progress::cancelled_by`).
#[derive(Default)]
pub struct Progress {
    pub cancel: std::sync::Arc<std::sync::atomic::AtomicBool>,
    /// Thousandths done.
    permille: std::sync::atomic::AtomicU64,
    /// Thousandths of the whole that the stage now reporting spans (0: all of it).
    span: std::sync::atomic::AtomicU64,
}

impl Progress {
    /// A progress that stops once `cancel` is set.
    pub fn cancelled_by(cancel: std::sync::Arc<std::sync::atomic::AtomicBool>) -> Progress {
        Progress {
            cancel,
            ..Default::default()
        }
    }

    /// The fraction done, in [0, 1].
    pub fn fraction(&self) -> f32 {
        self.permille
            .load(std::sync::atomic::Ordering::Relaxed)
            .min(1000) as f32
            / 1000.0
    }

    pub(crate) fn set(&self, f: f64) {
        let span = match self.span.load(std::sync::atomic::Ordering::Relaxed) {
            0 => 1.0,
            s => s as f64 / 1000.0,
        };
        let v = (f.clamp(0.0, 1.0) * span * 1000.0) as u64;
        self.permille
            .fetch_max(v, std::sync::atomic::Ordering::Relaxed);
    }

    pub(crate) fn cancelled(&self) -> bool {
        self.cancel.load(std::sync::atomic::Ordering::Relaxed)
    }
}

/// The program of `prog`'s bounded part: for a root union with unbounded children (ground
/// planes), the union of the others; `None` where nothing bounded is left.
pub fn bounded_part(prog: &Program) -> Option<Program> {
    let (bound, unbounded) = crate::accel::cells::split_unbounded(prog)?;
    if unbounded.is_empty() {
        return Some(prog.clone());
    }
    let kids: Vec<u32> = (prog.kids(0).iter().copied())
        .filter(|k| !unbounded.contains(k))
        .collect();
    let mut part = crate::accel::cells::subprogram(prog, &kids).0;
    // The union of the bounded children is bounded by their merged spheres.
    part.nodes[0].info.bound = Some(bound);
    Some(part)
}

/// The grid's cell side for a bounding radius `r` at `n` cells per side (a cell to spare
/// on each side of the sphere).
fn cell_side(r: f64, n: u32) -> f64 {
    2.0 * r / (n.max(3) as f64 - 2.0)
}

impl Options {
    /// At `resolution` cells per side, the default tolerance: a 64th of a cell.
    pub fn at(prog: &Program, resolution: u32) -> Options {
        let r = prog.nodes[0].info.bound.map_or(1.0, |b| b.radius);
        Options {
            resolution,
            tolerance: cell_side(r, resolution) / 64.0,
            simplify: false,
            coarsest: resolution,
        }
    }
}

/// The grid of `n` cells per side (rounded up to a power of two) that meshes a solid in
/// `bound`: a cube around the bounding sphere with a cell to spare on each side, so that the
/// surface lies strictly inside the grid (its faces are outside the solid).
pub fn grid_around(bound: crate::compile::Bound, n: u32) -> tets::Grid {
    let r = bound.radius.max(1e-9);
    let h = cell_side(r, n);
    tets::Grid {
        min: bound.center - DVec3::splat(r + h),
        h,
        n: n.next_power_of_two(),
    }
}

/// The mesh of `prog`'s solid.
pub fn mesh(prog: &Program, opts: Options) -> Result<(Mesh, Report), MeshError> {
    mesh_with(prog, opts, &Progress::default())
}

/// As `mesh`, reporting to and cancelled through `progress`.
pub fn mesh_with(
    prog: &Program,
    opts: Options,
    progress: &Progress,
) -> Result<(Mesh, Report), MeshError> {
    let start = std::time::Instant::now();
    let bound = prog.nodes[0]
        .info
        .bound
        .filter(|b| b.radius.is_finite())
        .ok_or(MeshError::Unbounded)?;
    let n = opts.resolution.clamp(2, MAX_RESOLUTION);
    let grid = grid_around(bound, n);
    let r = bound.radius.max(1e-9);
    if opts.simplify {
        // Extraction reports 0.9 at its end: scaled, it spans its share.
        let span = (EXTRACT_SHARE / 0.9 * 1000.0) as u64;
        progress
            .span
            .store(span, std::sync::atomic::Ordering::Relaxed);
    }
    // A large program evaluates through the octree's small cell programs (tori-blend's 20
    // nodes took twice as long that way; the molecule's 3,002 nodes took 140 s at 64 cells
    // through its whole tape). Where it would answer a far cell's bound, the whole program
    // answers (`simplify::Field`).
    let tape = crate::eval::tape::Tape::of(prog);
    let octree = (prog.code.len() > SIMPLIFY_THROUGH_GRID)
        .then(|| crate::accel::grid::Grid::new(prog, (bound.center, r), r, false));
    let locate = octree.as_ref().map(|g| g as &dyn crate::eval::Locate);
    let make = || Evaluator::with_tape(prog, locate, &tape);
    let s = if opts.coarsest < n {
        bisect::extract(grid, (opts.coarsest, opts.tolerance), &make, progress)
    } else {
        tets::extract(prog, grid, opts.tolerance, progress)
    };
    let s = s.ok_or(MeshError::Cancelled)?;
    let mut mesh = Mesh {
        vertices: s.vertices,
        colors: s.colors,
        triangles: s.triangles,
    };
    let known = (s.vertex_f, s.centre_f);
    progress.set(0.9);
    progress.span.store(0, std::sync::atomic::Ordering::Relaxed);
    let levels = (n / opts.coarsest.clamp(2, n)).ilog2();
    let mut sharp = if sharpen::may_crease(prog) && levels > 0 {
        sharpen::sharpen_levels(&mut mesh, (grid, levels), opts.tolerance, make, known)
    } else if sharpen::may_crease(prog) {
        sharpen::sharpen(&mut mesh, grid, opts.tolerance, make, known)
    } else {
        sharpen::unchanged(&mesh, known)
    };
    if progress.cancelled() {
        return Err(MeshError::Cancelled);
    }
    // Edges across creases split at them (simplification does so again at its end).
    let polished = sharp.features.contains(&true);
    if polished {
        let known = (&sharp.features[..], &sharp.centre_f[..]);
        (sharp.features, sharp.centre_f) = polish::polish(&mut mesh, make, opts.tolerance, known);
    }
    let triangles_uniform = mesh.triangles.len();
    if opts.simplify {
        let stop = |done: f64| {
            progress.set(EXTRACT_SHARE + (0.95 - EXTRACT_SHARE) * done);
            progress.cancelled()
        };
        let known = simplify::simplify(
            &mut mesh,
            make,
            opts.tolerance,
            (&sharp.features, &sharp.centre_f),
            &stop,
        );
        if progress.cancelled() {
            return Err(MeshError::Cancelled);
        }
        // The creases sharpened again: the collapses keep vertices beside a crease whose
        // triangles span it.
        if known.0.contains(&true) {
            polish::polish(&mut mesh, make, opts.tolerance, (&known.0, &known.1));
        }
    }
    let (max_abs_f, max_centre_f) = if opts.simplify || polished {
        largest_f(&mesh, &make)
    } else {
        (sharp.max_abs_f, sharp.max_centre_f)
    };
    progress.set(0.95);
    let checks = check::check(&mesh.vertices, &mesh.triangles);
    let report = Report {
        triangles: mesh.triangles.len(),
        vertices: mesh.vertices.len(),
        checks,
        max_abs_f,
        max_centre_f,
        triangles_uniform,
        triangles_marching_cubes: s.cubes_triangles,
        resolution: n,
        coarsest: opts.coarsest.clamp(2, n),
        tolerance: opts.tolerance,
        sharpened: sharp.cells,
        flips: sharp.flips,
        blocks: s.blocks,
        blocks_skipped: s.skipped,
        seconds: start.elapsed().as_secs_f64(),
        peak_mb: peak_mb(),
    };
    progress.set(1.0);
    Ok((mesh, report))
}

/// The largest |f| at a vertex and at a triangle's centre, with an evaluator of the scene
/// per thread from `make`.
fn largest_f<'p>(mesh: &Mesh, make: &(impl Fn() -> Evaluator<'p> + Sync)) -> (f64, f64) {
    use rayon::prelude::*;
    let at_vertex = (mesh.vertices.par_iter())
        .map_init(make, |ev, &v| ev.eval_value(v).abs())
        .reduce(|| 0.0, f64::max);
    let at_centre = (mesh.triangles.par_iter())
        .map_init(make, |ev, t| {
            let c = t.iter().map(|&i| mesh.vertices[i as usize]).sum::<DVec3>() / 3.0;
            ev.eval_value(c).abs()
        })
        .reduce(|| 0.0, f64::max);
    (at_vertex, at_centre)
}

/// Peak resident memory of this process in MB (`VmHWM`), 0 where unknown.
fn peak_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
            let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
            Some(kb / 1024.0)
        })
        .unwrap_or(0.0)
}
