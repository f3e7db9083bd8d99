//! Position and velocity of a tracked thing, smoothed frame to frame.

use crate::frame::SessionTime;
use crate::situation::config::SituationConfig;
use nalgebra::{Point3, Vector3};

/// Position and velocity smoothed by an alpha-beta filter, with `moving` decided with
/// hysteresis between a start and a stop speed.
#[derive(Clone, Debug)]
pub(super) struct Kinematics {
    pub(super) position: Point3<f64>,
    pub(super) velocity: Vector3<f64>,
    pub(super) moving: bool,
    /// Capture time of the last measurement taken in.
    pub(super) updated: SessionTime,
}

impl Kinematics {
    pub(super) fn new(position: Point3<f64>, t: SessionTime) -> Self {
        Self {
            position,
            velocity: Vector3::zeros(),
            moving: false,
            updated: t,
        }
    }

    pub(super) fn predicted(&self, t: SessionTime) -> Point3<f64> {
        self.position + self.velocity * (t.0 - self.updated.0)
    }

    pub(super) fn correct(
        &mut self,
        measured: Point3<f64>,
        t: SessionTime,
        config: &SituationConfig,
    ) {
        let dt = t.0 - self.updated.0;
        let predicted = self.predicted(t);
        let residual = measured - predicted;
        self.position = predicted + residual * config.smoothing_alpha;
        if dt > 0.0 {
            self.velocity += residual * (config.smoothing_beta / dt);
        }
        self.updated = t;
        let speed = self.velocity.norm();
        if speed > config.moving_start_m_s {
            self.moving = true;
        } else if speed < config.moving_stop_m_s {
            self.moving = false;
        }
    }

    /// Forget the motion: the thing is still (hidden under a hand) or was lost.
    pub(super) fn settle(&mut self, t: SessionTime) {
        self.velocity = Vector3::zeros();
        self.moving = false;
        self.updated = t;
    }
}
