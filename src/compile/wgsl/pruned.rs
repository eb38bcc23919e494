//! Pruned code for large scenes: the looped interpreter ([`super::looped`]) over a grid of
//! cells, each with the scene's program pruned for it (`accel::cells`, Barbier et al. 2025).
//! An evaluation finds its point's cell and interprets that cell's (small) program; outside
//! the grid's cube, the distance to the bounded part's sphere stands for it (with the
//! scene's unbounded part, a ground plane, evaluated beside). The shader's text depends only
//! on the scene's node kinds and the deepest cell program, so most edits rewrite the buffer.
//!
//! Parameter buffer: the grid header (cube minimum, cell side; cells per side, outside
//! program or -1; sphere centre and radius), the cell table (each cell's program's first
//! word), then the programs' blocks ([`looped::block`]) and the outside program's.

use super::looped::{self, Looped};
use crate::accel::cells::{self, Cells};
use crate::compile::Program;

/// Words of the grid header.
const GRID_HEADER: usize = 12;

/// The grid pruned code of `prog` needs: `None` for other code, see [`cells_of`].
pub fn cells_for(prog: &Program, code: super::Code) -> Option<Cells> {
    (code == super::Code::Pruned)
        .then(|| cells_of(prog))
        .flatten()
}

/// The grid of `prog`, or `None` where the scene has no bounded part or a cell's program
/// nests too deep for the interpreter.
pub fn cells_of(prog: &Program) -> Option<Cells> {
    let (bound, unbounded) = cells::split_unbounded(prog)?;
    let outside = (!unbounded.is_empty()).then(|| cells::subprogram(prog, &unbounded));
    if outside.as_ref().is_some_and(|(p, _)| !looped::fits(p)) {
        return None;
    }
    let c = cells::build(prog, bound, outside, looped::fits)?;
    // WebGPU's default storage binding limit (128 MiB) holds the buffer, or no grid.
    (param_len(prog, &c) * 4 <= MAX_BYTES).then_some(c)
}

/// The most bytes the grid's parameter buffer may take.
const MAX_BYTES: usize = 128 << 20;

/// Words of the parameter buffer of `prog`'s grid (as [`params`] writes it), without
/// writing it.
pub fn param_len(prog: &Program, cells: &Cells) -> usize {
    let block = |p: &Program| {
        let own: usize = (0..p.code.len())
            .filter(|&i| matches!(p.code[i].op, crate::compile::Op::SoftObjects { .. }))
            .map(|i| super::param_count(&p.code[i].op, p.kids(i).is_empty()))
            .sum();
        (4 + 4 * looped::event_count(p) + own + p.code.len()).div_ceil(4) * 4
    };
    GRID_HEADER
        + 2 * cells.cell.len()
        + super::param_offsets(prog).1.div_ceil(4) * 4
        + cells
            .programs
            .iter()
            .chain(cells.outside.as_ref())
            .map(|(p, _)| block(p))
            .sum::<usize>()
}

/// The parameter buffer of `prog`'s grid.
pub fn params(prog: &Program, cells: &Cells) -> Vec<f32> {
    let sw = looped::switches(prog);
    let n = cells.cell.len();
    let table = GRID_HEADER + 2 * n;
    // The scene's parameters once, which the cells' programs read.
    let (offsets, _) = super::param_offsets(prog);
    let mut blocks = Vec::new();
    super::params::node_params(prog, &mut blocks);
    blocks.resize(blocks.len().div_ceil(4) * 4, 0.0);
    let shared = Some((table, offsets.as_slice()));
    let mut starts = Vec::with_capacity(cells.programs.len());
    for (p, origin) in &cells.programs {
        starts.push(table + blocks.len());
        let b = looped::block(p, &sw, origin, table + blocks.len(), shared);
        blocks.extend(b);
    }
    let outside = cells.outside.as_ref().map(|(p, origin)| {
        let at = table + blocks.len();
        let b = looped::block(p, &sw, origin, at, shared);
        blocks.extend(b);
        at as f32
    });
    let min = cells.bound.center - glam::DVec3::splat(cells.half);
    let c = cells.bound.center;
    let mut out = vec![
        min.x as f32,
        min.y as f32,
        min.z as f32,
        (2.0 * cells.half / cells.side as f64) as f32,
        cells.side as f32,
        outside.unwrap_or(-1.0),
        0.0,
        0.0,
        c.x as f32,
        c.y as f32,
        c.z as f32,
        cells.bound.radius as f32,
    ];
    for (&i, &far) in cells.cell.iter().zip(&cells.far) {
        if i == cells::FAR {
            out.extend([-1.0, far as f32]);
        } else {
            out.extend([starts[i as usize] as f32, 0.0]);
        }
    }
    out.extend(blocks);
    debug_assert_eq!(out.len(), param_len(prog, cells));
    out
}

/// The scene functions: locate the cell, interpret its program.
pub fn functions(prog: &Program, cells: &Cells) -> Looped {
    let frames = cells
        .programs
        .iter()
        .chain(cells.outside.as_ref())
        .map(|(p, _)| looped::frame_depth(p))
        .max()
        .unwrap_or(0);
    let mut l = looped::interpreter(prog, &looped::switches(prog), frames);
    l.functions.push_str(&format!(
        "// The program for p: its cell's (x), or outside the cube the unbounded part's, or none
// (x < 0), with a bound that stands for the rest (y): +inf in a cell with a program, the
// far cell's centre bound less the distance to the centre, outside the cube the bounded
// part's sphere distance.
fn locate(p: vec3<f32>) -> vec2<f32> {{
    let g0 = pget4(0u);
    let g1 = pget4(4u);
    let q = (p - g0.xyz) / g0.w;
    let side = g1.x;
    if (all(q >= vec3<f32>(0.0)) && all(q < vec3<f32>(side))) {{
        let c = vec3<u32>(q);
        let s = u32(side);
        let k = {GRID_HEADER}u + 2u * (c.x + s * (c.y + s * c.z));
        let start = pget(k);
        if (start >= 0.0) {{
            return vec2<f32>(start, bitcast<f32>(0x7f800000u));
        }}
        let v = pget(k + 1u);
        let r = length(p - (g0.xyz + (vec3<f32>(c) + 0.5) * g0.w));
        return vec2<f32>(-1.0, sign(v) * (abs(v) - r));
    }}
    let g2 = pget4(8u);
    return vec2<f32>(g1.y, length(p - g2.xyz) - g2.w);
}}

fn sdf(p: vec3<f32>) -> f32 {{
    let at = locate(p);
    if (at.x < 0.0) {{
        return at.y;
    }}
    return min(scene_eval(p, false, u32(at.x)).w, at.y);
}}

fn sdf_color(p: vec3<f32>) -> vec3<f32> {{
    let at = locate(p);
    if (at.x < 0.0) {{
        HIT_LEAF = 0xffffffffu;
        return vec3<f32>(0.0);
    }}
    return scene_eval(p, true, u32(at.x)).xyz;
}}
"
    ));
    l
}

/// The most node evaluations (events and list entries) one evaluation costs.
pub fn eval_cost(cells: &Cells) -> u32 {
    cells
        .programs
        .iter()
        .chain(cells.outside.as_ref())
        .map(|(p, _)| super::eval_cost(p, super::Code::Looped))
        .max()
        .unwrap_or(1)
}
