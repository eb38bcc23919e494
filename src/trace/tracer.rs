//! What traces a pixel's rays: the plain march of `march`, or where their accelerations are
//! on, segment tracing of soft objects or Hart's object-list march.

use super::list_march::ListMarch;
use super::march::{March, MarchParams, march, march_batch};
use super::segment_march::SegmentMarch;
use crate::eval::Evaluator;
use glam::DVec3;

/// What traces a pixel's rays: the scene's evaluator (shading, normals, cones) and, where
/// those accelerations are on, segment tracing of soft objects or the object-list march.
pub struct Tracer<'p> {
    pub ev: Evaluator<'p>,
    pub list: Option<ListMarch<'p>>,
    pub segment: Option<SegmentMarch<'p>>,
}

impl<'p> Tracer<'p> {
    /// A tracer that marches with `ev` alone.
    pub fn plain(ev: Evaluator<'p>) -> Tracer<'p> {
        Tracer {
            ev,
            list: None,
            segment: None,
        }
    }

    /// A ray's march: segment tracing or the list march where they apply, else [`march`].
    pub fn march(&mut self, origin: DVec3, dir: DVec3, mp: &MarchParams) -> March {
        if let Some(seg) = &mut self.segment
            && let Some(m) = seg.march(origin, dir, mp)
        {
            return m;
        }
        if let Some(list) = &mut self.list
            && let Some(m) = list.march(origin, dir, mp)
        {
            return m;
        }
        march(&mut self.ev, origin, dir, mp)
    }

    /// A primary ray: [`Tracer::march`], and where the step limit stopped it, the decision
    /// of `decide` (closest approach or continuation).
    pub fn primary(&mut self, origin: DVec3, dir: DVec3, mp: &MarchParams) -> March {
        let m = self.march(origin, dir, mp);
        super::decide::decide(self, origin, dir, m, mp)
    }

    /// Primary rays from one eye, as `primary` traces each: marched together where the
    /// plain march applies (`march_batch`), one by one where segment tracing or the list
    /// march may take them.
    pub fn primaries(&mut self, origin: DVec3, dirs: &[DVec3], mp: &MarchParams) -> Vec<March> {
        if self.segment.is_some() || self.list.is_some() {
            return dirs.iter().map(|&d| self.primary(origin, d, mp)).collect();
        }
        let marches = march_batch(&mut self.ev, origin, dirs, mp);
        marches
            .into_iter()
            .zip(dirs)
            .map(|(m, &d)| super::decide::decide(self, origin, d, m, mp))
            .collect()
    }

    /// Distance and node evaluations since the last call, and resets them.
    pub fn take_counts(&mut self) -> (u64, u64) {
        let (mut e, mut n) = self.ev.take_counts();
        let more = [
            self.list.as_mut().map(|l| l.take_counts()),
            self.segment.as_mut().map(|s| s.take_counts()),
        ];
        for (le, ln) in more.into_iter().flatten() {
            e += le;
            n += ln;
        }
        (e, n)
    }
}
