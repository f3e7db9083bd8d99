//! The stereo stage: left and right paired by capture time, then matched and ranged.

use super::objecter::Tracked;
use crate::frame::CameraId;
use crate::head::HeadFeed;
use crate::pipeline::assemble::names;
use crate::pipeline::flow::Tagged;
use crate::pipeline::live::CaptureFigures;
use crate::pipeline::pairing::{PairTolerance, Pairer, Settled};
use crate::pipeline::stage_shell::{Inlet, Stage, StageError};
use crate::pipeline::stats::StageStats;
use crate::situation::shape::silhouette::{Silhouette, SilhouettePair};
use crate::vision::percept::StereoPercepts;
use crate::vision::segmenter::Segmentation;
use crate::vision::stereo::StereoMatcher;
use std::sync::Arc;

/// How far apart in capture time the two frames of each stereo pair were, seconds:
/// free-running eyes drift through every phase, and a skew near the tolerance warns
/// that pairs are about to be lost.
pub const PAIR_SKEW_METRIC: &str = "ripley_stereo_pair_skew_seconds";

/// Pairs left and right by capture time and matches them (seed 2.3 "stereobjecter").
pub struct StereoStage {
    matcher: StereoMatcher,
    pairer: Pairer<Tagged<Tracked>>,
    out: Inlet<StereoPercepts>,
    stats: Arc<StageStats>,
    figures: Arc<CaptureFigures>,
    /// The head's pose stream: each pair is interpreted with the pose at its capture time.
    head: Arc<HeadFeed>,
    /// The feed's rig version the matcher was built for: a live calibration swaps the
    /// rig, and the next pair is ranged through the new one.
    rig_version: u64,
}

impl StereoStage {
    /// A stereo stage; frames with no partner within `pair_tolerance` are dropped.
    /// The pairs' skews and drops go to `figures`; each pair carries the head's pose
    /// at its capture time, from `head`.
    pub fn new(
        matcher: StereoMatcher,
        pair_tolerance: PairTolerance,
        out: Inlet<StereoPercepts>,
        stats: Arc<StageStats>,
        figures: Arc<CaptureFigures>,
        head: Arc<HeadFeed>,
    ) -> Self {
        Self {
            matcher,
            pairer: Pairer::new(pair_tolerance),
            out,
            stats,
            figures,
            rig_version: head.rig_version(),
            head,
        }
    }
}

impl StereoStage {
    /// Tells the pairer of every eye whose stream ended since, and passes on what
    /// that settles.
    fn take_ends(&mut self) -> Result<(), StageError> {
        for eye in CameraId::BOTH {
            if self.figures.ends.has_ended(eye) && !self.pairer.has_ended(eye) {
                let settled = self.pairer.end(eye);
                self.pass_on(settled)?;
            }
        }
        Ok(())
    }

    /// Counts what the pairer settled, matches its pairs and offers them on.
    fn pass_on(&mut self, settled: Settled<Tagged<Tracked>>) -> Result<(), StageError> {
        self.stats.add_dropped(settled.dropped as u64);
        self.figures
            .update_pairing(|figures| figures.note(&settled, &self.pairer));
        // In lossless runs an eye delivers its next frame only once its last one's
        // credit is back; the frames the pairer holds waiting for that next frame
        // must give theirs up, or neither eye would ever deliver again.
        for held in self.pairer.awaited_mut() {
            held.release_credits();
        }
        let version = self.head.rig_version();
        if version != self.rig_version && !settled.pairs.is_empty() {
            self.matcher = StereoMatcher::new(self.head.rest_rig(), self.matcher.config().clone())
                .map_err(|e| StageError::new(names::STEREO, e))?;
            self.rig_version = version;
        }
        let matcher = &self.matcher;
        for pair in settled.pairs {
            metrics::histogram!(PAIR_SKEW_METRIC).record(pair.skew.0.abs());
            let paired = pair.left.join(pair.right, |l, r| {
                let mut percepts = matcher.match_pair(l.t, &l.items, &r.items)?;
                attach_silhouettes(&mut percepts, &l, &r);
                Ok::<_, crate::vision::stereo::StereoError>(percepts)
            });
            let mut percepts = paired
                .transpose()
                .map_err(|e| StageError::new(names::STEREO, e))?;
            // The pair's time is its left frame's; the two eyes' capture times differ by
            // at most the pair tolerance, and a head turning fast enough for that to
            // matter makes the pair uncertain anyway.
            let (head, rig) = self.head.frame_pose(percepts.value.t);
            percepts.value.head = head;
            percepts.value.rig = Some(rig);
            self.out.offer(percepts);
        }
        Ok(())
    }
}

/// Gives each object percept its regions in both eyes (the items it was matched from
/// name them by label in their eye's segmentation).
fn attach_silhouettes(percepts: &mut StereoPercepts, left: &Tracked, right: &Tracked) {
    let (Some(left_objects), Some(right_objects)) = (&left.objects, &right.objects) else {
        return;
    };
    let silhouette = |eye: &Tracked, objects: &Arc<Segmentation>, track: u32| {
        let item = eye
            .items
            .iter()
            .find(|i| i.track == track && i.hand.is_none())?;
        Silhouette::new(Arc::clone(objects), item.region.label)
    };
    for object in &mut percepts.objects {
        object.silhouettes = silhouette(left, left_objects, object.left_track)
            .zip(silhouette(right, right_objects, object.right_track))
            .map(|(left, right)| SilhouettePair { left, right });
    }
}

impl Stage for StereoStage {
    type Input = Tracked;

    fn process(&mut self, _index: usize, input: Tagged<Tracked>) -> Result<(), StageError> {
        let (eye, t) = (input.value.camera, input.value.t);
        self.pairer
            .set_negotiated_period(eye, self.figures.frame_interval(eye));
        let settled = self.pairer.push(eye, t, input);
        self.pass_on(settled)?;
        self.take_ends()
    }

    /// An eye's stream ended (or the stage restarted): what waited on it settles.
    fn signalled(&mut self) -> Result<(), StageError> {
        self.take_ends()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::SessionTime;
    use crate::geometry::{Rig, RigConfig};
    use crate::pipeline::stage_shell::Inlets;
    use crate::vision::stereo::StereoConfig;
    use metrics_exporter_prometheus::PrometheusBuilder;
    use std::time::Instant;

    fn tracked(camera: CameraId, t: f64) -> Tagged<Tracked> {
        let value = Tracked {
            camera,
            t: SessionTime(t),
            items: Vec::new(),
            objects: None,
        };
        Tagged::new(value, Instant::now(), None)
    }

    #[test]
    fn a_rig_swapped_into_the_head_feed_ranges_the_next_pair() {
        let rig = Rig::from_config(&RigConfig::default()).expect("default rig");
        let head = Arc::new(HeadFeed::from_config(rig.clone(), &Default::default()));
        let matcher = StereoMatcher::new(rig.clone(), StereoConfig::default()).expect("matcher");
        let out: Inlets<StereoPercepts> = Inlets::new(1);
        let mut stage = StereoStage::new(
            matcher,
            PairTolerance::Derived,
            out.inlet(0),
            StageStats::new(names::STEREO),
            Arc::new(CaptureFigures::default()),
            Arc::clone(&head),
        );
        let wider = Rig::from_config(&RigConfig {
            baseline_m: 0.2,
            ..RigConfig::default()
        })
        .expect("a wider rig");
        let mut ranged = Vec::new();
        for k in 0..4 {
            if k == 2 {
                head.swap_rest_rig(wider.clone());
            }
            let t = k as f64 / 15.0;
            stage.process(0, tracked(CameraId::Left, t)).expect("left");
            stage
                .process(1, tracked(CameraId::Right, t))
                .expect("right");
            ranged.push(stage.matcher.rig().baseline.0);
        }
        assert_eq!(head.rig_version(), 1);
        // The pair settled at the second push of each round was ranged by the rig in
        // force then: the swap takes from the next pair on.
        assert_eq!(ranged, vec![0.12, 0.12, 0.2, 0.2]);
        assert_eq!(head.rest_rig().baseline.0, 0.2);
    }

    #[test]
    fn eyes_17_ms_apart_pair_every_frame_and_report_the_skew() {
        let rig = Rig::from_config(&RigConfig::default()).expect("default rig");
        let head = Arc::new(HeadFeed::from_config(rig.clone(), &Default::default()));
        let matcher = StereoMatcher::new(rig, StereoConfig::default()).expect("matcher");
        let out: Inlets<StereoPercepts> = Inlets::new(1);
        let stats = StageStats::new(names::STEREO);
        let mut stage = StereoStage::new(
            matcher,
            PairTolerance::Derived,
            out.inlet(0),
            Arc::clone(&stats),
            Arc::new(CaptureFigures::default()),
            head,
        );
        let recorder = PrometheusBuilder::new().build_recorder();
        let handle = recorder.handle();
        metrics::with_local_recorder(&recorder, || {
            for k in 0..10 {
                let t = k as f64 / 15.0;
                stage.process(0, tracked(CameraId::Left, t)).expect("left");
                stage
                    .process(1, tracked(CameraId::Right, t + 0.017))
                    .expect("right");
            }
        });
        assert_eq!(stats.snapshot().dropped, 0);
        let text = handle.render();
        let count = text
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{PAIR_SKEW_METRIC}_count ")))
            .unwrap_or_else(|| panic!("no skew count in {text}"));
        assert_eq!(count.trim(), "10");
        let sum = text
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{PAIR_SKEW_METRIC}_sum ")))
            .and_then(|v| v.trim().parse::<f64>().ok())
            .unwrap_or_else(|| panic!("no skew sum in {text}"));
        assert!((sum - 0.17).abs() < 1e-9, "sum {sum}");
    }
}
