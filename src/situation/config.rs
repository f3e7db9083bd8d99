//! `[situation]` in config: the 2-D objecters' and the situation model's gates,
//! hysteresis counts, smoothing and the table's geometry.

use crate::situation::track::Hysteresis;
use serde::{Deserialize, Serialize};

/// A configuration value out of its range; the message names the key.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SituationConfigError {
    /// `key` is the full config key, e.g. `situation.objecter.confirm_frames`.
    #[error("{key} = {value}: {problem}")]
    OutOfRange {
        key: &'static str,
        value: f64,
        problem: &'static str,
    },
}

/// `[situation.objecter]`: 2-D region permanence, one objecter per camera and class.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObjecterConfig {
    /// Frames in a row a new region must be seen before its track is reported.
    pub confirm_frames: u32,
    /// Frames in a row a reported track may go unseen before it is dropped.
    pub hold_frames: u32,
    /// Position gate: the farthest a region's centre may be from its track's predicted
    /// centre, in multiples of the track's size (square root of its area).
    pub gate_sizes: f64,
    /// Position gate floor, pixels: small regions still get this much room to move.
    pub min_gate_px: f64,
    /// Size gate: the largest ratio between a region's area and its track's.
    pub max_area_ratio: f64,
    /// Colour gate: the largest CIEDE2000 ΔE between a region's mean colour and its
    /// track's (shading under the hand moves colours by 10–20).
    pub max_colour_delta_e: f64,
    /// Weight of the position term in the matching cost.
    pub position_weight: f64,
    /// Weight of the size term in the matching cost.
    pub size_weight: f64,
    /// Weight of the colour term in the matching cost.
    pub colour_weight: f64,
    /// Smoothing of a track's pixel velocity (exponential, weight of the newest step).
    pub velocity_smoothing: f64,
}

impl Default for ObjecterConfig {
    fn default() -> Self {
        Self {
            confirm_frames: 3,
            hold_frames: 4,
            gate_sizes: 1.5,
            min_gate_px: 20.0,
            max_area_ratio: 2.5,
            max_colour_delta_e: 30.0,
            position_weight: 1.0,
            size_weight: 0.5,
            colour_weight: 0.5,
            velocity_smoothing: 0.5,
        }
    }
}

impl ObjecterConfig {
    /// The confirmation and hold counts.
    pub fn hysteresis(&self) -> Hysteresis {
        Hysteresis {
            confirm_frames: self.confirm_frames,
            hold_frames: self.hold_frames,
        }
    }

    /// Checks every value's range; the error names the first bad key.
    pub fn validate(&self) -> Result<(), SituationConfigError> {
        at_least(
            "situation.objecter.confirm_frames",
            self.confirm_frames as f64,
            1.0,
        )?;
        positive("situation.objecter.gate_sizes", self.gate_sizes)?;
        positive("situation.objecter.min_gate_px", self.min_gate_px)?;
        at_least(
            "situation.objecter.max_area_ratio",
            self.max_area_ratio,
            1.0 + 1e-6,
        )?;
        positive(
            "situation.objecter.max_colour_delta_e",
            self.max_colour_delta_e,
        )?;
        weights([
            ("situation.objecter.position_weight", self.position_weight),
            ("situation.objecter.size_weight", self.size_weight),
            ("situation.objecter.colour_weight", self.colour_weight),
        ])?;
        fraction(
            "situation.objecter.velocity_smoothing",
            self.velocity_smoothing,
        )
    }
}

/// `[situation]`: the situation model (3-D permanence, smoothing, occlusion, table).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SituationConfig {
    /// The 2-D objecters.
    pub objecter: ObjecterConfig,
    /// Height of the table surface in the table frame, metres (0 when the frame's
    /// origin is on the surface, as in the default rig).
    pub table_z_m: f64,
    /// Position gate for matching an object percept to a model object, metres, from
    /// the object's predicted position.
    pub object_gate_m: f64,
    /// Colour gate for the same match, CIEDE2000 ΔE.
    pub object_max_colour_delta_e: f64,
    /// Frames in a row a new object must be perceived before it enters the model.
    pub object_confirm_frames: u32,
    /// Frames in a row an object may go unperceived (with no hand near it) before it
    /// leaves the model.
    pub object_hold_frames: u32,
    /// Position gate for matching a hand percept to a model hand (its tip), metres.
    pub hand_gate_m: f64,
    /// Frames in a row a new hand must be perceived before it enters the model.
    pub hand_confirm_frames: u32,
    /// Frames in a row a hand may go unperceived before it leaves the model.
    pub hand_hold_frames: u32,
    /// Alpha-beta filter: share of a position residual taken into the position.
    pub smoothing_alpha: f64,
    /// Alpha-beta filter: share of a position residual (over the time step) taken into
    /// the velocity.
    pub smoothing_beta: f64,
    /// Speed above which a still thing starts moving, metres a second.
    pub moving_start_m_s: f64,
    /// Speed below which a moving thing stops, metres a second (below the start speed,
    /// so a speed near the limit does not toggle `moving`).
    pub moving_stop_m_s: f64,
    /// An unperceived object is occluded, not gone, while a hand's body or the line of
    /// sight to it passes within this distance of it, metres.
    pub occlusion_radius_m: f64,
    /// Length of the hand's body behind the tip, along its direction, metres (the part
    /// that can hide an object).
    pub hand_length_m: f64,
    /// An object whose bottom is measured within this height of the table, with no hand
    /// near, rests on it: its centre is put at table height + radius, metres.
    pub rest_tolerance_m: f64,
    /// A hand tip within this distance of an object's surface may be carrying it: the
    /// object's measured height is kept, metres.
    pub carry_distance_m: f64,
    /// A hand whose finger or palm comes within this distance of a resting object's
    /// solid (`situation::contact`) can set it moving, metres. A hand farther away that
    /// cuts into the object's view (a finger pointing over it) leaves it where it is:
    /// an object does not start moving without contact.
    pub anchor_release_m: f64,
    /// An imagined object is replaced by a sensed one of its colour (and shape, when
    /// both are known) within this distance of its described position, metres.
    pub imagined_match_radius_m: f64,
    /// Smoothing of an object's radius (exponential, weight of the newest measurement).
    pub radius_smoothing: f64,
}

impl Default for SituationConfig {
    fn default() -> Self {
        Self {
            objecter: ObjecterConfig::default(),
            table_z_m: 0.0,
            object_gate_m: 0.08,
            object_max_colour_delta_e: 30.0,
            object_confirm_frames: 2,
            object_hold_frames: 8,
            hand_gate_m: 0.15,
            hand_confirm_frames: 2,
            hand_hold_frames: 5,
            smoothing_alpha: 0.5,
            smoothing_beta: 0.2,
            moving_start_m_s: 0.06,
            moving_stop_m_s: 0.03,
            occlusion_radius_m: 0.06,
            hand_length_m: 0.18,
            rest_tolerance_m: 0.02,
            carry_distance_m: 0.04,
            anchor_release_m: 0.015,
            imagined_match_radius_m: 0.15,
            radius_smoothing: 0.3,
        }
    }
}

impl SituationConfig {
    /// Objects' confirmation and hold counts.
    pub fn object_hysteresis(&self) -> Hysteresis {
        Hysteresis {
            confirm_frames: self.object_confirm_frames,
            hold_frames: self.object_hold_frames,
        }
    }

    /// Hands' confirmation and hold counts.
    pub fn hand_hysteresis(&self) -> Hysteresis {
        Hysteresis {
            confirm_frames: self.hand_confirm_frames,
            hold_frames: self.hand_hold_frames,
        }
    }

    /// Checks every value's range; the error names the first bad key.
    pub fn validate(&self) -> Result<(), SituationConfigError> {
        self.objecter.validate()?;
        if !self.table_z_m.is_finite() {
            return Err(SituationConfigError::OutOfRange {
                key: "situation.table_z_m",
                value: self.table_z_m,
                problem: "must be a finite number",
            });
        }
        positive("situation.object_gate_m", self.object_gate_m)?;
        positive(
            "situation.object_max_colour_delta_e",
            self.object_max_colour_delta_e,
        )?;
        at_least(
            "situation.object_confirm_frames",
            self.object_confirm_frames as f64,
            1.0,
        )?;
        positive("situation.hand_gate_m", self.hand_gate_m)?;
        at_least(
            "situation.hand_confirm_frames",
            self.hand_confirm_frames as f64,
            1.0,
        )?;
        fraction("situation.smoothing_alpha", self.smoothing_alpha)?;
        fraction("situation.smoothing_beta", self.smoothing_beta)?;
        positive("situation.moving_start_m_s", self.moving_start_m_s)?;
        positive("situation.moving_stop_m_s", self.moving_stop_m_s)?;
        if self.moving_stop_m_s > self.moving_start_m_s {
            return Err(SituationConfigError::OutOfRange {
                key: "situation.moving_stop_m_s",
                value: self.moving_stop_m_s,
                problem: "must not exceed situation.moving_start_m_s",
            });
        }
        positive("situation.occlusion_radius_m", self.occlusion_radius_m)?;
        positive("situation.hand_length_m", self.hand_length_m)?;
        at_least("situation.rest_tolerance_m", self.rest_tolerance_m, 0.0)?;
        at_least("situation.carry_distance_m", self.carry_distance_m, 0.0)?;
        at_least("situation.anchor_release_m", self.anchor_release_m, 0.0)?;
        positive(
            "situation.imagined_match_radius_m",
            self.imagined_match_radius_m,
        )?;
        fraction("situation.radius_smoothing", self.radius_smoothing)
    }
}

fn at_least(key: &'static str, value: f64, min: f64) -> Result<(), SituationConfigError> {
    if value.is_finite() && value >= min {
        Ok(())
    } else {
        Err(SituationConfigError::OutOfRange {
            key,
            value,
            problem: if min >= 1.0 {
                "must be at least 1"
            } else {
                "must be a finite number not below 0"
            },
        })
    }
}

fn positive(key: &'static str, value: f64) -> Result<(), SituationConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SituationConfigError::OutOfRange {
            key,
            value,
            problem: "must be a finite number above 0",
        })
    }
}

/// A share in (0, 1].
fn fraction(key: &'static str, value: f64) -> Result<(), SituationConfigError> {
    if value.is_finite() && value > 0.0 && value <= 1.0 {
        Ok(())
    } else {
        Err(SituationConfigError::OutOfRange {
            key,
            value,
            problem: "must be above 0 and at most 1",
        })
    }
}

/// Cost weights (key, value): none negative, not all zero.
fn weights(weights: [(&'static str, f64); 3]) -> Result<(), SituationConfigError> {
    let sum: f64 = weights.iter().map(|(_, w)| w).sum();
    match weights.iter().find(|(_, w)| !(w.is_finite() && *w >= 0.0)) {
        Some(&(key, bad)) => Err(SituationConfigError::OutOfRange {
            key,
            value: bad,
            problem: "cost weights must be finite and not below 0",
        }),
        None if sum <= 0.0 => Err(SituationConfigError::OutOfRange {
            key: weights[0].0,
            value: sum,
            problem: "cost weights must not all be 0",
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip_through_toml() {
        let config = SituationConfig::default();
        config.validate().unwrap();
        let text = toml::to_string(&config).unwrap();
        let back: SituationConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, config);
    }

    #[test]
    fn partial_tables_fill_in_defaults_and_unknown_keys_are_refused() {
        let config: SituationConfig =
            toml::from_str("object_gate_m = 0.1\n[objecter]\nhold_frames = 9\n").unwrap();
        assert_eq!(config.object_gate_m, 0.1);
        assert_eq!(config.objecter.hold_frames, 9);
        assert_eq!(config.hand_gate_m, SituationConfig::default().hand_gate_m);
        let err = toml::from_str::<SituationConfig>("object_gate = 0.1").unwrap_err();
        assert!(err.to_string().contains("object_gate"), "{err}");
    }

    #[test]
    fn bad_values_name_their_key() {
        let config = SituationConfig {
            moving_stop_m_s: 0.2,
            ..SituationConfig::default()
        };
        let err = config.validate().unwrap_err().to_string();
        assert!(err.starts_with("situation.moving_stop_m_s = 0.2"), "{err}");

        let mut config = SituationConfig::default();
        config.objecter.confirm_frames = 0;
        let err = config.validate().unwrap_err().to_string();
        assert!(
            err.starts_with("situation.objecter.confirm_frames"),
            "{err}"
        );

        let config = SituationConfig {
            smoothing_alpha: f64::NAN,
            ..SituationConfig::default()
        };
        assert!(config.validate().is_err());
    }
}
