//! The eyes' clock on the memory's side.
//!
//! Percepts carry their capture times as the eyes' session seconds, and every message
//! the eyes' wall clock when it was sent. The memory estimates the offset between the
//! hosts' wall clocks as the smallest `received − sent` over the latest
//! [`OFFSET_WINDOW`] messages: each sample is the offset plus that message's one-way
//! delay, and the smallest is the one that waited least in queues, so the estimate
//! errs by the link's least delay (well under a millisecond on a LAN), always late.
//!
//! Capture times are put on the memory's session clock by one shift per eyes
//! session, fixed at its first message: `t_memory = t_eyes + (eyes start − memory
//! start) + offset`. Times of one eyes session thus keep the eyes' own spacing and
//! order — a later, better offset estimate never moves an event already stored — and
//! an eyes restart (a new session start in the header) takes a new shift.

use super::wire::Header;
use crate::frame::{SessionTime, seconds_between};
use crate::vision::percept::StereoPercepts;
use chrono::{DateTime, Utc};
use serde::Serialize;
use std::collections::VecDeque;

/// How many of the latest messages the offset estimate is the minimum over.
pub const OFFSET_WINDOW: usize = 256;

/// How one eyes session's times are put on the memory's clock.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Mapping {
    /// The eyes' session time 0, on the eyes' wall clock.
    pub eyes_session_start: DateTime<Utc>,
    /// Memory clock − eyes clock when the session was first heard, seconds.
    pub offset_s: f64,
    /// What is added to the eyes' session times: their start on the memory's clock
    /// minus the memory's session start, seconds.
    pub shift_s: f64,
}

impl Mapping {
    /// An eyes session time on the memory's session clock.
    pub fn to_memory(&self, t: SessionTime) -> SessionTime {
        SessionTime(t.0 + self.shift_s)
    }

    /// Every time in `percepts` (the pair's and each item's first sighting) put on the
    /// memory's session clock.
    pub fn percepts_to_memory(&self, percepts: &mut StereoPercepts) {
        percepts.t = self.to_memory(percepts.t);
        for o in &mut percepts.objects {
            o.first_seen = self.to_memory(o.first_seen);
        }
        for h in &mut percepts.hands {
            h.first_seen = self.to_memory(h.first_seen);
        }
        for m in &mut percepts.mono {
            m.first_seen = self.to_memory(m.first_seen);
        }
    }
}

/// The offset estimate and the mapping of the eyes session being heard.
#[derive(Clone, Debug)]
pub struct EyesClock {
    memory_start: DateTime<Utc>,
    samples: VecDeque<f64>,
    mapping: Option<Mapping>,
}

impl EyesClock {
    /// For a memory whose session time 0 is `memory_start` (its own wall clock).
    pub fn new(memory_start: DateTime<Utc>) -> Self {
        Self {
            memory_start,
            samples: VecDeque::with_capacity(OFFSET_WINDOW),
            mapping: None,
        }
    }

    /// Takes in a message from the eyes received at `received` (the memory's wall
    /// clock); the mapping for its session.
    pub fn observe(&mut self, header: &Header, received: DateTime<Utc>) -> Mapping {
        if self.samples.len() == OFFSET_WINDOW {
            self.samples.pop_front();
        }
        let sample = seconds_between(header.sent, received);
        self.samples.push_back(sample);
        match self.mapping {
            Some(m) if m.eyes_session_start == header.session_start => m,
            _ => {
                let offset_s = self.offset_s().unwrap_or(sample);
                let mapping = Mapping {
                    eyes_session_start: header.session_start,
                    offset_s,
                    shift_s: seconds_between(self.memory_start, header.session_start) + offset_s,
                };
                self.mapping = Some(mapping);
                mapping
            }
        }
    }

    /// Memory clock − eyes clock now, seconds (late by at most the least delay seen).
    pub fn offset_s(&self) -> Option<f64> {
        self.samples.iter().copied().reduce(f64::min)
    }

    /// The mapping of the latest eyes session heard.
    pub fn mapping(&self) -> Option<Mapping> {
        self.mapping
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::wire::SCHEMA;
    use chrono::TimeDelta;

    fn at(s: f64) -> DateTime<Utc> {
        let t0: DateTime<Utc> = "2026-05-01T10:00:00Z".parse().unwrap();
        t0 + TimeDelta::microseconds((s * 1e6).round() as i64)
    }

    /// The eyes' clock runs `skew` seconds behind the memory's.
    fn header(eyes_start: f64, sent_eyes_clock: f64, seq: u64) -> Header {
        Header {
            schema: SCHEMA,
            robot: "r1".into(),
            session_start: at(eyes_start),
            sent: at(sent_eyes_clock),
            seq,
        }
    }

    #[test]
    fn the_offset_is_the_least_delayed_sample_and_times_keep_the_eyes_spacing() {
        // The memory started at 0; the eyes at 5 on their clock, which is 2 s behind.
        let skew = 2.0;
        let mut clock = EyesClock::new(at(0.0));
        let delays = [0.030, 0.004, 0.012, 0.001, 0.050];
        let mut first = None;
        for (k, delay) in delays.iter().enumerate() {
            let sent = 6.0 + k as f64 / 15.0;
            let mapping = clock.observe(&header(5.0, sent, k as u64), at(sent + skew + delay));
            first.get_or_insert(mapping);
            // Fixed at the first message: the spacing of the eyes' times is kept.
            assert_eq!(mapping, first.unwrap());
        }
        let offset = clock.offset_s().unwrap();
        assert!((offset - (skew + 0.001)).abs() < 1e-5, "{offset}");
        let mapping = first.unwrap();
        assert!((mapping.offset_s - (skew + 0.030)).abs() < 1e-5);
        // Eyes time 1 s = eyes wall 6 s = memory wall 8 s (+ the first delay).
        let t = mapping.to_memory(SessionTime(1.0));
        assert!((t.0 - (1.0 + 5.0 + skew + 0.030)).abs() < 1e-5, "{t:?}");
    }

    #[test]
    fn an_eyes_restart_takes_a_new_shift_with_the_better_offset() {
        let mut clock = EyesClock::new(at(0.0));
        let a = clock.observe(&header(1.0, 2.0, 0), at(2.020));
        clock.observe(&header(1.0, 3.0, 1), at(3.002));
        let b = clock.observe(&header(10.0, 11.0, 0), at(11.010));
        assert!((a.shift_s - 1.020).abs() < 1e-5, "{a:?}");
        assert!((b.shift_s - 10.002).abs() < 1e-5, "{b:?}");
        assert_eq!(clock.mapping(), Some(b));
    }

    #[test]
    fn every_time_of_a_pair_is_shifted() {
        let mapping = Mapping {
            eyes_session_start: at(0.0),
            offset_s: 0.0,
            shift_s: 2.5,
        };
        let mut percepts = StereoPercepts {
            t: SessionTime(1.0),
            mono: vec![crate::vision::percept::MonoSighting {
                camera: crate::frame::CameraId::Left,
                track: 1,
                centre: crate::units::PixelPoint::new(1.0, 2.0),
                mean_colour: crate::units::Rgb8 { r: 1, g: 2, b: 3 },
                area_px: 4,
                is_hand: false,
                first_seen: SessionTime(0.5),
            }],
            ..StereoPercepts::default()
        };
        mapping.percepts_to_memory(&mut percepts);
        assert_eq!(percepts.t, SessionTime(3.5));
        assert_eq!(percepts.mono[0].first_seen, SessionTime(3.0));
    }
}
