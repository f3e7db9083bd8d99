//! The stereo stage: left and right paired by capture time, then matched and ranged.

use super::objecter::Tracked;
use crate::frame::CameraId;
use crate::pipeline::assemble::names;
use crate::pipeline::flow::Tagged;
use crate::pipeline::stage_shell::{Inlet, Stage, StageError};
use crate::pipeline::stats::StageStats;
use crate::vision::percept::StereoPercepts;
use crate::vision::stereo::StereoMatcher;
use std::sync::Arc;
use std::time::Duration;

/// Pairs left and right by capture time and matches them (seed 2.3 "stereobjecter").
pub struct StereoStage {
    matcher: StereoMatcher,
    tolerance: f64,
    pending: [Option<Tagged<Tracked>>; 2],
    out: Inlet<StereoPercepts>,
    stats: Arc<StageStats>,
}

impl StereoStage {
    /// A stereo stage; pairs further apart than `pair_tolerance` are not pairs.
    pub fn new(
        matcher: StereoMatcher,
        pair_tolerance: Duration,
        out: Inlet<StereoPercepts>,
        stats: Arc<StageStats>,
    ) -> Self {
        Self {
            matcher,
            tolerance: pair_tolerance.as_secs_f64(),
            pending: [None, None],
            out,
            stats,
        }
    }
}

impl Stage for StereoStage {
    type Input = Tracked;

    fn process(&mut self, _index: usize, input: Tagged<Tracked>) -> Result<(), StageError> {
        let eye = match input.value.camera {
            CameraId::Left => 0,
            CameraId::Right => 1,
        };
        if self.pending[eye].replace(input).is_some() {
            // A newer frame of the same eye before its partner came: the older one is stale.
            self.stats.add_dropped(1);
        }
        let (Some(l), Some(r)) = (&self.pending[0], &self.pending[1]) else {
            return Ok(());
        };
        let (tl, tr) = (l.value.t.0, r.value.t.0);
        if (tl - tr).abs() > self.tolerance {
            // The older side has no partner any more: drop it and wait.
            let older = if tl < tr { 0 } else { 1 };
            self.pending[older] = None;
            self.stats.add_dropped(1);
            return Ok(());
        }
        let (Some(l), Some(r)) = (self.pending[0].take(), self.pending[1].take()) else {
            return Ok(());
        };
        let matcher = &self.matcher;
        let paired = l.join(r, |l, r| matcher.match_pair(l.t, &l.items, &r.items));
        let percepts = paired
            .transpose()
            .map_err(|e| StageError::new(names::STEREO, e))?;
        self.out.offer(percepts);
        Ok(())
    }
}
