//! Straight-line code: one statement per node, optionally culling costly children of unions
//! by their bounding spheres.

use super::super::{Op, Program};
use super::exprs::*;
use super::params::param_count;
use std::collections::BTreeSet;
use std::fmt::Write;

/// Scene cost (see `node_cost`) from which culled code also tests the root's bounding sphere
/// first: far outside it the distance to the sphere is returned with no evaluation (Hart
/// Sect. 2.5.2; lava, muscle, rock).
/// Only for a bounded root (a heuristic: if an edit unbounds it, its parameters make the
/// test always fail, so the code stays correct until the next structural change).
pub(super) fn root_culled(prog: &Program) -> bool {
    prog.root().info.bound.is_some()
        && prog
            .code
            .iter()
            .map(|ins| node_cost(&ins.op))
            .sum::<usize>()
            >= CULL_MIN_COST
}

/// A ray farther than this fraction of the root's radius from its sphere steps by the
/// sphere's distance; nearer, the scene is evaluated (a ray heading for the sphere would
/// otherwise creep up to it).
pub const ROOT_CULL_MARGIN: f32 = 0.25;

/// Children cheaper than this (in node evaluations, see `node_cost`) are evaluated
/// unconditionally: on lavapipe the test and the divergent branch cost more than a
/// translated sphere (nine spheres: 45 % slower with every child culled; the default scene
/// 2x faster with its noise-displaced rock culled).
const CULL_MIN_COST: usize = 10;

/// Rough cost of evaluating one node: noise octaves, Bezier segments and soft-object keys
/// each count as one.
fn node_cost(op: &Op) -> usize {
    match op {
        Op::Displace { octaves, .. } => 4 * *octaves as usize,
        Op::BezierTube { segments, .. } => segments.len(),
        Op::SoftObjects { keys, .. } => keys.len(),
        _ => 1,
    }
}

/// The (union, child) pairs whose bounding spheres culled code tests, in preorder: the
/// children costing at least `CULL_MIN_COST` of every union with several children
/// (topology only, so edits keep the pipeline). Their spheres follow the nodes' parameters,
/// one vec4 each.
pub fn culled_children(prog: &Program) -> Vec<(usize, usize)> {
    let mut size: Vec<usize> = prog.code.iter().map(|ins| node_cost(&ins.op)).collect();
    for i in (0..prog.code.len()).rev() {
        size[i] += prog
            .kids(i)
            .iter()
            .map(|&k| size[k as usize])
            .sum::<usize>();
    }
    let mut out = Vec::new();
    for (i, ins) in prog.code.iter().enumerate() {
        if matches!(*ins.op, Op::Union) && prog.kids(i).len() > 1 {
            out.extend(
                prog.kids(i)
                    .iter()
                    .filter(|&&k| size[k as usize] >= CULL_MIN_COST)
                    .map(|&k| (i, k as usize)),
            );
        }
    }
    out
}

pub(super) struct Gen<'a> {
    pub(super) prog: &'a Program,
    pub(super) offsets: Vec<u32>,
    pub(super) needs: BTreeSet<&'static str>,
}

impl Gen<'_> {
    pub(super) fn point_code(&mut self, out: &mut String) {
        let prog = self.prog;
        for &i in &prog.domain {
            let i = i as usize;
            let ins = &prog.code[i];
            let p = format!("p{}", ins.pt_in);
            let site = Site::Fixed(self.offsets[i]);
            let e = point_expr(&ins.op, &p, site).unwrap_or(p);
            let _ = writeln!(out, "    let p{} = {e};", ins.pt_out);
        }
    }

    /// `let v{i} = …;` for every node, children first. N-ary folds accumulate in a `var`, so
    /// expressions stay shallow however many children a node has (naga recurses per level).
    pub(super) fn value_code(&mut self, out: &mut String) {
        let prog = self.prog;
        for i in (0..prog.code.len()).rev() {
            let ins = &prog.code[i];
            let kids = prog.kids(i);
            let site = Site::Fixed(self.offsets[i]);
            self.needs.extend(needs_of(&ins.op));
            let p = format!("p{}", ins.pt_in);
            let e = if kids.is_empty() {
                leaf_expr(&ins.op, &p, site)
            } else if kids.len() > 2 {
                let _ = writeln!(out, "    var a{i} = v{};", kids[0]);
                for &kid in &kids[1..] {
                    let step = fold_expr(&ins.op, &format!("a{i}"), &format!("v{kid}"), site);
                    let _ = writeln!(out, "    a{i} = {step};");
                }
                finish_expr(&ins.op, &p, &format!("a{i}"), site)
            } else {
                let folded = kids[1..].iter().fold(format!("v{}", kids[0]), |acc, k| {
                    fold_expr(&ins.op, &acc, &format!("v{k}"), site)
                });
                finish_expr(&ins.op, &p, &folded, site)
            };
            let _ = writeln!(out, "    let v{i} = {e};");
        }
    }

    /// Culled code for the subtree of `i`, nested in blocks: each point and value computed
    /// where it is needed, and each child of a union in a block entered only where its
    /// bounding sphere (vec4 `base + 4 j` for the j-th pair of `pairs`) is nearer than the
    /// union's running minimum. A skipped child's sphere distance is at least that minimum,
    /// so the union's value stays a lower bound of the distance.
    pub(super) fn culled_code(
        &mut self,
        i: usize,
        pairs: &[(usize, usize)],
        base: usize,
        ind: &str,
        out: &mut String,
    ) {
        let prog = self.prog;
        let ins = &prog.code[i];
        let kids = prog.kids(i);
        self.needs.extend(needs_of(&ins.op));
        let site = Site::Fixed(self.offsets[i]);
        let p = format!("p{}", ins.pt_in);
        if matches!(*ins.op, Op::Union) && kids.len() > 1 {
            // Cheap children first, so the minimum the culled ones are tested against is
            // as small as it gets.
            let culled = |k: &u32| pairs.iter().position(|&pair| pair == (i, *k as usize));
            let order = kids
                .iter()
                .filter(|k| culled(k).is_none())
                .chain(kids.iter().filter(|k| culled(k).is_some()));
            let _ = writeln!(out, "{ind}var v{i} = 3.4e38;");
            for k in order {
                let inner = match culled(k) {
                    Some(j) => {
                        let o = base + 4 * j;
                        let _ = writeln!(
                            out,
                            "{ind}if (length({p} - pv3({o}u)) - pget({}u) < v{i}) {{",
                            o + 3
                        );
                        format!("{ind}    ")
                    }
                    None => ind.to_string(),
                };
                self.culled_code(*k as usize, pairs, base, &inner, out);
                let step = fold_expr(&ins.op, &format!("v{i}"), &format!("v{k}"), site);
                let _ = writeln!(out, "{inner}v{i} = {step};");
                if culled(k).is_some() {
                    let _ = writeln!(out, "{ind}}}");
                }
            }
            return;
        }
        if ins.pt_in != ins.pt_out {
            let e = point_expr(&ins.op, &p, site).unwrap_or_else(|| p.clone());
            let _ = writeln!(out, "{ind}let p{} = {e};", ins.pt_out);
        }
        for &k in kids {
            self.culled_code(k as usize, pairs, base, ind, out);
        }
        let e = if kids.is_empty() {
            leaf_expr(&ins.op, &p, site)
        } else {
            let folded = kids[1..].iter().fold(format!("v{}", kids[0]), |acc, k| {
                fold_expr(&ins.op, &acc, &format!("v{k}"), site)
            });
            finish_expr(&ins.op, &p, &folded, site)
        };
        let _ = writeln!(out, "{ind}let v{i} = {e};");
    }

    /// Colour statements (after `value_code`): `c{i}` for every node.
    pub(super) fn color_code(&mut self, out: &mut String) {
        let prog = self.prog;
        for i in (0..prog.code.len()).rev() {
            let ins = &prog.code[i];
            let kids = prog.kids(i);
            let k = self.offsets[i];
            if kids.is_empty() {
                let at = k as usize + param_count(&ins.op, true) - 3;
                let _ = writeln!(out, "    let c{i} = pv3({at}u);");
                continue;
            }
            let k0 = kids[0];
            if fold_step(&ins.op).is_none() || kids.len() == 1 {
                let _ = writeln!(out, "    let c{i} = c{k0};");
                continue;
            }
            let site = Site::Fixed(k);
            let (a, ac) = (format!("ba{i}"), format!("bc{i}"));
            let _ = writeln!(out, "    var {a} = v{k0};\n    var {ac} = c{k0};");
            for &kk in &kids[1..] {
                let (v, cv) = (format!("v{kk}"), format!("c{kk}"));
                let mix = color_step(&ins.op, &a, &ac, &v, &cv, site);
                let step = fold_expr(&ins.op, &a, &v, site);
                let _ = writeln!(out, "    {mix} {a} = {step};");
            }
            let _ = writeln!(out, "    let c{i} = {ac};");
        }
    }

    /// `HIT_LEAF` statements (after `value_code`): the first leaf, in preorder, of least
    /// |value|, the CPU picking rule (`App::pick`), so the preview's leaf ids name the node a
    /// click would select. Strict `<` keeps the first of equal values.
    pub(super) fn leaf_code(&self, out: &mut String) {
        let prog = self.prog;
        let mut leaves = (0..prog.code.len()).filter(|&i| prog.kids(i).is_empty());
        let Some(first) = leaves.next() else {
            return;
        };
        let _ = writeln!(out, "    var hb = abs(v{first});\n    HIT_LEAF = {first}u;");
        for i in leaves {
            let _ = writeln!(
                out,
                "    if (abs(v{i}) < hb) {{\n        hb = abs(v{i});\n        HIT_LEAF = {i}u;\n    }}"
            );
        }
    }
}
