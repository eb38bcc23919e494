//! Evaluates a [`Program`] at a point in f64: a forward pass maps points through the domain
//! operations (preorder), a backward pass combines values (every node after its descendants).
//! An [`Evaluator`] owns its scratch buffers, so evaluation allocates nothing per point.

pub mod blend;
pub mod deform;
pub mod noise;
pub mod prims;
mod shapes;

pub use shapes::bezier as bezier_point;

use crate::compile::{Op, Program};
use glam::DVec3;

/// Scratch space for evaluating one program; one per thread.
pub struct Evaluator<'p> {
    prog: &'p Program,
    pts: Vec<DVec3>,
    vals: Vec<f64>,
    cols: Vec<DVec3>,
    /// Distance evaluations so far (one per call of `eval`/`eval_color`).
    pub evaluations: u64,
}

impl<'p> Evaluator<'p> {
    pub fn new(prog: &'p Program) -> Self {
        Evaluator {
            prog,
            pts: vec![DVec3::ZERO; prog.n_points],
            vals: vec![0.0; prog.nodes.len()],
            cols: vec![DVec3::ZERO; prog.nodes.len()],
            evaluations: 0,
        }
    }

    pub fn program(&self) -> &'p Program {
        self.prog
    }

    /// The root's signed distance bound at `p`.
    pub fn eval(&mut self, p: DVec3) -> f64 {
        self.evaluations += 1;
        self.run(p);
        self.vals[0]
    }

    /// The value of every node at `p` after `eval` (indexed like `Program::nodes`).
    pub fn node_values(&self) -> &[f64] {
        &self.vals
    }

    /// The root's value and its surface colour at `p` (blends mix their children's colours).
    pub fn eval_color(&mut self, p: DVec3) -> (f64, DVec3) {
        self.eval_color_cone(p, 0.0)
    }

    /// As `eval_color`, for a cone of radius `cone` at `p`: where hard CSG edges pass within
    /// the cone, the children's colours mix in proportion to their coverage (Hart Sect. 3).
    pub fn eval_color_cone(&mut self, p: DVec3, cone: f64) -> (f64, DVec3) {
        self.evaluations += 1;
        self.run(p);
        let prog = self.prog;
        for i in (0..prog.nodes.len()).rev() {
            let kids = prog.kids(i);
            self.cols[i] = if kids.is_empty() {
                prog.nodes[i].color
            } else {
                blend::combine_color(&prog.code[i].op, kids, &self.vals, &self.cols, cone)
            };
        }
        (self.vals[0], self.cols[0])
    }

    fn run(&mut self, p: DVec3) {
        let prog = self.prog;
        self.pts[0] = p;
        for &i in &prog.domain {
            let n = &prog.code[i as usize];
            let q = self.pts[n.pt_in as usize];
            self.pts[n.pt_out as usize] = deform::map_point(&n.op, q);
        }
        for i in (0..prog.code.len()).rev() {
            let n = &prog.code[i];
            let p = self.pts[n.pt_in as usize];
            let kids = prog.kids(i);
            self.vals[i] = match &n.op {
                op if kids.is_empty() => shapes::primitive(op, p),
                op => {
                    let child = self.vals[kids[0] as usize];
                    let v = |k: &u32| self.vals[*k as usize];
                    match op {
                        Op::Union => kids[1..].iter().map(v).fold(child, blend::op_union),
                        Op::Intersection => {
                            kids[1..].iter().map(v).fold(child, blend::op_intersection)
                        }
                        Op::Difference => kids[1..].iter().map(v).fold(child, blend::op_difference),
                        Op::Blend { .. } => blend::fold(op, kids, &self.vals),
                        Op::Complement => blend::op_complement(child),
                        Op::Offset { d } => blend::op_offset(child, *d),
                        Op::Shell { t } => blend::op_shell(child, *t),
                        op => deform::value(op, p, child),
                    }
                }
            };
        }
    }
}

/// Central-difference gradient of the root with step `h` (six samples, Hart Sect. 4.1).
pub fn gradient(ev: &mut Evaluator, p: DVec3, h: f64) -> DVec3 {
    let d = |ev: &mut Evaluator, o: DVec3| ev.eval(p + o) - ev.eval(p - o);
    DVec3::new(
        d(ev, DVec3::X * h),
        d(ev, DVec3::Y * h),
        d(ev, DVec3::Z * h),
    ) / (2.0 * h)
}

/// The root's normalised gradient; `fallback` where it vanishes or is not finite.
pub fn normal(ev: &mut Evaluator, p: DVec3, h: f64, fallback: DVec3) -> DVec3 {
    let g = gradient(ev, p, h);
    let l = g.length();
    if l.is_finite() && l > 0.0 {
        g / l
    } else {
        fallback
    }
}
