//! Gaps in the link, as events a dialogue system can hear of (`link_lost`,
//! `link_restored`; docs/EVENTS.md).
//!
//! The memory watches the percepts: none for `link.stale_after_ms` and the robot's eyes
//! are lost; the next pair restores them. A memory that was down itself (killed, then
//! restarted) saw nothing of its own gap, so the eyes keep watch too: they note when the
//! memory's liveliness token went, and every pair they send carries the last such gap.
//! A restarted memory takes a gap that began before it started from there, once.

use crate::frame::SessionTime;
use crate::memory::detectors::{DraftId, EventDraft};
use crate::memory::event::{EventKind, Evidence, ThingKind, ThingRef};
use crate::units::TablePoint;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// What the eyes say of the memory's last absence: when its token went, on the eyes'
/// session clock.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MemoryGap {
    /// The eyes' session time the memory's liveliness token was seen to go.
    pub since: SessionTime,
}

/// The eyes' record of the memory's comings and goings, fed by its liveliness token.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MemoryWatch {
    last_gap: Option<MemoryGap>,
}

impl MemoryWatch {
    /// The memory's token came (`alive`) or went, at `now` on the eyes' clock.
    pub fn change(&mut self, alive: bool, now: SessionTime) {
        if !alive {
            self.last_gap = Some(MemoryGap { since: now });
        }
    }

    /// The memory's last absence, for the pairs sent from now on.
    pub fn last_gap(&self) -> Option<MemoryGap> {
        self.last_gap
    }
}

/// The subject of the link's events: the robot's eyes, at the head's neck.
pub fn eyes_ref(neck: TablePoint) -> ThingRef {
    ThingRef {
        id: "eyes".to_owned(),
        kind: ThingKind::Eyes,
        color: None,
        size: None,
        shape: None,
        position: [neck.x, neck.y, neck.z],
    }
}

/// The last pair heard: its capture time and when it arrived (the memory's clock).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Heard {
    capture: SessionTime,
    arrived: SessionTime,
}

/// The memory's watch on one robot's percepts: the drafts of `link_lost` and
/// `link_restored`, every time on the memory's session clock.
#[derive(Clone, Debug)]
pub struct LinkWatch {
    stale_after_s: f64,
    subject: ThingRef,
    last: Option<Heard>,
    first_capture: Option<SessionTime>,
    /// The open `link_lost`: its draft and its time.
    lost: Option<(DraftId, SessionTime)>,
    /// A gap reported by the eyes has been taken (at most one per memory process).
    eyes_gap_taken: bool,
}

impl LinkWatch {
    /// Lost after `stale_after` without percepts; the events name `subject`.
    pub fn new(stale_after: Duration, subject: ThingRef) -> Self {
        Self {
            stale_after_s: stale_after.as_secs_f64(),
            subject,
            last: None,
            first_capture: None,
            lost: None,
            eyes_gap_taken: false,
        }
    }

    /// A pair captured at `capture` arrived at `now`, the eyes' last gap in the memory
    /// (`eyes_gap`) put on the memory's clock: the drafts to store.
    pub fn heard(
        &mut self,
        capture: SessionTime,
        now: SessionTime,
        eyes_gap: Option<SessionTime>,
    ) -> Vec<EventDraft> {
        let first_capture = *self.first_capture.get_or_insert(capture);
        let mut drafts = Vec::new();
        // A gap that began before this memory did: it was down, and only the eyes saw
        // it. It ended when this memory first heard them.
        if let Some(since) = eyes_gap
            && since.0 < 0.0
            && !self.eyes_gap_taken
        {
            self.eyes_gap_taken = true;
            let lost = self.lost_draft(since, now);
            let restored = self.restored_draft((lost.draft, since), first_capture, now);
            drafts.extend([lost, restored]);
        }
        if let Some(open) = self.lost.take() {
            drafts.push(self.restored_draft(open, capture, now));
        }
        self.last = Some(Heard {
            capture,
            arrived: now,
        });
        drafts
    }

    /// The clock reads `now`: a `link_lost` when the silence has just grown past
    /// `stale_after`, dated to the last pair heard. Nothing before the first pair: no
    /// link was there to lose.
    pub fn tick(&mut self, now: SessionTime) -> Option<EventDraft> {
        let last = self.last?;
        if self.lost.is_some() || now.0 - last.arrived.0 <= self.stale_after_s {
            return None;
        }
        let draft = self.lost_draft(last.capture, now);
        self.lost = Some((draft.draft, last.capture));
        Some(draft)
    }

    /// No percepts now: never heard, or lost.
    pub fn stale(&self) -> bool {
        self.last.is_none() || self.lost.is_some()
    }

    fn lost_draft(&self, t: SessionTime, now: SessionTime) -> EventDraft {
        self.draft(EventKind::LinkLost, t, now, Evidence::default(), Vec::new())
    }

    fn restored_draft(
        &self,
        (lost, since): (DraftId, SessionTime),
        t: SessionTime,
        now: SessionTime,
    ) -> EventDraft {
        let evidence = Evidence {
            gap_s: Some(t.0 - since.0),
            ..Evidence::default()
        };
        self.draft(EventKind::LinkRestored, t, now, evidence, vec![lost])
    }

    /// A draft about the eyes, of nothing else.
    fn draft(
        &self,
        kind: EventKind,
        t: SessionTime,
        now: SessionTime,
        evidence: Evidence,
        from: Vec<DraftId>,
    ) -> EventDraft {
        EventDraft::new(kind, t, now, self.subject.clone(), None, evidence, from)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn watch() -> LinkWatch {
        LinkWatch::new(
            Duration::from_millis(600),
            eyes_ref(TablePoint::new(0.0, -0.3, 0.4)),
        )
    }

    fn kinds(drafts: &[EventDraft]) -> Vec<EventKind> {
        drafts.iter().map(|d| d.kind).collect()
    }

    #[test]
    fn silence_past_the_stale_time_is_one_loss_and_the_next_pair_restores() {
        let mut w = watch();
        assert!(w.stale(), "never heard is stale");
        assert_eq!(w.tick(SessionTime(5.0)), None, "nothing to lose yet");
        assert!(w.heard(SessionTime(0.9), SessionTime(1.0), None).is_empty());
        assert!(!w.stale());
        assert_eq!(w.tick(SessionTime(1.5)), None, "within the stale time");
        let lost = w.tick(SessionTime(1.7)).expect("lost");
        assert_eq!(
            (lost.kind, lost.t, lost.detected),
            (EventKind::LinkLost, SessionTime(0.9), SessionTime(1.7))
        );
        assert_eq!(lost.subject.kind, ThingKind::Eyes);
        assert!(w.stale());
        assert_eq!(w.tick(SessionTime(9.0)), None, "lost once");
        let restored = w.heard(SessionTime(4.0), SessionTime(4.1), None);
        assert_eq!(kinds(&restored), [EventKind::LinkRestored]);
        assert_eq!(restored[0].from, [lost.draft]);
        assert_eq!(restored[0].evidence.gap_s, Some(4.0 - 0.9));
        assert_eq!(
            (restored[0].t, restored[0].detected),
            (SessionTime(4.0), SessionTime(4.1))
        );
        assert!(!w.stale());
        assert!(w.heard(SessionTime(4.1), SessionTime(4.2), None).is_empty());
    }

    #[test]
    fn a_gap_the_eyes_saw_before_this_memory_began_is_taken_once() {
        let mut w = watch();
        // The first pairs may come before the eyes see the new memory's token.
        assert!(w.heard(SessionTime(0.5), SessionTime(0.6), None).is_empty());
        let pair = w.heard(SessionTime(0.6), SessionTime(0.7), Some(SessionTime(-3.0)));
        assert_eq!(kinds(&pair), [EventKind::LinkLost, EventKind::LinkRestored]);
        assert_eq!(
            (pair[0].t, pair[1].t),
            (SessionTime(-3.0), SessionTime(0.5))
        );
        assert_eq!(pair[1].from, [pair[0].draft]);
        assert!(
            w.heard(SessionTime(0.7), SessionTime(0.8), Some(SessionTime(-3.0)))
                .is_empty()
        );
        // A gap within this memory's life is its own watch's to see, not the eyes'.
        assert!(
            w.heard(SessionTime(0.8), SessionTime(0.9), Some(SessionTime(0.85)))
                .is_empty()
        );
    }

    #[test]
    fn the_eyes_note_when_the_memory_went() {
        let mut eyes = MemoryWatch::default();
        eyes.change(true, SessionTime(0.2));
        assert_eq!(eyes.last_gap(), None);
        eyes.change(false, SessionTime(7.5));
        eyes.change(true, SessionTime(9.0));
        assert_eq!(
            eyes.last_gap(),
            Some(MemoryGap {
                since: SessionTime(7.5)
            })
        );
    }
}
