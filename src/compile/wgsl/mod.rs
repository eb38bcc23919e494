//! WGSL generation from a program's *topology*: node kinds, tree shape, list lengths and
//! choices (blend mode, axis, falloff). Every number lives in a parameter buffer read by slot,
//! so editing a value rewrites the buffer and never the shader; the hash of the generated text
//! is the topology hash that keys the pipeline cache. Only the WGSL functions the scene uses
//! are emitted (no noise without noise nodes, no shadow loop without lights).

mod exprs;
mod interface;
mod library;
pub mod looped;
mod params;
pub mod pruned;
mod straight;
pub mod universal;

pub use interface::*;
pub use library::{Block, LIBRARY, blocks};
pub use params::{param_count, param_offsets};
pub use straight::{ROOT_CULL_MARGIN, culled_children};

use library::{library, route_params, strip_lights};
use params::v3;
use straight::{Gen, root_culled};

use super::Program;
use std::collections::BTreeSet;
use std::fmt::Write;

/// A generated shader.
#[derive(Clone, Debug)]
pub struct Shader {
    pub source: String,
    /// Hash of `source`: equal hashes mean equal pipelines.
    pub topology_hash: u64,
    /// Length of the parameter buffer the shader reads (looped code: its uniform array, which
    /// may be longer than `params`; pad with zeros).
    pub param_len: usize,
    /// Parameters come from a uniform buffer of `param_len` rounded up to whole vec4s.
    pub uniform_params: bool,
    /// The library blocks emitted (for tests: a scene gets only what it needs).
    pub blocks: Vec<String>,
}

/// The parameter buffer of a program: every number the shader reads, laid out by
/// [`param_offsets`]. Values only: rewriting it never needs a new pipeline.
pub fn params(prog: &Program) -> Vec<f32> {
    params_as(prog, Code::for_program(prog))
}

/// Straight-line code (one statement per node), the same with bounding-sphere culling in
/// unions, or looped code (an interpreter of the tree held as data, [`looped`]).
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Code {
    Straight,
    /// Straight-line code whose unions evaluate a child only where its bounding sphere is
    /// nearer than the children evaluated so far (Hart Sect. 2.5.2, Fig. 4 without the
    /// ordering): `sdf` only; colours (at hits) evaluate everything.
    Culled,
    Looped,
    /// Looped code over a grid of cells with the program pruned for each ([`pruned`]).
    Pruned,
}

impl Code {
    /// Looped code from `looped::LOOPED_MIN_NODES` nodes on; below, culled where a union has
    /// several children (`bounds`, the GPU's part of `auto`).
    pub fn for_program(prog: &Program) -> Code {
        Code::with_bounds(prog, true)
    }

    /// As `for_program`, with culling only if `bounds`.
    pub fn with_bounds(prog: &Program, bounds: bool) -> Code {
        if bounds
            && prog.code.len() >= looped::LOOPED_MIN_NODES
            && crate::accel::cells::split_unbounded(prog).is_some()
        {
            Code::Pruned
        } else {
            Code::unpruned(prog, bounds)
        }
    }

    /// What `with_bounds` gives where the scene gets no grid of pruned programs.
    pub fn unpruned(prog: &Program, bounds: bool) -> Code {
        if looped::wanted(prog) {
            Code::Looped
        } else if bounds && (!culled_children(prog).is_empty() || root_culled(prog)) {
            Code::Culled
        } else {
            Code::Straight
        }
    }
}

/// The parameter buffer of `prog` for code of the given kind.
pub fn params_as(prog: &Program, code: Code) -> Vec<f32> {
    match pruned::grid_for(prog, code) {
        Some(g) => g.params,
        None => params_for(prog, code, None),
    }
}

/// As [`params_as`], with the grid of pruned code built by the caller (`None`: the scene has
/// none, and gets the code `Code::unpruned` chooses).
pub fn params_for(prog: &Program, code: Code, grid: Option<&pruned::Grid>) -> Vec<f32> {
    let code = resolve(prog, code, grid);
    if code == Code::Pruned
        && let Some(g) = grid
    {
        return g.params.clone();
    }
    if code == Code::Looped {
        let origin: Vec<u32> = (0..prog.code.len() as u32).collect();
        return looped::block(prog, &looped::switches(prog), &origin, 0, None);
    }
    let mut out = Vec::new();
    params::node_params(prog, &mut out);
    if code == Code::Culled {
        // The culled children's spheres, then the root's.
        for kid in culled_children(prog).into_iter().map(|(_, k)| k).chain([0]) {
            match prog.nodes[kid].info.bound {
                Some(b) if b.radius.is_finite() => {
                    v3(b.center, &mut out);
                    out.push(b.radius as f32);
                }
                // An unbounded node is always evaluated: its "sphere" is everything.
                _ => out.extend([0.0, 0.0, 0.0, f32::MAX]),
            }
        }
    }
    out
}

/// The most loop iterations and node evaluations one `sdf` call of `prog` costs in code of
/// the given kind: a node each (interpreted: the loop's iterations, [`looped::loop_cost`]),
/// plus the lists its leaves loop over and the octaves of its noise. The renderer divides
/// its per-dispatch node budget by this.
pub fn eval_cost(prog: &Program, code: Code) -> u32 {
    let nodes = if matches!(code, Code::Looped | Code::Pruned) {
        looped::loop_cost(prog)
    } else {
        prog.code.len()
    };
    eval_cost_of(prog, nodes)
}

/// [`eval_cost`] of `prog` whose code takes `nodes` evaluations before its lists and
/// octaves.
pub(super) fn eval_cost_of(prog: &Program, nodes: usize) -> u32 {
    use crate::compile::Op;
    let lists: usize = prog
        .code
        .iter()
        .map(|ins| match &*ins.op {
            Op::BezierTube { segments, .. } => segments.len(),
            Op::SoftObjects { keys, .. } => keys.len(),
            Op::Displace { octaves, .. } => *octaves as usize,
            _ => 0,
        })
        .sum();
    (nodes + lists).min(u32::MAX as usize) as u32
}

/// Generates the preview shader of `prog` for a scene with `light_count` lights.
pub fn generate(prog: &Program, light_count: usize) -> Shader {
    generate_as(prog, light_count, Code::for_program(prog))
}

/// The code a scene gets: pruned code without a grid falls back to what `Code::unpruned`
/// chooses.
pub fn resolve(prog: &Program, code: Code, grid: Option<&pruned::Grid>) -> Code {
    match (code, grid) {
        (Code::Pruned, None) => Code::unpruned(prog, true),
        _ => code,
    }
}

/// As [`generate`], with the kind of code chosen by the caller (tests compare them).
pub fn generate_as(prog: &Program, light_count: usize, code: Code) -> Shader {
    generate_for(
        prog,
        light_count,
        code,
        pruned::grid_for(prog, code).as_ref(),
    )
}

/// As [`generate_as`], with the grid of pruned code built by the caller.
pub fn generate_for(
    prog: &Program,
    light_count: usize,
    code: Code,
    grid: Option<&pruned::Grid>,
) -> Shader {
    let code = resolve(prog, code, grid);
    let (offsets, node_params) = param_offsets(prog);
    let (functions, needs, param_len, uniform_params) = if let (Code::Pruned, Some(g)) =
        (code, grid)
    {
        let l = pruned::functions(prog, g);
        let len = g.params.len();
        (l.functions, l.needs, len, len <= UNIFORM_PARAMS_MAX)
    } else if code == Code::Looped {
        let l = looped::functions(prog);
        let block = l.code_words + node_params + prog.code.len();
        // Round the uniform array up to a power of two so that most edits keep the text.
        let len = block.next_power_of_two();
        let uniform = len <= UNIFORM_PARAMS_MAX;
        let len = if uniform { len } else { block.div_ceil(4) * 4 };
        (l.functions, l.needs, len, uniform)
    } else {
        let mut g = Gen {
            prog,
            offsets,
            needs: BTreeSet::new(),
        };
        let mut points = String::new();
        g.point_code(&mut points);
        let mut values = String::new();
        g.value_code(&mut values);
        let mut colors = String::new();
        g.color_code(&mut colors);
        g.leaf_code(&mut colors);
        let (sdf_body, len) = if code == Code::Culled {
            let pairs = culled_children(prog);
            let mut body = String::new();
            let o = node_params + 4 * pairs.len();
            let _ = writeln!(
                body,
                "    let root_gap = length(p0 - pv3({o}u)) - pget({}u);\n    \
                 if (root_gap > {ROOT_CULL_MARGIN:?} * pget({}u)) {{\n        return root_gap;\n    }}",
                o + 3,
                o + 3
            );
            g.culled_code(0, &pairs, node_params, "    ", &mut body);
            (body, o + 4)
        } else {
            (format!("{points}{values}"), node_params)
        };
        let f = format!(
            "fn sdf(p0: vec3<f32>) -> f32 {{\n{sdf_body}    return v0;\n}}\n\n\
             fn sdf_color(p0: vec3<f32>) -> vec3<f32> {{\n{points}{values}{colors}    return c0;\n}}\n"
        );
        (f, g.needs, len, len <= UNIFORM_PARAMS_MAX)
    };

    assemble(
        &functions,
        &needs,
        light_count > 0,
        uniform_params.then(|| param_len.div_ceil(4).max(1)),
        param_len,
    )
}

/// The whole shader around the scene functions: the frame and bindings, the constants,
/// and the library blocks `needs` (with their own needs) in library order, the light code
/// only with `lights`; parameters in a uniform array of `uniform_vec4s` or in storage.
fn assemble(
    functions: &str,
    needs: &BTreeSet<&'static str>,
    lights: bool,
    uniform_vec4s: Option<usize>,
    param_len: usize,
) -> Shader {
    let mut src = String::new();
    src.push_str("// Generated by zeno from the scene's topology; parameters live in P.\n");
    src.push_str(&frame_wgsl());
    src.push_str(&bindings_wgsl(uniform_vec4s));
    src.push_str(&super::layout::wgsl_constants());
    src.push('\n');
    // Set by `sdf_color` (evaluated once per hit, by `shade`) as a side effect: the hit's
    // leaf costs no evaluation of its own.
    src.push_str("// The preorder index of the leaf nearest the point of the last sdf_color.\n");
    src.push_str("var<private> HIT_LEAF: u32;\n\n");
    src.push_str(functions);
    src.push('\n');

    let mut wanted: Vec<&str> = needs.iter().copied().collect();
    wanted.extend(["trace_main", "present_main", "eval_main", "threshold"]);
    if lights {
        wanted.push("finish_shadow");
    }
    let lib = library();
    let mut emitted: BTreeSet<String> = BTreeSet::new();
    while let Some(name) = wanted.pop() {
        if emitted.contains(name) {
            continue;
        }
        if let Some(b) = lib.get(name) {
            emitted.insert(name.to_string());
            wanted.extend(b.needs.iter().map(String::as_str));
        }
    }
    // Emit in library order, so the text (and its hash) depends only on the set.
    let mut names = Vec::new();
    for (_, file) in LIBRARY {
        for b in blocks(file) {
            if emitted.contains(&b.name) {
                let mut text = b.text;
                if !lights {
                    text = strip_lights(&text);
                }
                src.push_str(&text);
                src.push('\n');
                names.push(b.name);
            }
        }
    }
    let src = route_params(&src);
    Shader {
        topology_hash: hash(&src),
        source: src,
        param_len,
        uniform_params: uniform_vec4s.is_some(),
        blocks: names,
    }
}

/// FNV-1a, 64 bits: stable across runs and platforms (unlike `DefaultHasher`).
pub fn hash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Parses and validates WGSL with naga; the error names the generated source line.
pub fn validate(source: &str) -> Result<naga::Module, String> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| e.emit_to_string(source))?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .map_err(|e| e.emit_to_string(source))?;
    Ok(module)
}
