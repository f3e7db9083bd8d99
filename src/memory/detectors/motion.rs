//! started_moving / stopped_moving and moving_up / moving_down, from the velocities the
//! situation model measures, averaged over `speed_window_frames` (the smoothed speed).
//! Starting needs more than `moving_speed`, stopping less than `still_speed`: the gap
//! between the two is the hysteresis that keeps a thing near one speed from flickering.
//!
//! Between the two speeds lies a band in which a thing may be speeding up or slowing
//! down: a start is dated to the first frame of the run that left the still band
//! (speed at or above `still_speed`) and went on past `moving_speed`, a stop to the first
//! frame of the run that fell to `moving_speed` or below and went on under `still_speed`.
//! The situation model's velocity is filtered and lags the thing by a few frames, and a
//! stop's last few centimetres a second are where it lags most: a hand that halts at
//! 0.3 m/s is measured under 0.08 m/s some 4 frames later and under 0.03 m/s some 7
//! frames later, when the halt was long over.
//!
//! The same lag hides a hand's brief halt (a tap, a touch and away): halted for a frame
//! or three, it is measured slowing from 0.4 m/s to 0.05 m/s and speeding up again,
//! never under `still_speed`. So a moving hand also stops at a dip of its smoothed
//! speed (`is_halt`): the speed fell into the dip frame and rises (or holds) after it,
//! and lies under `halt_speed` and under `halt_ratio` of the fastest of the
//! `halt_window_s` before. The stop is dated to the dip frame; the start after it
//! follows the usual rule. Objects are not watched so: the model's object velocities
//! dip without a halt wherever a hand's passing cuts a silhouette.
//!
//! A thing that is already moving when it enters the model (a hand reaching in over the
//! image border) started moving, as far as the eyes can tell, when it was first seen:
//! its started_moving is dated to its `first_seen`, as its appeared is, not to the frame
//! in which the model first gave it a velocity, which comes frames later.

use super::latch::{Confirm, Latch};
use super::{Dated, Drafts, EventsConfig, Sensed, ThingKey, hand_ref, norm, object_ref};
use crate::frame::SessionTime;
use crate::memory::event::{EventKind, Evidence, ThingRef};
use std::collections::{BTreeMap, VecDeque};

/// What the first frame of a movement run measured.
#[derive(Clone, Debug)]
struct Measured {
    subject: ThingRef,
    speed: f64,
    vz: f64,
}

/// One thing's recent velocities and movement states.
#[derive(Debug, Default)]
struct Kinematics {
    window: VecDeque<[f64; 3]>,
    moving: Latch<Measured>,
    up: Latch<Measured>,
    down: Latch<Measured>,
    /// The moving_up event in force, if the thing is moving up.
    rising: Option<Dated>,
    /// The moving_down event in force, if the thing is moving down.
    falling: Option<Dated>,
    /// The latest smoothed velocity.
    smoothed: [f64; 3],
    /// While every frame since the thing entered the model measured it moving: when
    /// it was first seen, which then dates its first started_moving.
    entering: Option<SessionTime>,
    /// The first frame of the current run at or above `still_speed`: where a start
    /// that this run confirms began.
    left_still: Option<SessionTime>,
    /// The first frame of the current run at or below `moving_speed`: where a stop
    /// that this run confirms began.
    left_moving: Option<SessionTime>,
    /// For a hand: its recent speeds, for the halt rule.
    halts: Option<HaltWatch>,
}

/// A hand's recent smoothed speeds, oldest first, and what its last frame measured.
#[derive(Debug, Default)]
struct HaltWatch {
    speeds: VecDeque<(SessionTime, f64)>,
    last: Option<Measured>,
}

impl HaltWatch {
    /// Takes this frame's speed; returns the frame before it, with what it measured,
    /// when that frame was a halt.
    fn take(
        &mut self,
        now: SessionTime,
        measured: Measured,
        cfg: &EventsConfig,
    ) -> Option<(SessionTime, Measured)> {
        let speed = measured.speed;
        let last = self.last.replace(measured);
        let n = self.speeds.len();
        let halt = match (
            n.checked_sub(2).and_then(|k| self.speeds.get(k)),
            self.speeds.back(),
        ) {
            (Some(&(_, before)), Some(&(dip_t, dip))) => {
                let peak = self
                    .speeds
                    .iter()
                    .take(n - 1)
                    .filter(|(t, _)| t.0 >= dip_t.0 - cfg.halt_window_s)
                    .map(|(_, s)| *s)
                    .fold(0.0, f64::max);
                is_halt(peak, before, dip, speed, cfg).then_some(dip_t)
            }
            _ => None,
        };
        self.speeds.push_back((now, speed));
        // The next dip is this frame; the window before it reaches back from here.
        while self
            .speeds
            .front()
            .is_some_and(|(t, _)| t.0 < now.0 - cfg.halt_window_s)
        {
            self.speeds.pop_front();
        }
        halt.zip(last)
    }
}

/// Whether a frame whose smoothed speed was `dip`, between frames at `before` and
/// `after`, was a moving hand's brief halt: the speed fell into it and does not fall
/// further after it, and it is under `halt_speed` and under `halt_ratio` of `peak`,
/// the fastest of the `halt_window_s` before it.
fn is_halt(peak: f64, before: f64, dip: f64, after: f64, cfg: &EventsConfig) -> bool {
    dip <= before && after >= dip && dip < cfg.halt_speed && dip < cfg.halt_ratio * peak
}

/// The movement detector.
#[derive(Debug, Default)]
pub struct MotionDetector {
    things: BTreeMap<ThingKey, Kinematics>,
}

impl MotionDetector {
    /// Feeds one moment: every hand and every object whose velocity was measured.
    pub(crate) fn observe(&mut self, sensed: &Sensed<'_>, cfg: &EventsConfig, drafts: &mut Drafts) {
        let measured = sensed
            .hands
            .iter()
            .map(|h| (ThingKey::Hand(h.id), h.velocity, h.first_seen, hand_ref(h)))
            .chain(sensed.seen_objects().map(|o| {
                (
                    ThingKey::Object(o.id),
                    o.velocity,
                    o.first_seen,
                    object_ref(o),
                )
            }));
        for (key, velocity, first_seen, subject) in measured {
            if !velocity.iter().all(|v| v.is_finite()) {
                // A velocity the model could not measure says nothing about movement.
                continue;
            }
            let kin = self.things.entry(key).or_insert_with(|| Kinematics {
                entering: Some(first_seen),
                halts: matches!(key, ThingKey::Hand(_)).then(HaltWatch::default),
                ..Kinematics::default()
            });
            kin.push(velocity, cfg.speed_window_frames);
            kin.update(sensed.t, subject, cfg, drafts);
        }
    }

    /// Drops a thing that left the model.
    pub(crate) fn forget(&mut self, key: ThingKey) {
        self.things.remove(&key);
    }

    /// The thing's smoothed speed, metres a second, if it has been measured.
    pub fn speed(&self, key: ThingKey) -> Option<f64> {
        self.things.get(&key).map(|k| norm(k.smoothed))
    }

    /// The thing's smoothed vertical velocity, metres a second (up is positive), if it
    /// has been measured.
    pub fn vertical_velocity(&self, key: ThingKey) -> Option<f64> {
        self.things.get(&key).map(|k| k.smoothed[2])
    }

    /// Whether the thing is confirmed as moving.
    pub fn is_moving(&self, key: ThingKey) -> bool {
        self.things.get(&key).is_some_and(|k| k.moving.is_active())
    }

    /// The moving_up event in force for the thing.
    pub fn rising(&self, key: ThingKey) -> Option<Dated> {
        self.things.get(&key).and_then(|k| k.rising)
    }

    /// The moving_down event in force for the thing.
    pub fn falling(&self, key: ThingKey) -> Option<Dated> {
        self.things.get(&key).and_then(|k| k.falling)
    }
}

impl Kinematics {
    fn push(&mut self, velocity: [f64; 3], window: u32) {
        self.window.push_back(velocity);
        while self.window.len() > window as usize {
            self.window.pop_front();
        }
        let n = self.window.len().max(1) as f64;
        let mut sum = [0.0; 3];
        for v in &self.window {
            for (s, c) in sum.iter_mut().zip(v) {
                *s += c;
            }
        }
        self.smoothed = sum.map(|s| s / n);
    }

    fn update(
        &mut self,
        now: SessionTime,
        subject: ThingRef,
        cfg: &EventsConfig,
        drafts: &mut Drafts,
    ) {
        let speed = norm(self.smoothed);
        let vz = self.smoothed[2];
        let confirm = Confirm::Frames(cfg.confirm_frames);
        let measured = || Measured {
            subject: subject.clone(),
            speed,
            vz,
        };
        let emit = |drafts: &mut Drafts, kind, m: Measured, t| {
            let evidence = Evidence {
                speed_m_s: Some(m.speed),
                vz_m_s: Some(m.vz),
                ..Evidence::default()
            };
            drafts.push(kind, t, m.subject, None, evidence, Vec::new())
        };
        let halt = self
            .halts
            .as_mut()
            .and_then(|w| w.take(now, measured(), cfg));
        if let Some((dip, m)) = halt.filter(|_| self.moving.is_active()) {
            self.moving.reset();
            self.entering = None;
            self.left_moving = None;
            // A start after the halt begins after it.
            self.left_still = None;
            emit(drafts, EventKind::StoppedMoving, m, dip);
        }
        if speed <= cfg.moving_speed {
            self.entering = None;
            self.left_moving.get_or_insert(now);
        } else {
            self.left_moving = None;
        }
        if speed >= cfg.still_speed {
            self.left_still.get_or_insert(now);
        } else {
            self.left_still = None;
        }
        if let Some(flip) = self.moving.update(
            now,
            speed > cfg.moving_speed,
            speed < cfg.still_speed,
            confirm,
            confirm,
            measured,
        ) {
            let earliest = |band: Option<SessionTime>| {
                band.filter(|t| t.0 < flip.first.0).unwrap_or(flip.first)
            };
            let (kind, t) = if flip.active {
                let since_seen = self.entering.filter(|seen| seen.0 < flip.first.0);
                let started = since_seen.unwrap_or_else(|| earliest(self.left_still));
                (EventKind::StartedMoving, started)
            } else {
                (EventKind::StoppedMoving, earliest(self.left_moving))
            };
            self.entering = None;
            emit(drafts, kind, flip.payload, t);
        }
        if let Some(flip) = self.up.update(
            now,
            vz > cfg.vertical_speed,
            vz <= cfg.vertical_speed,
            confirm,
            confirm,
            measured,
        ) {
            self.rising = flip
                .active
                .then(|| emit(drafts, EventKind::MovingUp, flip.payload, flip.first));
        }
        if let Some(flip) = self.down.update(
            now,
            vz < -cfg.vertical_speed,
            vz >= -cfg.vertical_speed,
            confirm,
            confirm,
            measured,
        ) {
            self.falling = flip
                .active
                .then(|| emit(drafts, EventKind::MovingDown, flip.payload, flip.first));
        }
    }
}
