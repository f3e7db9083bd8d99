//! seen_by_one_eye: a notice that an object region has been seen by one eye only for
//! `appear_frames` frames, so a behaviour module may turn the head (seed 7). One notice
//! per sighting: it must be gone for `confirm_frames` before it can notify again.

use super::latch::{Confirm, Latch};
use super::{Drafts, EventsConfig};
use crate::frame::{CameraId, SessionTime};
use crate::geometry::Rig;
use crate::head::HeadPose;
use crate::memory::event::{EventKind, Evidence, ThingKind, ThingRef};
use crate::situation::moment::ColourName;
use crate::units::TablePoint;
use crate::vision::percept::MonoSighting;
use std::collections::BTreeMap;

/// What the detector needs of a region one eye sees and the other does not: the
/// situation model hands these over with each moment.
#[derive(Clone, Debug, PartialEq)]
pub struct MonoObservation {
    /// The eye that sees it.
    pub camera: CameraId,
    /// That eye's 2-D track id: the region's identity from frame to frame.
    pub track: u32,
    /// Its colour name, when the model could name it.
    pub colour: Option<ColourName>,
    /// Where it is believed to be: without a second eye there is no depth, so this is
    /// the eye's ray through the region centre met with the table surface.
    pub position: TablePoint,
    /// Capture time of the first frame that eye saw the region (before the objecter
    /// confirmed it): what the notice is dated to.
    pub first_seen: SessionTime,
    /// The head pose that would bring it into both eyes, when the head's mount is known.
    pub turn_head_to: Option<HeadPose>,
}

impl MonoObservation {
    /// Builds the observation of an object region; `None` for a hand region or when the
    /// ray through its centre does not meet the table in front of the eye.
    pub fn from_sighting(
        sighting: &MonoSighting,
        rig: &Rig,
        colour: Option<ColourName>,
    ) -> Option<Self> {
        if sighting.is_hand {
            return None;
        }
        let (origin, dir) = rig.pixel_ray(sighting.camera, sighting.centre);
        if dir.z >= -f64::EPSILON {
            return None;
        }
        let along = -origin.z / dir.z;
        Some(Self {
            camera: sighting.camera,
            track: sighting.track,
            colour,
            position: TablePoint::new(origin.x + along * dir.x, origin.y + along * dir.y, 0.0),
            first_seen: sighting.first_seen,
            turn_head_to: None,
        })
    }

    /// The same, with the head pose that would bring it into both eyes.
    pub fn with_turn_head_to(self, pose: Option<HeadPose>) -> Self {
        Self {
            turn_head_to: pose,
            ..self
        }
    }

    /// How a notice names it: `mono-<camera>-<track>`, since it is not (yet) an
    /// object of the 3-D model.
    pub fn thing_ref(&self) -> ThingRef {
        ThingRef {
            id: format!("mono-{}-{}", self.camera, self.track),
            kind: ThingKind::Object,
            color: self.colour.map(|c| c.as_str().to_string()),
            size: None,
            shape: None,
            position: [self.position.x, self.position.y, self.position.z],
        }
    }
}

/// What a sighting's first frame recorded: how to name it, and when that eye first saw it.
type Notice = (ThingRef, SessionTime, Option<HeadPose>);

/// The seen-by-one-eye detector.
#[derive(Debug, Default)]
pub struct MonoDetector {
    sightings: BTreeMap<(CameraId, u32), Latch<Option<Notice>>>,
}

impl MonoDetector {
    /// Feeds the one-eye sightings of one stereo pair.
    pub(crate) fn observe(
        &mut self,
        now: SessionTime,
        observations: &[MonoObservation],
        cfg: &EventsConfig,
        drafts: &mut Drafts,
    ) {
        for obs in observations {
            self.sightings.entry((obs.camera, obs.track)).or_default();
        }
        for (&(camera, track), latch) in &mut self.sightings {
            let current = observations
                .iter()
                .find(|o| o.camera == camera && o.track == track);
            let flip = latch.update(
                now,
                current.is_some(),
                current.is_none(),
                Confirm::Frames(cfg.appear_frames),
                Confirm::Frames(cfg.confirm_frames),
                || current.map(|o| (o.thing_ref(), o.first_seen, o.turn_head_to)),
            );
            // Only the switch on is a notice; an "on" run always recorded its sighting.
            let Some((run_first, Some((subject, first_seen, turn_head_to)))) =
                flip.filter(|f| f.active).map(|f| (f.first, f.payload))
            else {
                continue;
            };
            let first = if first_seen.0 < run_first.0 {
                first_seen
            } else {
                run_first
            };
            let evidence = Evidence {
                camera: Some(camera.to_string()),
                turn_head_to,
                ..Evidence::default()
            };
            drafts.push(
                EventKind::SeenByOneEye,
                first,
                subject,
                None,
                evidence,
                Vec::new(),
            );
        }
        self.sightings
            .retain(|_, l| l.is_active() || l.is_pending());
    }
}
