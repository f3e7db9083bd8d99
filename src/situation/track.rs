//! What the 2-D objecter and the 3-D situation model share: the prices of their gated
//! assignment of measurements to tracks ([`crate::assignment`]), and the hysteresis
//! that decides when a track is confirmed and when it is given up.

use crate::assignment::Gate;

/// The prices of matching measurements to tracks, on costs normalised to the gate
/// (1.0 at the gate): a measurement left unmatched costs just over the gate, so a pair
/// inside its gate is always preferred to a new track; a track missing a frame costs
/// nothing (its [`TrackLife`] counts the miss).
pub const TRACKING_GATE: Gate = Gate {
    max_cost: 1.0,
    unpaired_row: 1.0 + 1e-6,
    unpaired_column: 0.0,
};

/// Confirmation and hold counts of one kind of track.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Hysteresis {
    /// Consecutive frames a new track must be matched before it is confirmed.
    pub confirm_frames: u32,
    /// Consecutive frames a confirmed track may go unmatched before it is dropped.
    pub hold_frames: u32,
}

/// The life of one track: confirmed after `confirm_frames` consecutive hits, dropped
/// after more than `hold_frames` consecutive misses. A track that misses before it is
/// confirmed is dropped at once, so a region that shows for a frame or two never
/// appears; a confirmed one that flickers for up to `hold_frames` never disappears.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TrackLife {
    consecutive_hits: u32,
    consecutive_misses: u32,
    confirmed: bool,
}

impl TrackLife {
    /// A track born from one measurement (its first hit).
    pub fn born(rules: Hysteresis) -> Self {
        let mut life = Self {
            consecutive_hits: 0,
            consecutive_misses: 0,
            confirmed: false,
        };
        life.hit(rules);
        life
    }

    /// A track that is confirmed from the start (e.g. one taken over from another).
    pub fn confirmed() -> Self {
        Self {
            consecutive_hits: 1,
            consecutive_misses: 0,
            confirmed: true,
        }
    }

    /// The track was matched this frame.
    pub fn hit(&mut self, rules: Hysteresis) {
        self.consecutive_hits = self.consecutive_hits.saturating_add(1);
        self.consecutive_misses = 0;
        if self.consecutive_hits >= rules.confirm_frames {
            self.confirmed = true;
        }
    }

    /// The track was not matched this frame.
    pub fn miss(&mut self) {
        self.consecutive_misses = self.consecutive_misses.saturating_add(1);
        self.consecutive_hits = 0;
    }

    /// The track went unmatched for a known, blameless reason (it is hidden): its
    /// misses so far do not count towards the hold.
    pub fn excuse(&mut self) {
        self.consecutive_misses = 0;
    }

    /// Whether the track has been confirmed (it is reported).
    pub fn is_confirmed(&self) -> bool {
        self.confirmed
    }

    /// Consecutive frames without a match (0 when matched this frame).
    pub fn misses(&self) -> u32 {
        self.consecutive_misses
    }

    /// Whether the track should be given up now.
    pub fn is_expired(&self, rules: Hysteresis) -> bool {
        if self.confirmed {
            self.consecutive_misses > rules.hold_frames
        } else {
            self.consecutive_misses > 0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hysteresis_confirms_and_holds() {
        let rules = Hysteresis {
            confirm_frames: 3,
            hold_frames: 2,
        };
        let mut life = TrackLife::born(rules);
        assert!(!life.is_confirmed());
        life.hit(rules);
        assert!(!life.is_confirmed());
        life.hit(rules);
        assert!(life.is_confirmed());
        life.miss();
        life.miss();
        assert!(!life.is_expired(rules));
        life.miss();
        assert!(life.is_expired(rules));

        let mut flicker = TrackLife::born(rules);
        flicker.miss();
        assert!(
            flicker.is_expired(rules),
            "a tentative track dies on its first miss"
        );
    }
}
