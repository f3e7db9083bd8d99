//! human_appeared / human_left: the situation model's human (from the face stage)
//! changing between present and absent. The model already debounces (faces in a row to
//! appear, a stretch of missed faces to leave), so an event is the change itself, dated
//! to when the model says the new state began (`HumanState::since`).

use super::Drafts;
use crate::memory::event::{EventKind, Evidence, ThingKind, ThingRef};
use crate::situation::human::HumanState;

/// The id events give the human.
pub const HUMAN_ID: &str = "human";

/// The human_appeared / human_left detector.
#[derive(Debug, Default)]
pub struct HumanDetector {
    /// Whether the last moment had the human present.
    present: bool,
}

/// How an event names the human: at their head.
pub fn human_ref(human: &HumanState) -> ThingRef {
    ThingRef {
        id: HUMAN_ID.into(),
        kind: ThingKind::Human,
        color: None,
        size: None,
        shape: None,
        position: [human.head.x, human.head.y, human.head.z],
    }
}

impl HumanDetector {
    /// Feeds one moment's human.
    pub(crate) fn observe(&mut self, human: Option<&HumanState>, drafts: &mut Drafts) {
        let present = human.is_some_and(|h| h.present);
        if present == self.present {
            return;
        }
        self.present = present;
        if let Some(h) = human {
            let kind = if present {
                EventKind::HumanAppeared
            } else {
                EventKind::HumanLeft
            };
            drafts.push(
                kind,
                h.since,
                human_ref(h),
                None,
                Evidence::default(),
                Vec::new(),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::frame::SessionTime;
    use crate::memory::detectors::{EventDetector, EventsConfig};
    use crate::memory::event::{EventKind, ThingKind};
    use crate::situation::human::{HumanState, TableSide};
    use crate::situation::moment::Moment;
    use crate::units::TablePoint;

    fn moment(t: f64, human: Option<HumanState>) -> Moment {
        Moment {
            t: SessionTime(t),
            human,
            ..Moment::default()
        }
    }

    #[test]
    fn the_human_appears_and_leaves_once_each_dated_by_the_model() {
        let mut detector = EventDetector::new(EventsConfig::default()).expect("detector");
        let head = TablePoint::new(0.0, 0.6, 0.35);
        let state = |present, since| HumanState {
            present,
            head,
            side: TableSide::Far,
            in_view: true,
            since: SessionTime(since),
            last_seen: SessionTime(1.5),
        };
        let mut drafts = Vec::new();
        drafts.extend(detector.observe(&mut moment(0.9, None), &[]));
        for t in [1.6, 1.7, 1.8] {
            drafts.extend(detector.observe(&mut moment(t, Some(state(true, 1.0))), &[]));
        }
        for t in [4.0, 4.1] {
            drafts.extend(detector.observe(&mut moment(t, Some(state(false, 2.5))), &[]));
        }
        let kinds: Vec<_> = drafts
            .iter()
            .map(|d| (d.kind, d.t.0, d.detected.0))
            .collect();
        assert_eq!(
            kinds,
            vec![
                (EventKind::HumanAppeared, 1.0, 1.6),
                (EventKind::HumanLeft, 2.5, 4.0)
            ]
        );
        assert!(drafts.iter().all(|d| d.subject.kind == ThingKind::Human
            && d.subject.id == "human"
            && d.subject.position == [0.0, 0.6, 0.35]));
    }
}
