//! Accelerations of sphere tracing that skip what a scene does not need, each switchable:
//! Lipschitz pruning per octree cell (Barbier et al. 2025) with the root's bounding sphere
//! outside the cells (Hart Sect. 2.5.2), and local Lipschitz constants of soft objects per
//! cell (Hart Sect. 2.5.4; the local bounds of Galin et al. 2020). None may change the
//! picture beyond the tracer's epsilon; `auto` picks per scene what pays off.

pub mod grid;
pub mod prune;

use crate::compile::{Op, Program};
use std::fmt;

/// Which accelerations a trace uses.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct Accel {
    /// Lipschitz constants of only the soft-object keys near the ray's cell (local bounds,
    /// Hart Sect. 2.5.4 and Galin et al. 2020); implies the cells of `prune`.
    pub segment: bool,
    /// Per-cell pruned programs (Barbier et al. 2025), and outside the cells the distance to
    /// the root's bounding sphere instead of an evaluation (Hart Sect. 2.5.2).
    pub prune: bool,
}

/// The names `--accel` takes.
pub const NAMES: [&str; 2] = ["segment", "prune"];

impl Accel {
    pub const NONE: Accel = Accel {
        segment: false,
        prune: false,
    };

    /// The flag called `name` (one of `NAMES`).
    fn flag(&mut self, name: &str) -> Option<&mut bool> {
        match name {
            "segment" => Some(&mut self.segment),
            "prune" => Some(&mut self.prune),
            _ => None,
        }
    }

    /// What pays off for `prog`, from `zeno render --accel` timings on the assets (issue 6's
    /// notes): pruning
    /// from 18 nodes on, and for bounded scenes with an expensive node (noise, Bezier tubes,
    /// soft objects), where the bounding-sphere skip alone saves evaluations; local
    /// constants wherever there are soft objects with several keys. Below that, the cell
    /// lookup costs more than the nodes it saves (tori-blend, 16 nodes: 26 % slower).
    pub fn auto(prog: &Program) -> Accel {
        let expensive = prog.code.iter().any(|n| {
            matches!(
                &n.op,
                Op::Displace { .. } | Op::BezierTube { .. } | Op::SoftObjects { .. }
            )
        });
        let bounded = prog.root().info.bound.is_some();
        let soft = prog
            .code
            .iter()
            .any(|n| matches!(&n.op, Op::SoftObjects { keys, .. } if keys.len() > 8));
        Accel {
            prune: prog.code.len() >= 18 || (bounded && expensive) || soft,
            segment: soft,
        }
    }
}

impl fmt::Display for Accel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let on: Vec<&str> = [("segment", self.segment), ("prune", self.prune)]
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

    pub fn resolve(self, prog: &Program) -> Accel {
        match self {
            AccelChoice::Auto => Accel::auto(prog),
            AccelChoice::Set(a) => a,
        }
    }
}
