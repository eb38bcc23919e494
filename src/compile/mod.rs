//! Lowers a scene's node tree into a flat [`Program`] in preorder, with each node's evaluation
//! data, Lipschitz constant, bounding sphere and *exact*/*convex* flags (Hart Sect. 2 and the
//! appendices). Evaluation (`eval`) runs the program forwards for points and backwards for
//! values, so deep trees need no recursion at evaluation time.
//!
//! Convention: every node's output is a signed distance *bound* (Lipschitz constant <= 1).
//! A node whose raw function has Lipschitz constant λ > 1 divides by λ (Hart Theorem 1), so
//! parents always combine bounds. `NodeInfo::lipschitz` reports λ of the raw function.

pub mod layout;
mod lower;
pub mod wgsl;

pub use lower::compile;

use crate::basis::Lattice;
use crate::scene::{BlendMode, BlendOp, Falloff, NodeId};
use glam::{DMat3, DVec3, Vec3};
use std::sync::Arc;

/// A sphere that contains a node's surface (in the node's input space).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Bound {
    pub center: DVec3,
    pub radius: f64,
}

impl Bound {
    pub fn merge(a: Bound, b: Bound) -> Bound {
        let d = (b.center - a.center).length();
        if d + b.radius <= a.radius {
            return a;
        }
        if d + a.radius <= b.radius {
            return b;
        }
        let radius = (d + a.radius + b.radius) * 0.5;
        let center = if d > 0.0 {
            a.center + (b.center - a.center) * ((radius - a.radius) / d)
        } else {
            a.center
        };
        Bound { center, radius }
    }

    pub fn grow(self, by: f64) -> Bound {
        Bound {
            center: self.center,
            radius: self.radius + by.max(0.0),
        }
    }

    /// Signed distance from `p` to this sphere.
    pub fn distance(&self, p: DVec3) -> f64 {
        (p - self.center).length() - self.radius
    }
}

/// What the compiler proved about a node.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeInfo {
    /// Lipschitz constant of the node's raw function given bounds as children (output is
    /// divided by it, so the node's value has Lipschitz constant <= 1).
    pub lipschitz: f64,
    /// Where the value is positive (outside the solid) it equals the distance to the surface;
    /// inside it is still a bound. Accelerations that need exact distances use this.
    pub exact: bool,
    /// The solid is convex (Hart Sect. 2.5.5 may use it).
    pub convex: bool,
    /// A sphere containing the surface, if the node is bounded.
    pub bound: Option<Bound>,
    /// For chains of polynomial smooth unions: `bound` is this sphere (the merged spheres
    /// of the blended operands) grown by `gap`, and the value is at least the distance to
    /// this sphere minus `gap`. Elsewhere equal to `bound` with no gap.
    pub core: Option<Bound>,
    pub gap: f64,
    /// Why the bound only holds on a domain the child may leave (twist, taper, bend, repeat).
    pub warning: Option<String>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct BezierSegment {
    pub p: [DVec3; 4],
    /// The curve in the power basis, B(t) = c0 + t (c1 + t (c2 + t c3)): Newton's steps
    /// take the point and both derivatives from one Horner pass.
    pub coef: [DVec3; 4],
    /// The curve at t = i / BEZIER_PIECES: the chord end points of the pieces.
    pub samples: [DVec3; BEZIER_PIECES + 1],
    /// The pieces' chords by coordinate (x, y, z rows of all pieces: their starts, the
    /// `samples`, and samples[i + 1] − samples[i]), so that their bounds are computed
    /// together in vector registers; and 1 / each chord's squared length (0 for a
    /// degenerate one).
    pub starts_soa: [[f64; BEZIER_PIECES]; 3],
    pub chords_soa: [[f64; BEZIER_PIECES]; 3],
    pub inv_chord_len2: [f64; BEZIER_PIECES],
    /// Bounding sphere of the control polygon (contains the segment).
    pub hull: Bound,
    /// Chord-error bound of each of the `BEZIER_PIECES` pieces: (3/4) M / N².
    pub chord_error: f64,
}

pub const BEZIER_PIECES: usize = 8;

#[derive(Clone, Debug, PartialEq)]
pub struct SoftKeyData {
    pub center: DVec3,
    pub radius: f64,
    pub radius2: f64,
    pub weight: f64,
}

/// Expands `kinds::leaf_ops!` into `Prim`: each leaf evaluation with its parameters, whose
/// declaration order is the named layout both the upload and the WGSL call read.
macro_rules! prim_table {
    ($( $V:ident { $( $f:ident : $t:ty ),* } => $fun:ident; )*) => {
        /// A primitive's evaluation data: the parameters of its distance function.
        #[derive(Clone, Debug, PartialEq)]
        pub enum Prim { $( $V { $( $f: $t ),* } ),* }

        impl Prim {
            /// Every primitive's distance function (tests check each has both twins).
            pub const FUNCTIONS: &'static [&'static str] = &[$(stringify!($fun)),*];

            /// One primitive of every kind, its parameters zero: the generated code of a
            /// kind does not depend on its numbers (the universal interpreter's catalogue).
            pub fn every_kind() -> Vec<Prim> {
                vec![$( Prim::$V { $( $f: Default::default() ),* } ),*]
            }

            /// The distance function of this name in `src/eval/prims.rs` and `shaders/`.
            pub fn function(&self) -> &'static str {
                match self { $( Prim::$V { .. } => stringify!($fun) ),* }
            }

            /// The named parameter layout: (name, floats) in upload order.
            pub fn layout(&self) -> &'static [(&'static str, u32)] {
                match self { $( Prim::$V { .. } => &[ $( (stringify!($f), <$t as layout::Param>::FLOATS) ),* ] ),* }
            }

            /// Number of floats of the parameters.
            pub fn param_count(&self) -> usize {
                self.layout().iter().map(|(_, n)| *n as usize).sum()
            }

            /// Appends the parameters to the upload, in layout order.
            pub fn write_params(&self, out: &mut Vec<f32>) {
                match self { $( Prim::$V { $($f),* } => { $( layout::Param::push($f, out); )* } ),* }
            }
        }
    };
}

crate::kinds::leaf_ops!(prim_table);

/// Or-patterns of [`Op`] by role, for the arms of exhaustive matches where a whole role is
/// treated alike ("not a domain operation: the point passes through"). A new `Op` variant
/// joins one role; every match that spells that role's members out one by one (where the
/// maths differs) fails to compile until it handles the variant.
macro_rules! op_leaves {
    () => {
        $crate::compile::Op::Prim(_)
            | $crate::compile::Op::BezierTube { .. }
            | $crate::compile::Op::SoftObjects { .. }
    };
}
/// N-ary nodes that fold their children's values (see [`op_leaves`]).
macro_rules! op_folds {
    () => {
        $crate::compile::Op::Union
            | $crate::compile::Op::Intersection
            | $crate::compile::Op::Difference
            | $crate::compile::Op::Blend { .. }
    };
}
/// Operations on one child's value alone (see [`op_leaves`]).
macro_rules! op_unary {
    () => {
        $crate::compile::Op::Complement
            | $crate::compile::Op::Offset { .. }
            | $crate::compile::Op::Shell { .. }
    };
}
/// Domain operations: they map the point their child sees (see [`op_leaves`]).
macro_rules! op_domain {
    () => {
        $crate::compile::Op::Transform { .. }
            | $crate::compile::Op::Translate { .. }
            | $crate::compile::Op::Linear { .. }
            | $crate::compile::Op::Taper { .. }
            | $crate::compile::Op::Twist { .. }
            | $crate::compile::Op::Bend { .. }
            | $crate::compile::Op::Repeat { .. }
            | $crate::compile::Op::Mirror { .. }
    };
}
pub(crate) use {op_domain, op_folds, op_leaves, op_unary};

/// Evaluation data of one node. Lengths are in the node's input space.
#[derive(Clone, Debug, PartialEq)]
pub enum Op {
    /// A primitive with a fixed parameter layout (`kinds::leaf_ops!`).
    Prim(Prim),
    BezierTube {
        segments: Arc<[BezierSegment]>,
        r: f64,
    },
    SoftObjects {
        keys: Arc<[SoftKeyData]>,
        threshold: f64,
        falloff: Falloff,
        inv_lip: f64,
        /// Contains every positive key's sphere, hence the solid.
        bound: Bound,
    },
    Union,
    Intersection,
    Difference,
    Complement,
    Blend {
        r: f64,
        mode: BlendMode,
        degree: f64,
        op: BlendOp,
        inv_lip: f64,
    },
    Offset {
        d: f64,
    },
    Shell {
        t: f64,
    },
    /// child point = rot_inv (p − t) / s; value = s · child.
    Transform {
        rot_inv: DMat3,
        t: DVec3,
        s: f64,
        inv_s: f64,
    },
    /// A transform that only translates (the common case, kept cheap).
    Translate {
        t: DVec3,
    },
    Linear {
        inv: DMat3,
        inv_lip: f64,
    },
    Taper {
        axis: usize,
        start: f64,
        end: f64,
        length: f64,
        rho: f64,
        inv_lip: f64,
    },
    Twist {
        rate: f64,
        rho: f64,
        inv_lip: f64,
    },
    Bend {
        k: f64,
        r_in: f64,
        r_out: f64,
        inv_lip: f64,
    },
    Repeat {
        period: DVec3,
        /// Copies per axis (0 = unlimited).
        count: [u32; 3],
        /// Distance beyond a cell face within which no neighbour copy lies, if the child fits.
        gap: Option<f64>,
    },
    Mirror {
        mask: [bool; 3],
    },
    Displace {
        amp: f64,
        freq: f64,
        octaves: u32,
        beta: u32,
        lattice: Arc<Lattice>,
        inv_lip: f64,
    },
}

/// The part of a node that evaluation and pruning read, kept apart from [`PNode`]: the
/// accelerations' per-cell programs hold only these (see `Program::nodes`).
#[derive(Clone, Debug)]
pub struct Instr {
    /// Shared by every copy of the node in the accelerations' pruned programs, so that a
    /// copy costs 40 bytes, not the 168 of an inline `Op` (a 3x3 matrix and more).
    pub op: Arc<Op>,
    /// Surface colour (`PNode::color`), for colour evaluation; f32 keeps the instruction
    /// small (colours reach the image through 8 or 16 bits).
    pub color: Vec3,
    /// The node's bound holds only on a domain its child may leave (`NodeInfo::warning`).
    pub warned: bool,
    /// Point slot this node reads.
    pub pt_in: u32,
    /// Point slot its children read (equals `pt_in` unless the node is a domain operation).
    pub pt_out: u32,
    /// Range of `Program::children` holding this node's children (program indices).
    pub kids: (u32, u32),
}

// The octree's byte budget buys cells by this size (`accel::grid`).
const _: () = assert!(std::mem::size_of::<Instr>() <= 40);

/// What the compiler knows about one node of the flat program (indexed like `Program::code`).
#[derive(Clone, Debug)]
pub struct PNode {
    pub id: NodeId,
    pub type_name: &'static str,
    /// Surface colour of primitives (inherited from ancestors when the node has none).
    pub color: DVec3,
    pub depth: u32,
    pub info: NodeInfo,
}

/// A scene's node tree lowered to a flat list in preorder (every node before its descendants).
#[derive(Clone, Debug)]
pub struct Program {
    /// What the compiler knows per node; empty in the pruned programs of `accel` (which
    /// only evaluation reads), so that thousands of cells stay small.
    pub nodes: Vec<PNode>,
    pub code: Vec<Instr>,
    pub children: Vec<u32>,
    pub n_points: usize,
    /// Indices of the domain operations, in preorder (the forward pass visits only these).
    pub domain: Vec<u32>,
}

impl Program {
    pub fn kids(&self, i: usize) -> &[u32] {
        let (a, b) = self.code[i].kids;
        &self.children[a as usize..b as usize]
    }

    /// The compiler's knowledge of the root (not available on pruned programs).
    pub fn root(&self) -> &PNode {
        &self.nodes[0]
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.code.len()
    }

    pub fn is_empty(&self) -> bool {
        self.code.is_empty()
    }
}

/// Default colour of surfaces that neither they nor their ancestors colour.
pub const DEFAULT_COLOR: DVec3 = DVec3::new(0.8, 0.8, 0.8);
