//! The stereo stage: left and right paired by capture time, then matched and ranged.

use super::objecter::Tracked;
use crate::pipeline::assemble::names;
use crate::pipeline::flow::Tagged;
use crate::pipeline::pairing::{PairTolerance, Pairer};
use crate::pipeline::stage_shell::{Inlet, Stage, StageError};
use crate::pipeline::stats::StageStats;
use crate::vision::percept::StereoPercepts;
use crate::vision::stereo::StereoMatcher;
use std::sync::Arc;

/// Pairs left and right by capture time and matches them (seed 2.3 "stereobjecter").
pub struct StereoStage {
    matcher: StereoMatcher,
    pairer: Pairer<Tagged<Tracked>>,
    out: Inlet<StereoPercepts>,
    stats: Arc<StageStats>,
}

impl StereoStage {
    /// A stereo stage; frames with no partner within `pair_tolerance` are dropped.
    pub fn new(
        matcher: StereoMatcher,
        pair_tolerance: PairTolerance,
        out: Inlet<StereoPercepts>,
        stats: Arc<StageStats>,
    ) -> Self {
        Self {
            matcher,
            pairer: Pairer::new(pair_tolerance),
            out,
            stats,
        }
    }
}

impl Stage for StereoStage {
    type Input = Tracked;

    fn process(&mut self, _index: usize, input: Tagged<Tracked>) -> Result<(), StageError> {
        let (eye, t) = (input.value.camera, input.value.t);
        let settled = self.pairer.push(eye, t, input);
        self.stats.add_dropped(settled.dropped as u64);
        let matcher = &self.matcher;
        for pair in settled.pairs {
            let paired = pair.left.join(pair.right, |l, r| {
                matcher.match_pair(l.t, &l.items, &r.items)
            });
            let percepts = paired
                .transpose()
                .map_err(|e| StageError::new(names::STEREO, e))?;
            self.out.offer(percepts);
        }
        Ok(())
    }
}
