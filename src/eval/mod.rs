//! Evaluates a [`Program`] at a point in f64: a forward pass maps points through the domain
//! operations (preorder), a backward pass combines values (every node after its descendants).
//! An [`Evaluator`] owns its scratch buffers, so evaluation allocates nothing per point.

pub mod blend;
pub mod deform;
pub mod noise;
pub mod prims;
mod shapes;
pub mod tape;

pub use shapes::bezier as bezier_point;
pub use shapes::prim as prim_value;
pub use shapes::sd_bezier_segment_bound;
pub use shapes::{soft_field, soft_key_value};

use crate::compile::{Op, Program};
use glam::DVec3;

/// The program that stands for the whole scene near a point (a spatial acceleration's cell).
#[derive(Copy, Clone)]
pub struct Local<'p> {
    /// The program for colours (and for values where there is no tape). It may be larger
    /// than `tape`'s (a cell's parent's), but equals the scene's wherever `tape` is used.
    pub prog: &'p Program,
    /// The compact form of the cell's own program, for values.
    pub tape: Option<&'p tape::Tape>,
    /// The program's value is a distance bound only inside this ball (centre, radius): outside
    /// it, the evaluator caps the value at the distance to the ball's boundary. `None`: the
    /// program equals the scene's everywhere it is used, so no cap is needed.
    pub valid_in: Option<(DVec3, f64)>,
}

/// What a lookup finds at a point: the program to run there (`None`: the scene's own), or a
/// distance bound proved without evaluating (`Err`).
pub type Located<'a> = Result<Option<Local<'a>>, f64>;

/// A cell's box: its min corner and side, and for a cell far from the surface its centre
/// and the value there, which bound the value anywhere in it (`far_bound`).
pub type CellBox = (DVec3, f64, Option<(DVec3, f64)>);

/// The bound at distance `r` from a point of value `v` far from the surface (|v| > r): it
/// keeps `v`'s sign (Lipschitz 1).
pub fn far_bound(v: f64, r: f64) -> f64 {
    if v > 0.0 { v - r } else { v + r }
}

/// A box (min and max corners) and what every lookup in it answers: a cell's program, or a
/// far cell's centre and the value there (`far_bound`).
pub type Answer<'a> = (DVec3, DVec3, Result<Local<'a>, (DVec3, f64)>);

/// What a lookup (`Locate::locate_in_box`) that found `found` answers in all of `cell`,
/// where it has a box.
pub fn answer<'a>(found: &Located<'a>, cell: Option<CellBox>) -> Option<Answer<'a>> {
    let (lo, side, far) = cell?;
    let hi = lo + DVec3::splat(side);
    match (far, found) {
        (Some(far), _) => Some((lo, hi, Err(far))),
        (None, Ok(Some(local))) => Some((lo, hi, Ok(*local))),
        _ => None,
    }
}

/// `a`'s answer at `p`, where `p` lies in its box.
pub fn answer_at<'a>(a: &Answer<'a>, p: DVec3) -> Option<Result<Local<'a>, f64>> {
    let (lo, hi, found) = a;
    (p.cmpge(*lo).all() && p.cmplt(*hi).all())
        .then(|| found.map_err(|(c, v)| far_bound(v, (p - c).length())))
}

/// Where a spatial acceleration supplies smaller programs than the scene's own (see
/// `crate::accel`). Lookups must be cheap: they happen once per distance evaluation.
pub trait Locate: Sync {
    /// The program to evaluate at `p`; `None` where the scene's own program must be used.
    /// `Err(v)`: a signed distance bound at `p` proved without evaluating anything (outside
    /// every bound, or far from the surface in a cell whose centre value is known).
    fn locate(&self, p: DVec3) -> Result<Option<Local<'_>>, f64>;

    /// As [`Locate::locate`], with the box (min corner, side) of points that the same answer
    /// serves for as long as this acceleration lives, where it has one (for a far cell, the
    /// same bound's centre and value): consecutive samples of a ray mostly fall in one
    /// cell, so the evaluator keeps the last box and skips the lookup inside it.
    fn locate_in_box(&self, p: DVec3) -> (Located<'_>, Option<CellBox>) {
        (self.locate(p), None)
    }

    /// A sphere that holds all of the surface, where this acceleration knows one: a ray that
    /// never comes near it meets nothing (Hart Sect. 2.5.1).
    fn bound(&self) -> Option<crate::compile::Bound> {
        None
    }
}

/// The scene's root union evaluated by a faster route than its program (the tree of
/// `accel::hierarchy`): the union's value, or a distance bound above it where the route
/// skips inexact objects.
pub trait Union: Sync {
    /// The value at `p` and the node evaluations it cost (`vals`, `pts`: scratch; `hint`:
    /// the caller's, kept from one call to the next, which the route may use to go faster).
    fn value(
        &self,
        p: DVec3,
        hint: &mut u32,
        vals: &mut Vec<f64>,
        pts: &mut Vec<DVec3>,
    ) -> (f64, u64);
    /// As `value`, with the surface colour there (as the program's without a cone);
    /// `None` where the route has none to give.
    fn value_color(
        &self,
        p: DVec3,
        scratch: (&mut Vec<f64>, &mut Vec<DVec3>, &mut Vec<DVec3>),
    ) -> Option<(f64, DVec3, u64)>;
}

/// Scratch space for evaluating one program; one per thread.
pub struct Evaluator<'p> {
    prog: &'p Program,
    locate: Option<&'p dyn Locate>,
    /// The program's own tape, where the caller built one (`with_tape`).
    tape: Option<&'p tape::Tape>,
    /// Where the program's own value comes from a faster route (`with_union`).
    union: Option<&'p dyn Union>,
    /// `Union::value`'s hint.
    hint: u32,
    /// While set, `eval` runs this program wherever the point is (see `pin`).
    pinned: Option<Local<'p>>,
    /// The last lookups' boxes (min, max) and the programs they serve, or the far cells'
    /// centre values (`Locate::locate_in_box`), replaced in turn: a ray's consecutive
    /// samples mostly fall in one cell, and rays marched together (`eval_many`) each in
    /// their own. Far cells count: segment tracing through the particles' empty space
    /// walked the octree from its root at every step (30 % of the render).
    boxes: [Option<Answer<'p>>; tape::LANES],
    /// The entry of `boxes` the next lookup replaces.
    next_box: usize,
    pts: Vec<DVec3>,
    vals: Vec<f64>,
    cols: Vec<DVec3>,
    /// Scratch of `eval_many`: the points a tape serves, and its batch.
    pending: Vec<(usize, Local<'p>)>,
    batch: tape::Batch,
    /// Distance evaluations so far (one per call of `eval`/`eval_color`).
    pub evaluations: u64,
    /// Node evaluations so far: what a distance evaluation costs, summed (pruned programs
    /// have fewer nodes; an evaluation skipped by a bound costs none).
    pub node_evaluations: u64,
}

impl<'p> Evaluator<'p> {
    pub fn new(prog: &'p Program) -> Self {
        Evaluator::with_scratch(
            prog,
            (vec![DVec3::ZERO; prog.n_points], vec![0.0; prog.len()]),
        )
    }

    /// As `new`, with scratch buffers from an earlier evaluator (`into_scratch`; `run_on`
    /// grows them as needed): pruning runs one evaluation per cell, and allocating buffers
    /// for the scene's point slots each time cost more than the evaluation.
    pub fn with_scratch(prog: &'p Program, (pts, vals): (Vec<DVec3>, Vec<f64>)) -> Self {
        Evaluator {
            prog,
            locate: None,
            tape: None,
            union: None,
            hint: 0,
            pinned: None,
            boxes: [None; tape::LANES],
            next_box: 0,
            pts,
            vals,
            // Colours only where `eval_color` is used (pruning evaluates values alone).
            cols: Vec::new(),
            pending: Vec::new(),
            batch: tape::Batch::default(),
            evaluations: 0,
            node_evaluations: 0,
        }
    }

    /// The scratch buffers, for `with_scratch`.
    pub fn into_scratch(self) -> (Vec<DVec3>, Vec<f64>) {
        (self.pts, self.vals)
    }

    /// An evaluator whose `eval` asks `locate` for the program to run at each point.
    pub fn with_locate(prog: &'p Program, locate: Option<&'p dyn Locate>) -> Self {
        Evaluator {
            locate,
            ..Evaluator::new(prog)
        }
    }

    /// As `with_locate`, evaluating the program itself through `tape` (its tape, as
    /// `tape::Tape::of` builds it): the same values, faster.
    pub fn with_tape(
        prog: &'p Program,
        locate: Option<&'p dyn Locate>,
        tape: &'p tape::Tape,
    ) -> Self {
        Evaluator {
            tape: Some(tape),
            ..Evaluator::with_locate(prog, locate)
        }
    }

    /// This evaluator, finding the program's own value (where no `Locate` supplies a
    /// smaller program) through `union`.
    pub fn with_union(self, union: Option<&'p dyn Union>) -> Self {
        Evaluator { union, ..self }
    }

    pub fn program(&self) -> &'p Program {
        self.prog
    }

    /// Distance and node evaluations since the last call, and resets both.
    pub fn take_counts(&mut self) -> (u64, u64) {
        let counts = (self.evaluations, self.node_evaluations);
        self.evaluations = 0;
        self.node_evaluations = 0;
        counts
    }

    /// The program to run at `p`: the pinned one, the `Locate`'s, or the evaluator's own.
    /// `Err(v)`: a bound proves the signed value `v`, so nothing needs evaluating.
    fn local_at(&mut self, p: DVec3) -> Result<Local<'p>, f64> {
        if let Some(local) = self.pinned {
            return Ok(local);
        }
        if let Some(found) = self.boxes.iter().flatten().find_map(|a| answer_at(a, p)) {
            return found;
        }
        let own = self.own();
        let Some(l) = self.locate else {
            return Ok(own);
        };
        let (found, cell) = l.locate_in_box(p);
        if let Some(a) = answer(&found, cell) {
            self.boxes[self.next_box] = Some(a);
            self.next_box = (self.next_box + 1) % tape::LANES;
        }
        found.map(|f| f.unwrap_or(own))
    }

    /// The scene's own program, where no `Locate` supplies another.
    fn own(&self) -> Local<'p> {
        Local {
            prog: self.prog,
            tape: self.tape,
            valid_in: None,
        }
    }

    /// The route to evaluate `local` through, where it is the scene's own program and the
    /// evaluator has one.
    fn tree_for(&self, local: &Local) -> Option<&'p dyn Union> {
        let same_tape = match (local.tape, self.tape) {
            (Some(a), Some(b)) => std::ptr::eq(a, b),
            (a, b) => a.is_none() && b.is_none(),
        };
        self.union.filter(|_| {
            same_tape && local.valid_in.is_none() && std::ptr::eq(local.prog, self.prog)
        })
    }

    /// The union's value at `p` through `tree`.
    fn run_tree(&mut self, tree: &dyn Union, p: DVec3) -> f64 {
        let (v, nodes) = tree.value(p, &mut self.hint, &mut self.vals, &mut self.pts);
        self.node_evaluations += nodes;
        v
    }

    /// The root's signed distance bound at `p`.
    pub fn eval(&mut self, p: DVec3) -> f64 {
        self.evaluations += 1;
        match self.local_at(p) {
            Ok(local) => self.run_local(local, p),
            Err(d) => d,
        }
    }

    /// `local`'s value at `p` (through the union's tree where it is the scene's own).
    fn run_local(&mut self, local: Local<'p>, p: DVec3) -> f64 {
        if let Some(tree) = self.tree_for(&local) {
            return self.run_tree(tree, p);
        }
        let v = match local.tape {
            Some(t) => {
                self.node_evaluations += t.nodes() as u64;
                t.run(p, &mut self.vals, &mut self.pts)
            }
            None => {
                self.run_on(local.prog, p);
                self.vals[0]
            }
        };
        cap(v, local.valid_in, p)
    }

    /// The root's value at `p`, not a bound: a cell's program where the `Locate` gives one
    /// (the scene's own value there, for a grid without local constants), else the scene's
    /// program, where a bound proved without evaluating (a far cell's) would be `eval`'s.
    /// One lookup: a second would walk the octree again wherever its cell is still being
    /// refined, and count as a second use of the cell.
    pub fn eval_value(&mut self, p: DVec3) -> f64 {
        match self.local_at(p) {
            Err(_) => self.eval_scene(p),
            Ok(local) => {
                self.evaluations += 1;
                self.run_local(local, p)
            }
        }
    }

    /// `eval` at each of `points`, into `out`: points that one tape serves (rays in one cell)
    /// are evaluated together (`tape::Tape::run_batch`), with the same values and counts.
    pub fn eval_many(&mut self, points: &[DVec3], out: &mut Vec<f64>) {
        out.clear();
        out.resize(points.len(), 0.0);
        self.evaluations += points.len() as u64;
        let mut pending = std::mem::take(&mut self.pending);
        pending.clear();
        for (k, &p) in points.iter().enumerate() {
            match self.local_at(p) {
                Err(d) => out[k] = d,
                Ok(local) if let Some(tree) = self.tree_for(&local) => {
                    out[k] = self.run_tree(tree, p);
                }
                Ok(local) if local.tape.is_some() => pending.push((k, local)),
                Ok(local) => {
                    self.run_on(local.prog, p);
                    out[k] = cap(self.vals[0], local.valid_in, p);
                }
            }
        }
        let mut lanes = [DVec3::ZERO; tape::LANES];
        let mut vals = [0.0; tape::LANES];
        let mut which = [(0usize, None); tape::LANES];
        while let Some(&(_, first)) = pending.first() {
            let tape = first.tape.expect("pending points have tapes");
            // The points this tape serves, up to a batch of them, leave `pending`.
            let mut n = 0;
            pending.retain(|&(k, local)| {
                let same = n < tape::LANES && local.tape.is_some_and(|t| std::ptr::eq(t, tape));
                if same {
                    (lanes[n], which[n]) = (points[k], (k, local.valid_in));
                    n += 1;
                }
                !same
            });
            // A batch computes only its lanes: from two on it beats one by one (the
            // molecule at 160x120, whose tiles' rays spread over many cells: 0.48 s against
            // 0.50 s with batches from four lanes on); a lone point keeps `run`'s register.
            if n >= 2 {
                tape.run_batch(&lanes[..n], &mut self.batch, &mut vals);
            } else {
                for l in 0..n {
                    vals[l] = tape.run(lanes[l], &mut self.vals, &mut self.pts);
                }
            }
            self.node_evaluations += (n * tape.nodes()) as u64;
            for l in 0..n {
                let (k, valid_in) = which[l];
                out[k] = cap(vals[l], valid_in, points[k]);
            }
        }
        self.pending = pending;
    }

    /// The scene's own program's value at `p`, whatever the `Locate` would supply. A cell's
    /// program, a bound proved without evaluating, and a local program capped near its
    /// ball's boundary are all lower bounds of it, right for stepping but not for estimating
    /// how near a ray passes to the surface (soft shadows): they make penumbrae darker in
    /// specks where samples fall near a cell's boundary.
    pub fn eval_scene(&mut self, p: DVec3) -> f64 {
        if self.locate.is_none() && self.pinned.is_none() {
            return self.eval(p);
        }
        self.evaluations += 1;
        if let Some(tree) = self.union {
            return self.run_tree(tree, p);
        }
        if let Some(t) = self.tape {
            self.node_evaluations += t.nodes() as u64;
            return t.run(p, &mut self.vals, &mut self.pts);
        }
        self.run_on(self.prog, p);
        self.vals[0]
    }

    /// Makes `eval` use the program that stands for the scene at `p` until `unpin`, so that
    /// the samples of a finite difference around `p` all see one function.
    pub fn pin(&mut self, p: DVec3) {
        self.pinned = self.local_at(p).ok();
    }

    pub fn unpin(&mut self) {
        self.pinned = None;
    }

    /// The value of every node at `p` after `eval` without a `Locate` (indexed like
    /// `Program::nodes`).
    pub fn node_values(&self) -> &[f64] {
        &self.vals
    }

    /// Point slot `k` after `eval` without a `Locate` (see `Instr::pt_in`).
    pub fn point(&self, k: u32) -> DVec3 {
        self.pts[k as usize]
    }

    /// The root's value and its surface colour at `p` (blends mix their children's colours).
    pub fn eval_color(&mut self, p: DVec3) -> (f64, DVec3) {
        self.eval_color_cone(p, 0.0)
    }

    /// As `eval_color`, for a cone of radius `cone` at `p`: where hard CSG edges pass within
    /// the cone, the children's colours mix in proportion to their coverage (Hart Sect. 3).
    pub fn eval_color_cone(&mut self, p: DVec3, cone: f64) -> (f64, DVec3) {
        self.evaluations += 1;
        // Colours need the node values, so a point a bound skips is evaluated in full.
        let local = self.local_at(p).unwrap_or(self.own());
        if let Some(tree) = self.tree_for(&local)
            && cone <= 0.0
            && let Some((v, c, nodes)) =
                tree.value_color(p, (&mut self.vals, &mut self.pts, &mut self.cols))
        {
            self.node_evaluations += nodes;
            return (v, c);
        }
        let Local {
            prog,
            tape,
            valid_in,
        } = local;
        if let Some(t) = tape
            && cone <= 0.0
        {
            // A cone mixes the colours of every child within it, which a tape's binary
            // steps cannot; without one the tape's colours are the program's.
            self.node_evaluations += t.nodes() as u64;
            let (v, c) = t.run_color(p, &mut self.vals, &mut self.pts, &mut self.cols);
            return (cap(v, valid_in, p), c);
        }
        self.run_on(prog, p);
        if self.cols.len() < prog.len() {
            self.cols.resize(prog.len(), DVec3::ZERO);
        }
        for i in (0..prog.len()).rev() {
            let kids = prog.kids(i);
            self.cols[i] = if kids.is_empty() {
                prog.code[i].color.as_dvec3()
            } else {
                blend::combine_color(&prog.code[i].op, kids, &self.vals, &self.cols, cone)
            };
        }
        (cap(self.vals[0], valid_in, p), self.cols[0])
    }

    fn run_on(&mut self, prog: &Program, p: DVec3) {
        if self.vals.len() < prog.len() {
            self.vals.resize(prog.len(), 0.0);
        }
        if self.pts.len() < prog.n_points {
            self.pts.resize(prog.n_points, DVec3::ZERO);
        }
        self.node_evaluations += prog.code.len() as u64;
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
            self.vals[i] = match &*n.op {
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

/// A local program's value, capped where it is valid only inside a ball: the true distance
/// from `p` is at least the distance to the surface inside the ball or to the ball's boundary.
#[inline]
fn cap(v: f64, valid_in: Option<(DVec3, f64)>, p: DVec3) -> f64 {
    match valid_in {
        Some((c, r)) => {
            let room = (r - (p - c).length()).max(0.0);
            v.clamp(-room, room)
        }
        None => v,
    }
}

/// Central-difference gradient of the root with step `h` (six samples, Hart Sect. 4.1).
pub fn gradient(ev: &mut Evaluator, p: DVec3, h: f64) -> DVec3 {
    let d = |ev: &mut Evaluator, o: DVec3| ev.eval(p + o) - ev.eval(p - o);
    ev.pin(p);
    let g = DVec3::new(
        d(ev, DVec3::X * h),
        d(ev, DVec3::Y * h),
        d(ev, DVec3::Z * h),
    ) / (2.0 * h);
    ev.unpin();
    g
}

/// `g` normalised; `fallback` where it vanishes or is not finite.
pub fn unit_or(g: DVec3, fallback: DVec3) -> DVec3 {
    let l = g.length();
    if l.is_finite() && l > 0.0 {
        g / l
    } else {
        fallback
    }
}
