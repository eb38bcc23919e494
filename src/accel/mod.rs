//! Accelerations of sphere tracing that skip what a scene does not need, each switchable:
//! Hart's object-list enhancements (bounding-volume heap, triangle inequality, convexity:
//! Sect. 2.5.2-2.5.5, traced by `trace::list_march` over [`objects::Objects`]),
//! over-relaxation (Keinert et al. 2014), Lipschitz pruning per octree cell (Barbier et al.
//! 2025) with the root's bounding sphere outside the cells, and local Lipschitz constants of
//! soft objects per cell (Hart Sect. 2.5.4; the local bounds of Galin et al. 2020). None may
//! change the picture beyond the tracer's epsilon; `auto` picks per scene what pays off.

pub mod cells;
pub mod frustum;
pub mod grid;
pub mod hierarchy;
pub mod objects;
pub mod prune;
pub mod shift;
pub mod soft;

use crate::compile::{Op, Program};
use std::fmt;

/// Which accelerations a trace uses.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct Accel {
    /// Hart Fig. 4: the root's union visited in order of bounding-sphere distance.
    pub bounds: bool,
    /// Hart Fig. 4 over a tree of bounding boxes of the root's hard unions' objects
    /// ([`hierarchy`]), in every evaluation of the scene's own program.
    pub hierarchy: bool,
    /// Hart Fig. 5: objects skipped while their last distance minus the way since exceeds
    /// the nearest distance.
    pub triangle: bool,
    /// Hart Theorem 4 and Corollary 4.1 for exact convex objects.
    pub convex: bool,
    /// Over-relaxed steps with Keinert et al.'s fallback (ω = [`RELAX_OMEGA`]).
    pub relax: bool,
    /// Lipschitz constants of only the soft-object keys near the ray's cell (local bounds,
    /// Hart Sect. 2.5.4 and Galin et al. 2020); implies the cells of `prune`.
    pub segment: bool,
    /// Per-cell pruned programs (Barbier et al. 2025), and outside the cells the distance to
    /// the root's bounding sphere instead of an evaluation (Hart Sect. 2.5.2).
    pub prune: bool,
    /// Pruning per tile of the picture and slab of depth along the view (Keeter 2020), in an
    /// octree over the view frustum (`frustum`), with `prune`'s cells for the points outside
    /// it (shadow rays).
    pub tiles: bool,
}

/// The names `--accel` takes.
pub const NAMES: [&str; 8] = [
    "bounds",
    "hierarchy",
    "triangle",
    "convex",
    "relax",
    "segment",
    "prune",
    "tiles",
];

/// Most objects `auto` traces as a list: each step orders every object by its lower bound,
/// so past a few dozen (the city asset: 1,700) the pruned cells are cheaper.
const MAX_AUTO_OBJECTS: usize = 32;
/// Below this many pixels, `auto` finds the union of more objects than `MAX_AUTO_OBJECTS`
/// through their tree alone rather than building pruned cells (the city, 1,366 objects:
/// at 160x120 0.33 s against 1.0 s pruned, at 480x360 2.0-2.2 s against 2.3 s, at 640x480
/// 3.8 s against 3.4 s; the cells' building pays off over many rays).
const TREE_BELOW_PIXELS: u64 = 250_000;
/// Programs of this many nodes are pruned by `auto` (below, the cell lookup costs more than
/// the nodes it saves).
const PRUNE_FROM: usize = 18;

/// Over-relaxation factor of `relax`.
pub const RELAX_OMEGA: f64 = 1.5;

impl Accel {
    pub const NONE: Accel = Accel {
        bounds: false,
        hierarchy: false,
        triangle: false,
        convex: false,
        relax: false,
        segment: false,
        prune: false,
        tiles: false,
    };

    /// The flag called `name` (one of `NAMES`).
    fn flag(&mut self, name: &str) -> Option<&mut bool> {
        match name {
            "bounds" => Some(&mut self.bounds),
            "hierarchy" => Some(&mut self.hierarchy),
            "triangle" => Some(&mut self.triangle),
            "convex" => Some(&mut self.convex),
            "relax" => Some(&mut self.relax),
            "segment" => Some(&mut self.segment),
            "prune" => Some(&mut self.prune),
            "tiles" => Some(&mut self.tiles),
            _ => None,
        }
    }

    /// Flags as (name, on), in `NAMES` order.
    fn flags(&self) -> [(&'static str, bool); 8] {
        [
            ("bounds", self.bounds),
            ("hierarchy", self.hierarchy),
            ("triangle", self.triangle),
            ("convex", self.convex),
            ("relax", self.relax),
            ("segment", self.segment),
            ("prune", self.prune),
            ("tiles", self.tiles),
        ]
    }

    /// The object-list march is needed (any of Hart's list enhancements).
    pub fn list(&self) -> bool {
        self.bounds || self.triangle || self.convex
    }

    /// What pays off for `prog`, from `zeno bench` and `zeno render --accel` timings on the
    /// assets (issue 6's notes):
    /// - Hart's list enhancements, all three, where the root's union has a convex object or
    ///   at least four objects, at most `MAX_AUTO_OBJECTS`, each under `PRUNE_FROM` nodes
    ///   (nine spheres: 2.4x faster, logo 4.2x; three smooth blends of tori gain nothing);
    /// - pruning from `PRUNE_FROM` nodes on, and for bounded scenes with an expensive node (noise,
    ///   Bezier tubes, soft objects), where the bounding-sphere skip alone saves
    ///   evaluations; below that the cell lookup costs more than the nodes it saves
    ///   (tori-blend, 16 nodes: 26 % slower);
    /// - local constants wherever there are soft objects with several keys;
    /// - the tree of bounding boxes where the root's union has more objects than the list
    ///   takes, instead of pruning below `TREE_BELOW_PIXELS` pixels (`pixels`: of the render).
    ///
    /// Never over-relaxation: where it saves steps (noise, 25 %), the bounding-sphere skip of
    /// pruning saves the same steps, and together they are no faster than pruning alone.
    pub fn auto(prog: &Program, pixels: u64) -> Accel {
        let expensive = prog.code.iter().any(|n| {
            matches!(
                &*n.op,
                Op::Displace { .. } | Op::BezierTube { .. } | Op::SoftObjects { .. }
            )
        });
        let bounded = prog.root().info.bound.is_some();
        let soft = prog
            .code
            .iter()
            .any(|n| matches!(&*n.op, Op::SoftObjects { keys, .. } if keys.len() > 8));
        // Objects large enough for pruning are better pruned than listed: the list march
        // evaluates each object's whole tape at every step (trees-approx, 6 objects of up to
        // 110 nodes, 640x480: 0.70-0.77 s pruned against 1.9-2.6 s listed and pruned).
        // The counts first: a union of more objects than the list takes (the city) needs
        // none of them made.
        let (count, bounded_objects) = objects::Objects::count(prog);
        let tree = bounded_objects > MAX_AUTO_OBJECTS;
        let list = count <= MAX_AUTO_OBJECTS
            && objects::Objects::of(prog).is_some_and(|o| {
                (o.convex_count() > 0 || o.list.len() >= 4)
                    && o.list.iter().all(|x| x.prog.len() < PRUNE_FROM)
            });
        let prune = prog.code.len() >= PRUNE_FROM || (bounded && expensive) || soft;
        Accel {
            bounds: list,
            hierarchy: tree,
            triangle: list,
            convex: list,
            relax: false,
            prune: prune && (soft || !tree || pixels >= TREE_BELOW_PIXELS),
            segment: soft,
            tiles: false,
        }
    }
}

impl fmt::Display for Accel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let on: Vec<&str> = self
            .flags()
            .iter()
            .filter(|(_, on)| *on)
            .map(|(name, _)| *name)
            .collect();
        if on.is_empty() {
            f.write_str("none")
        } else {
            f.write_str(&on.join("+"))
        }
    }
}

/// `--accel`'s value: `none`, `auto`, or a comma- or plus-separated list of names.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub enum AccelChoice {
    #[default]
    Auto,
    Set(Accel),
}

impl AccelChoice {
    pub fn parse(s: &str) -> Result<AccelChoice, String> {
        match s {
            "auto" => return Ok(AccelChoice::Auto),
            "none" => return Ok(AccelChoice::Set(Accel::NONE)),
            _ => {}
        }
        let mut a = Accel::NONE;
        for name in s.split([',', '+']).map(str::trim) {
            *a.flag(name).ok_or_else(|| {
                format!(
                    "unknown acceleration {name:?}: expected none, auto or a list of {}",
                    NAMES.join(", ")
                )
            })? = true;
        }
        Ok(AccelChoice::Set(a))
    }

    /// The accelerations for a render of `prog` at `pixels` pixels.
    pub fn resolve(self, prog: &Program, pixels: u64) -> Accel {
        match self {
            AccelChoice::Auto => Accel::auto(prog, pixels),
            AccelChoice::Set(a) => a,
        }
    }
}
