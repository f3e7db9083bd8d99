//! A bounded timeline of head-pose samples and the pose at any capture time.
//!
//! Rules (docs/EVENTS.md, "A head that moves"):
//! * between two samples at most `max_gap_s` apart the pose is interpolated linearly;
//!   further apart, the earlier one is held and the frame is uncertain if they differ;
//! * after the last sample (samples late or stopped) the last pose is held; if the last
//!   stretch was faster than `max_speed_deg_s` the head counts as still turning for
//!   `settle_s` (uncertain), then as at rest;
//! * before the first sample, the first one is held; with no sample at all, the
//!   config's default pose (a fixed rig);
//! * a frame whose pose changes faster than `max_speed_deg_s` is uncertain.
//!
//! Samples may arrive in any order: each is put in its place by time (one at the
//! same time replaces it); the oldest go when the timeline is full.

use super::HeadConfig;
use super::mount::HeadPose;
use crate::frame::SessionTime;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Two poses closer than this, degrees, are the same pose (a held pose across a long
/// gap is then sure).
const SAME_POSE_DEG: f64 = 0.05;

/// One pose sample: the pose and the session time it was measured at.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeadSample {
    /// When the pose held (the motor controller's capture time), session seconds.
    pub t: SessionTime,
    pub pose: HeadPose,
}

/// Where a frame's pose came from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// No sample ever arrived: the config's pose (`[head]`, a fixed rig).
    #[default]
    Default,
    /// At a sample, or interpolated between two.
    Sampled,
    /// A sample held: after the last one, before the first, or across a gap too long
    /// to interpolate.
    Held,
}

/// The pose a frame is interpreted with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct HeadAt {
    #[serde(flatten)]
    pub pose: HeadPose,
    /// How fast the pose changes there, degrees a second (the larger of pan and tilt).
    pub speed_deg_s: f64,
    /// The pose is too unsure to range with: the head turns faster than
    /// `head.max_speed_deg_s`, or how it went between two samples is unknown.
    pub uncertain: bool,
    pub source: PoseSource,
}

/// A sample the timeline cannot take.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SampleError {
    /// A time that is not a finite number of session seconds.
    #[error("t_s = {0}: must be a finite number of session seconds")]
    BadTime(f64),
    /// Older than every sample of a full timeline: it would be dropped at once.
    #[error("t_s = {t}: older than the oldest sample kept ({oldest} s) in a full timeline")]
    TooOld { t: f64, oldest: f64 },
}

/// How a sample went in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Insertion {
    /// It is older than the newest sample before it (it arrived out of order).
    pub out_of_order: bool,
    /// It replaced a sample of the same time.
    pub replaced: bool,
}

/// The samples, in time order, and the rules to read them.
#[derive(Clone, Debug, PartialEq)]
pub struct HeadTimeline {
    config: HeadConfig,
    samples: VecDeque<HeadSample>,
}

impl HeadTimeline {
    /// An empty timeline; `config` should have passed [`HeadConfig::validate`].
    pub fn new(config: HeadConfig) -> Self {
        Self {
            config,
            samples: VecDeque::new(),
        }
    }

    /// The samples kept, oldest first.
    pub fn samples(&self) -> impl Iterator<Item = &HeadSample> {
        self.samples.iter()
    }

    /// The newest sample by time.
    pub fn newest(&self) -> Option<&HeadSample> {
        self.samples.back()
    }

    /// Puts `sample` in its place by time.
    pub fn insert(&mut self, sample: HeadSample) -> Result<Insertion, SampleError> {
        let t = sample.t.0;
        if !t.is_finite() {
            return Err(SampleError::BadTime(t));
        }
        if let Some(oldest) = self.samples.front()
            && self.samples.len() >= self.config.max_samples
            && t < oldest.t.0
        {
            return Err(SampleError::TooOld {
                t,
                oldest: oldest.t.0,
            });
        }
        let at = self.samples.partition_point(|s| s.t.0 < t);
        let out_of_order = at < self.samples.len();
        if let Some(same) = self.samples.get_mut(at)
            && same.t.0 == t
        {
            same.pose = sample.pose;
            return Ok(Insertion {
                out_of_order: at + 1 < self.samples.len(),
                replaced: true,
            });
        }
        self.samples.insert(at, sample);
        while self.samples.len() > self.config.max_samples {
            self.samples.pop_front();
        }
        Ok(Insertion {
            out_of_order,
            replaced: false,
        })
    }

    /// The pose at capture time `t`, by the rules of the module.
    pub fn at(&self, t: SessionTime) -> HeadAt {
        let (Some(first), Some(last)) = (self.samples.front(), self.samples.back()) else {
            return HeadAt {
                pose: self.config.default_pose(),
                ..HeadAt::default()
            };
        };
        let held = |sample: &HeadSample, speed_deg_s: f64, uncertain: bool| HeadAt {
            pose: sample.pose,
            speed_deg_s,
            uncertain,
            source: PoseSource::Held,
        };
        if t.0 < first.t.0 {
            return held(first, 0.0, false);
        }
        // The last sample at or before t, and the one after it.
        let after = self.samples.partition_point(|s| s.t.0 <= t.0);
        let a = &self.samples[after - 1];
        let Some(b) = self.samples.get(after) else {
            // After the last sample: how fast was the last stretch?
            let stretch = self
                .samples
                .len()
                .checked_sub(2)
                .map(|i| &self.samples[i])
                .and_then(|before| self.speed(before, last));
            return match stretch {
                Some(speed)
                    if speed > self.config.max_speed_deg_s
                        && t.0 - last.t.0 <= self.config.settle_s =>
                {
                    held(last, speed, true)
                }
                _ if t.0 == last.t.0 => HeadAt {
                    pose: last.pose,
                    speed_deg_s: stretch.unwrap_or(0.0),
                    uncertain: false,
                    source: PoseSource::Sampled,
                },
                _ => held(last, 0.0, false),
            };
        };
        match self.speed(a, b) {
            Some(speed) => HeadAt {
                pose: a.pose.lerp(&b.pose, (t.0 - a.t.0) / (b.t.0 - a.t.0)),
                speed_deg_s: speed,
                uncertain: speed > self.config.max_speed_deg_s,
                source: PoseSource::Sampled,
            },
            // Too far apart: when the head went from a to b is unknown.
            None => held(a, 0.0, a.pose.angle_to(&b.pose) > SAME_POSE_DEG),
        }
    }

    /// The speed from `a` to `b`, degrees a second; `None` when they are too far apart
    /// in time to say.
    fn speed(&self, a: &HeadSample, b: &HeadSample) -> Option<f64> {
        let gap = b.t.0 - a.t.0;
        (gap > 0.0 && gap <= self.config.max_gap_s).then(|| a.pose.angle_to(&b.pose) / gap)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, pan: f64, tilt: f64) -> HeadSample {
        HeadSample {
            t: SessionTime(t),
            pose: HeadPose::new(pan, tilt).unwrap(),
        }
    }

    fn timeline() -> HeadTimeline {
        HeadTimeline::new(HeadConfig::default())
    }

    #[test]
    fn no_sample_is_the_config_default() {
        let config = HeadConfig {
            pan_deg: 5.0,
            tilt_deg: -3.0,
            ..HeadConfig::default()
        };
        let at = HeadTimeline::new(config).at(SessionTime(2.0));
        assert_eq!(at.pose, HeadPose::new(5.0, -3.0).unwrap());
        assert_eq!(at.source, PoseSource::Default);
        assert!(!at.uncertain);
    }

    #[test]
    fn interpolates_between_samples_and_flags_fast_turns() {
        let mut tl = timeline();
        tl.insert(sample(1.0, 0.0, 0.0)).unwrap();
        tl.insert(sample(1.1, 1.0, -0.5)).unwrap();
        tl.insert(sample(1.2, 4.0, -0.5)).unwrap();
        let at = tl.at(SessionTime(1.05));
        assert!((at.pose.pan_deg - 0.5).abs() < 1e-12);
        assert!((at.pose.tilt_deg + 0.25).abs() < 1e-12);
        assert_eq!(at.source, PoseSource::Sampled);
        assert!((at.speed_deg_s - 10.0).abs() < 1e-9);
        assert!(!at.uncertain, "10 deg/s is below the 20 deg/s limit");
        let fast = tl.at(SessionTime(1.15));
        assert!((fast.speed_deg_s - 30.0).abs() < 1e-9);
        assert!(fast.uncertain);
    }

    #[test]
    fn out_of_order_samples_take_their_place() {
        let mut in_order = timeline();
        let mut shuffled = timeline();
        let samples: Vec<HeadSample> = (0..10)
            .map(|k| sample(k as f64 * 0.05, k as f64 * 0.5, 0.0))
            .collect();
        for s in &samples {
            assert!(!in_order.insert(*s).unwrap().out_of_order);
        }
        for &k in &[3usize, 0, 9, 1, 5, 4, 2, 8, 7, 6] {
            shuffled.insert(samples[k]).unwrap();
        }
        assert!(shuffled.insert(samples[4]).unwrap().replaced);
        assert_eq!(in_order, shuffled);
        for k in 0..40 {
            let t = SessionTime(k as f64 * 0.011);
            assert_eq!(in_order.at(t), shuffled.at(t));
        }
    }

    #[test]
    fn holds_the_last_pose_when_samples_stop() {
        let mut tl = timeline();
        // A slow turn (5 deg/s) whose samples stop at 2 s.
        for k in 0..=20 {
            tl.insert(sample(k as f64 * 0.1, k as f64 * 0.5, 0.0))
                .unwrap();
        }
        let at = tl.at(SessionTime(5.0));
        assert_eq!(at.pose.pan_deg, 10.0);
        assert_eq!(at.source, PoseSource::Held);
        assert!(!at.uncertain);
        // A fast one (40 deg/s) whose samples stop mid-turn at 1 s.
        let mut tl = timeline();
        for k in 0..=10 {
            tl.insert(sample(k as f64 * 0.1, k as f64 * 4.0, 0.0))
                .unwrap();
        }
        let soon = tl.at(SessionTime(1.2));
        assert_eq!((soon.pose.pan_deg, soon.source), (40.0, PoseSource::Held));
        assert!(soon.uncertain, "it may still be turning");
        let later = tl.at(SessionTime(1.0 + HeadConfig::default().settle_s + 0.01));
        assert!(!later.uncertain, "settled: held as a head at rest");
        assert_eq!(later.pose.pan_deg, 40.0);
    }

    #[test]
    fn a_long_gap_holds_the_earlier_sample_and_is_unsure_if_the_head_moved() {
        let mut tl = timeline();
        tl.insert(sample(1.0, 0.0, 0.0)).unwrap();
        tl.insert(sample(3.0, 10.0, 0.0)).unwrap();
        tl.insert(sample(5.0, 10.0, 0.0)).unwrap();
        let moved = tl.at(SessionTime(2.0));
        assert_eq!((moved.pose.pan_deg, moved.source), (0.0, PoseSource::Held));
        assert!(moved.uncertain);
        let still = tl.at(SessionTime(4.0));
        assert_eq!(still.pose.pan_deg, 10.0);
        assert!(!still.uncertain);
        // Before the first sample, the first is held.
        let before = tl.at(SessionTime(0.5));
        assert_eq!(
            (before.pose.pan_deg, before.source),
            (0.0, PoseSource::Held)
        );
    }

    #[test]
    fn the_timeline_is_bounded_and_refuses_what_it_would_drop() {
        let mut tl = HeadTimeline::new(HeadConfig {
            max_samples: 4,
            ..HeadConfig::default()
        });
        for k in 0..6 {
            tl.insert(sample(k as f64, 0.0, 0.0)).unwrap();
        }
        assert_eq!(tl.samples().count(), 4);
        assert_eq!(tl.samples().next().unwrap().t, SessionTime(2.0));
        assert_eq!(
            tl.insert(sample(0.5, 0.0, 0.0)),
            Err(SampleError::TooOld {
                t: 0.5,
                oldest: 2.0
            })
        );
        assert!(matches!(
            tl.insert(sample(f64::NAN, 0.0, 0.0)),
            Err(SampleError::BadTime(t)) if t.is_nan()
        ));
    }
}
