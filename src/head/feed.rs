//! The one head-pose stream of a running pipeline: `PUT /v1/head`, the stream's
//! `head` message and the synthetic world's `[[head]]` keyframes write samples into
//! it; the stereo stage reads the pose at each pair's capture time; `/v1/scene` and
//! `/v1/health` show what it holds.

use super::HeadConfig;
use super::mount::{HeadMount, HeadPose};
use super::timeline::{HeadAt, HeadSample, HeadTimeline, Insertion, PoseSource, SampleError};
use crate::frame::SessionTime;
use crate::geometry::Rig;
use crate::units::TablePoint;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, RwLock};

/// The head now, for the API.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct HeadStatus {
    /// The pose the latest frame was interpreted with (before any frame: the pose at the
    /// newest sample, or the default).
    #[serde(flatten)]
    pub at: HeadAt,
    /// Whether that pose is the config's default (`[head]`): no sample has arrived.
    pub is_default: bool,
    /// The capture time of that frame, session seconds (absent before the first frame).
    pub frame_t_s: Option<f64>,
    /// The newest sample's time, session seconds.
    pub last_sample_t_s: Option<f64>,
    /// Samples taken since the start.
    pub samples: u64,
    /// Samples that arrived after a frame of a later capture time had been
    /// interpreted (that frame kept the pose it had).
    pub late_samples: u64,
    /// Samples older than one that had arrived before them.
    pub out_of_order_samples: u64,
}

#[derive(Debug)]
struct State {
    timeline: HeadTimeline,
    last_frame: Option<(SessionTime, HeadAt)>,
    samples: u64,
    late: u64,
    out_of_order: u64,
}

/// The shared pose stream (cheap to share behind an `Arc`).
#[derive(Debug)]
pub struct HeadFeed {
    /// Behind a lock: a live calibration swaps the rest rig while the pipeline runs.
    mount: RwLock<HeadMount>,
    /// Bumped at every swap, so a stage holding something built from the rig (the
    /// stereo matcher) knows to build it again.
    rig_version: AtomicU64,
    default_pose: HeadPose,
    state: Mutex<State>,
}

impl HeadFeed {
    /// A feed for a head on `mount`, read by `config`'s rules (validated before).
    pub fn new(mount: HeadMount, config: &HeadConfig) -> Self {
        Self {
            mount: RwLock::new(mount),
            rig_version: AtomicU64::new(0),
            default_pose: config.default_pose(),
            state: Mutex::new(State {
                timeline: HeadTimeline::new(config.clone()),
                last_frame: None,
                samples: 0,
                late: 0,
                out_of_order: 0,
            }),
        }
    }

    /// The feed of `[head]` over the `[rig]` (its neck there, or the middle eye).
    pub fn from_config(rest: Rig, config: &HeadConfig) -> Self {
        let neck = config.neck.map(|[x, y, z]| TablePoint::new(x, y, z));
        Self::new(HeadMount::new(rest, neck), config)
    }

    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The head's kinematics.
    pub fn mount(&self) -> HeadMount {
        self.read_mount().clone()
    }

    fn read_mount(&self) -> std::sync::RwLockReadGuard<'_, HeadMount> {
        self.mount.read().unwrap_or_else(|p| p.into_inner())
    }

    /// The rig at rest the pipeline ranges with.
    pub fn rest_rig(&self) -> Rig {
        self.read_mount().rest().clone()
    }

    /// Puts `rig` in place of the rest rig (the neck stays where it is): every pair
    /// interpreted from now on uses it. The head of a live calibration's commit.
    pub fn swap_rest_rig(&self, rig: Rig) {
        let mut mount = self.mount.write().unwrap_or_else(|p| p.into_inner());
        *mount = HeadMount::new(rig, Some(mount.neck()));
        self.rig_version.fetch_add(1, Ordering::SeqCst);
    }

    /// How many times the rest rig was swapped.
    pub fn rig_version(&self) -> u64 {
        self.rig_version.load(Ordering::SeqCst)
    }

    /// The pose assumed while no sample has arrived (`[head]`).
    pub fn default_pose(&self) -> HeadPose {
        self.default_pose
    }

    /// Takes one sample (any order, any lateness).
    pub fn push(&self, sample: HeadSample) -> Result<Insertion, SampleError> {
        let mut state = self.state();
        let insertion = state.timeline.insert(sample)?;
        state.samples += 1;
        if insertion.out_of_order {
            state.out_of_order += 1;
        }
        if state
            .last_frame
            .is_some_and(|(frame_t, _)| frame_t.0 >= sample.t.0)
        {
            state.late += 1;
        }
        Ok(insertion)
    }

    /// The pose of the frame captured at `t` and the rig it gives; remembered as the
    /// head now.
    pub fn frame_pose(&self, t: SessionTime) -> (HeadAt, Rig) {
        let at = {
            let mut state = self.state();
            let at = state.timeline.at(t);
            if state.last_frame.is_none_or(|(last, _)| last.0 <= t.0) {
                state.last_frame = Some((t, at));
            }
            at
        };
        (at, self.read_mount().rig_at(at.pose))
    }

    /// The pose that would put `target` on the middle eye's axis, seen by both eyes.
    pub fn pose_towards(&self, target: TablePoint) -> Option<HeadPose> {
        self.read_mount().pose_towards(target)
    }

    /// The head now.
    pub fn status(&self) -> HeadStatus {
        let state = self.state();
        let newest = state.timeline.newest().copied();
        let at = match (state.last_frame, newest) {
            (Some((_, at)), _) => at,
            (None, Some(sample)) => state.timeline.at(sample.t),
            (None, None) => state.timeline.at(SessionTime(0.0)),
        };
        HeadStatus {
            at,
            is_default: at.source == PoseSource::Default,
            frame_t_s: state.last_frame.map(|(t, _)| t.0),
            last_sample_t_s: newest.map(|s| s.t.0),
            samples: state.samples,
            late_samples: state.late,
            out_of_order_samples: state.out_of_order,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::RigConfig;

    fn feed() -> HeadFeed {
        HeadFeed::from_config(
            Rig::from_config(&RigConfig::default()).unwrap(),
            &HeadConfig::default(),
        )
    }

    fn sample(t: f64, pan: f64) -> HeadSample {
        HeadSample {
            t: SessionTime(t),
            pose: HeadPose::new(pan, 0.0).unwrap(),
        }
    }

    #[test]
    fn a_fixed_rig_reads_the_default_pose_and_the_rest_rig() {
        let f = feed();
        let (at, rig) = f.frame_pose(SessionTime(1.0));
        assert_eq!(at.source, PoseSource::Default);
        assert_eq!(&rig, f.mount().rest());
        let status = f.status();
        assert!(status.is_default);
        assert_eq!(status.frame_t_s, Some(1.0));
    }

    #[test]
    fn late_and_out_of_order_samples_are_counted_and_used_from_then_on() {
        let f = feed();
        f.push(sample(0.0, 0.0)).unwrap();
        f.push(sample(0.2, 2.0)).unwrap();
        let (held, _) = f.frame_pose(SessionTime(0.3));
        assert_eq!((held.pose.pan_deg, held.source), (2.0, PoseSource::Held));
        // The sample for 0.3 s arrives after the frame of 0.3 s, and one for 0.1 s too.
        f.push(sample(0.3, 3.0)).unwrap();
        f.push(sample(0.1, 1.0)).unwrap();
        let status = f.status();
        assert_eq!(
            (
                status.samples,
                status.late_samples,
                status.out_of_order_samples
            ),
            (4, 2, 1)
        );
        assert_eq!(
            status.at.pose.pan_deg, 2.0,
            "the frame kept the pose it had"
        );
        let (next, rig) = f.frame_pose(SessionTime(0.35));
        assert_eq!(next.pose.pan_deg, 3.0);
        assert!(!status.is_default);
        assert_ne!(&rig, f.mount().rest());
    }
}
