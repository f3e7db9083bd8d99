//! The debounced state every detector family shares: a condition must hold for a
//! number of consecutive frames (or a duration) before the state flips, and the flip
//! is dated to the *first* frame of that run (docs/EVENTS.md: event time = first frame
//! in which the condition held; the confirming frame is only the detection time).

use crate::frame::SessionTime;

/// How long a condition must hold before a latch believes it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Confirm {
    /// This many consecutive frames (1 = at once).
    Frames(u32),
    /// Held in every frame from the first one for at least this many seconds.
    Duration(f64),
}

impl Confirm {
    fn is_met(self, run: &Run<impl Sized>, now: SessionTime) -> bool {
        match self {
            Confirm::Frames(frames) => run.frames >= frames.max(1),
            Confirm::Duration(seconds) => now.0 - run.first.0 >= seconds,
        }
    }
}

/// A run of frames in which the flipping condition held, with what the first frame saw.
#[derive(Clone, Debug)]
struct Run<P> {
    first: SessionTime,
    frames: u32,
    payload: P,
}

/// A confirmed change of state: dated to the first frame of the run, carrying what
/// that frame measured.
#[derive(Clone, Debug)]
pub struct Flip<P> {
    /// Capture time of the first frame in which the condition held.
    pub first: SessionTime,
    /// What the caller recorded at that first frame (positions, distances).
    pub payload: P,
    /// The state after the flip.
    pub active: bool,
}

/// A debounced boolean state.
#[derive(Clone, Debug)]
pub struct Latch<P> {
    active: bool,
    run: Option<Run<P>>,
}

impl<P> Default for Latch<P> {
    fn default() -> Self {
        Self {
            active: false,
            run: None,
        }
    }
}

impl<P> Latch<P> {
    /// Whether the confirmed state is on.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// Whether a run towards a flip is under way (not yet confirmed).
    pub fn is_pending(&self) -> bool {
        self.run.is_some()
    }

    /// Feeds one frame. `on` is the condition that switches an inactive latch on, `off`
    /// the one that switches an active latch off (they differ by a hysteresis);
    /// `payload` is called only on the first frame of a run.
    pub fn update(
        &mut self,
        now: SessionTime,
        on: bool,
        off: bool,
        confirm_on: Confirm,
        confirm_off: Confirm,
        payload: impl FnOnce() -> P,
    ) -> Option<Flip<P>> {
        let (flipping, confirm) = if self.active {
            (off, confirm_off)
        } else {
            (on, confirm_on)
        };
        if !flipping {
            self.run = None;
            return None;
        }
        let run = self.run.get_or_insert_with(|| Run {
            first: now,
            frames: 0,
            payload: payload(),
        });
        run.frames += 1;
        if !confirm.is_met(run, now) {
            return None;
        }
        let run = self.run.take()?;
        self.active = !self.active;
        Some(Flip {
            first: run.first,
            payload: run.payload,
            active: self.active,
        })
    }

    /// Forces the latch off (its subject left the model), dropping any pending run.
    /// Returns whether it was on.
    pub fn reset(&mut self) -> bool {
        self.run = None;
        std::mem::replace(&mut self.active, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed(latch: &mut Latch<f64>, t: f64, on: bool, off: bool) -> Option<Flip<f64>> {
        latch.update(
            SessionTime(t),
            on,
            off,
            Confirm::Frames(2),
            Confirm::Frames(2),
            || t,
        )
    }

    #[test]
    fn flip_is_dated_to_first_frame_of_the_run() {
        let mut latch = Latch::default();
        assert!(feed(&mut latch, 0.0, false, false).is_none());
        assert!(feed(&mut latch, 0.1, true, false).is_none());
        let flip = feed(&mut latch, 0.2, true, false).unwrap();
        assert_eq!(flip.first, SessionTime(0.1));
        assert_eq!(flip.payload, 0.1);
        assert!(flip.active && latch.is_active());
    }

    #[test]
    fn a_broken_run_starts_again() {
        let mut latch = Latch::default();
        assert!(feed(&mut latch, 0.0, true, false).is_none());
        assert!(feed(&mut latch, 0.1, false, false).is_none());
        assert!(feed(&mut latch, 0.2, true, false).is_none());
        assert_eq!(
            feed(&mut latch, 0.3, true, false).unwrap().first,
            SessionTime(0.2)
        );
    }

    #[test]
    fn duration_confirm_waits_for_the_time() {
        let mut latch: Latch<()> = Latch::default();
        let confirm = Confirm::Duration(0.5);
        for i in 0..5 {
            let t = SessionTime(f64::from(i) * 0.1);
            assert!(
                latch
                    .update(t, true, false, confirm, confirm, || ())
                    .is_none()
            );
        }
        let flip = latch
            .update(SessionTime(0.5), true, false, confirm, confirm, || ())
            .unwrap();
        assert_eq!(flip.first, SessionTime(0.0));
    }
}
