//! The moving head (issue 13, point 1): its pose as pan and tilt about a neck, a
//! timeline of time-stamped pose samples, and the pose every frame is interpreted with.
//!
//! Model: `[rig]` describes the head at pan = tilt = 0. The head turns about a fixed
//! neck point (`[head].neck`, table frame; unset: the middle eye itself): first tilt,
//! about the rest head's horizontal x axis through the neck (positive looks up), then
//! pan, about the table's vertical axis through the neck (positive turns left, counter-
//! clockwise seen from above). This is what a pan/tilt motor controller reports.
//!
//! Plain modules, no actors and no I/O: [`mount`] (the kinematics), [`timeline`] (the
//! samples and the pose at a time), [`feed`] (the one timeline the API, the stream and
//! the synthetic world write and the stereo stage reads).

pub mod feed;
pub mod mount;
pub mod timeline;

pub use feed::{HeadFeed, HeadStatus};
pub use mount::{HeadMount, HeadPose};
pub use timeline::{HeadAt, HeadSample, HeadTimeline, PoseSource, SampleError};

use serde::{Deserialize, Serialize};

/// Pan accepted, either way, degrees: a turn past the back is a typo.
pub const MAX_PAN_DEG: f64 = 180.0;
/// Tilt accepted, either way, degrees.
pub const MAX_TILT_DEG: f64 = 90.0;

/// `[head]`: the head's neck, the pose a fixed rig keeps, and how pose samples are read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadConfig {
    /// The point the head turns about, table frame, metres; unset: the middle eye
    /// (`rig.head_position`), so the eyes turn about their own centre.
    pub neck: Option<[f64; 3]>,
    /// The pan assumed until the first sample arrives, degrees (0: `[rig]` as written).
    pub pan_deg: f64,
    /// The tilt assumed until the first sample arrives, degrees.
    pub tilt_deg: f64,
    /// Above this angular speed of the head, degrees a second, a frame's pose is too
    /// unsure (the eyes' exposures and the samples' stamps disagree by more than the
    /// geometry can take): its percepts are marked uncertain.
    pub max_speed_deg_s: f64,
    /// Two samples further apart than this, seconds, are not interpolated between: the
    /// earlier one is held (how the head went from one to the other is unknown).
    pub max_gap_s: f64,
    /// After the last sample of a turn faster than `max_speed_deg_s`, the head counts as
    /// still turning for this long, seconds (the samples may have stopped mid-turn);
    /// then the last pose is held as a head at rest.
    pub settle_s: f64,
    /// Samples kept, the newest (a bounded timeline).
    pub max_samples: usize,
}

impl Default for HeadConfig {
    fn default() -> Self {
        Self {
            neck: None,
            pan_deg: 0.0,
            tilt_deg: 0.0,
            max_speed_deg_s: 20.0,
            max_gap_s: 0.5,
            settle_s: 0.3,
            max_samples: 1024,
        }
    }
}

/// A `[head]` value out of its range.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("head.{key}: {problem}")]
pub struct HeadConfigError {
    /// The key.
    pub key: &'static str,
    /// What is wrong.
    pub problem: String,
}

impl HeadConfig {
    /// Checks every key.
    pub fn validate(&self) -> Result<(), HeadConfigError> {
        let bad = |key, problem: String| Err(HeadConfigError { key, problem });
        if let Some(neck) = self.neck
            && !neck.iter().all(|v| v.is_finite() && v.abs() <= 100.0)
        {
            return bad(
                "neck",
                format!("{neck:?} must be finite, within 100 m of the table centre"),
            );
        }
        if let Err(problem) = HeadPose::new(self.pan_deg, self.tilt_deg) {
            return bad(
                if problem.starts_with("pan") {
                    "pan_deg"
                } else {
                    "tilt_deg"
                },
                problem,
            );
        }
        let positive = |v: f64, most: f64| v.is_finite() && v > 0.0 && v <= most;
        if !positive(self.max_speed_deg_s, 10_000.0) {
            return bad(
                "max_speed_deg_s",
                format!("{} must be above 0 and at most 10000", self.max_speed_deg_s),
            );
        }
        if !positive(self.max_gap_s, 60.0) {
            return bad(
                "max_gap_s",
                format!("{} must be above 0 and at most 60 s", self.max_gap_s),
            );
        }
        if !(self.settle_s.is_finite() && (0.0..=60.0).contains(&self.settle_s)) {
            return bad("settle_s", format!("{} must be 0 to 60 s", self.settle_s));
        }
        if !(2..=1_000_000).contains(&self.max_samples) {
            return bad(
                "max_samples",
                format!("{} must be 2 to 1000000", self.max_samples),
            );
        }
        Ok(())
    }

    /// The pose assumed while no sample has arrived.
    pub fn default_pose(&self) -> HeadPose {
        HeadPose {
            pan_deg: self.pan_deg,
            tilt_deg: self.tilt_deg,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_values_name_their_key() {
        let cases = [
            (
                HeadConfig {
                    pan_deg: 200.0,
                    ..HeadConfig::default()
                },
                "head.pan_deg",
            ),
            (
                HeadConfig {
                    tilt_deg: f64::NAN,
                    ..HeadConfig::default()
                },
                "head.tilt_deg",
            ),
            (
                HeadConfig {
                    max_speed_deg_s: 0.0,
                    ..HeadConfig::default()
                },
                "head.max_speed_deg_s",
            ),
            (
                HeadConfig {
                    neck: Some([0.0, f64::INFINITY, 0.0]),
                    ..HeadConfig::default()
                },
                "head.neck",
            ),
            (
                HeadConfig {
                    max_samples: 1,
                    ..HeadConfig::default()
                },
                "head.max_samples",
            ),
        ];
        for (config, key) in cases {
            let error = config.validate().unwrap_err().to_string();
            assert!(error.starts_with(key), "{error}");
        }
        assert!(HeadConfig::default().validate().is_ok());
    }
}
