//! What the eyes publish for one stereo pair (`ripley/<robot>/percepts`): the stereo
//! percepts, the objects' silhouettes as run-length masks (the memory's hull stage
//! carves them: it needs the situation model's objects, which live there), and the face
//! sightings the eyes' face stage made since the pair before (it needs the frames'
//! pixels, which stay with the cameras).
//!
//! In one process none of this is made: silhouettes stay handles on the segmenters'
//! results and sightings go straight into the situation model.

use super::clock::Mapping;
use super::outage::MemoryGap;
use crate::frame::SessionTime;
use crate::geometry::Rig;
use crate::head::HeadPose;
use crate::situation::human::FaceSighting;
use crate::situation::shape::silhouette::{
    MaskRuns, MaskRunsError, Silhouette, SilhouetteMask, SilhouettePair,
};
use crate::units::TablePoint;
use crate::vision::face::FaceBox;
use crate::vision::percept::StereoPercepts;
use serde::{Deserialize, Serialize};

/// One pair's message body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EyesPair {
    /// The stereo matcher's output (its rig is not sent: the memory rebuilds it from
    /// the head's pose with the same `[rig]` and `[head]`).
    pub percepts: StereoPercepts,
    /// For each object percept, in order, its left and right silhouettes (`None`: the
    /// percept had none).
    #[serde(default)]
    pub silhouettes: Vec<Option<[MaskRuns; 2]>>,
    /// Face sightings since the previous pair, oldest first.
    #[serde(default)]
    pub faces: Vec<FaceLook>,
    /// The memory's last absence as the eyes saw it (schema 1.1): a restarted memory
    /// learns of its own gap from here.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory_gap: Option<MemoryGap>,
}

/// One face sighting as it crosses the link.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaceLook {
    /// The looked-at pair's capture time, the eyes' session seconds.
    pub t: SessionTime,
    /// The head's pose the faces were ranged with.
    pub pose: HeadPose,
    /// Faces in the left eye, best first.
    pub left: Vec<FaceBox>,
    /// Faces in the right eye, best first.
    pub right: Vec<FaceBox>,
    /// The ranged head, table frame.
    pub head: Option<TablePoint>,
}

impl FaceLook {
    /// `sighting`, ranged at `pose`.
    pub fn new(sighting: &FaceSighting, pose: HeadPose) -> Self {
        Self {
            t: sighting.t,
            pose,
            left: sighting.left.clone(),
            right: sighting.right.clone(),
            head: sighting.head,
        }
    }
}

/// A body whose silhouettes do not decode.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BodyError {
    /// More silhouette pairs than object percepts.
    #[error("{silhouettes} silhouette pairs for {objects} object percepts")]
    Count {
        /// Pairs sent.
        silhouettes: usize,
        /// Object percepts sent.
        objects: usize,
    },
    /// Runs that do not make a mask.
    #[error("object percept {index}: {source}")]
    Mask {
        /// The object percept's index.
        index: usize,
        /// What is wrong with its runs.
        source: MaskRunsError,
    },
}

impl EyesPair {
    /// The body for `percepts` (their silhouettes coded as masks), `faces` and the
    /// memory's last gap.
    pub fn new(
        percepts: StereoPercepts,
        faces: Vec<FaceLook>,
        memory_gap: Option<MemoryGap>,
    ) -> Self {
        let silhouettes = percepts
            .objects
            .iter()
            .map(|o| {
                let pair = o.silhouettes.as_ref()?;
                Some([pair.left.mask()?.runs(), pair.right.mask()?.runs()])
            })
            .collect();
        Self {
            percepts,
            silhouettes,
            faces,
            memory_gap,
        }
    }

    /// The percepts and sightings on the memory's clock (`mapping`), each with the rig
    /// of its pose (`rig_at`), the silhouettes back on their percepts.
    pub fn into_memory(
        self,
        mapping: &Mapping,
        rig_at: impl Fn(HeadPose) -> Rig,
    ) -> Result<(StereoPercepts, Vec<FaceSighting>), BodyError> {
        let mut percepts = self.percepts;
        if self.silhouettes.len() > percepts.objects.len() {
            return Err(BodyError::Count {
                silhouettes: self.silhouettes.len(),
                objects: percepts.objects.len(),
            });
        }
        for (index, (object, coded)) in percepts
            .objects
            .iter_mut()
            .zip(self.silhouettes)
            .enumerate()
        {
            let decode = |runs: &MaskRuns| {
                SilhouetteMask::from_runs(runs)
                    .map(Silhouette::from_mask)
                    .map_err(|source| BodyError::Mask { index, source })
            };
            object.silhouettes = match coded {
                Some([left, right]) => Some(SilhouettePair {
                    left: decode(&left)?,
                    right: decode(&right)?,
                }),
                None => None,
            };
        }
        mapping.percepts_to_memory(&mut percepts);
        percepts.rig = Some(rig_at(percepts.head.pose));
        let faces = self
            .faces
            .into_iter()
            .map(|look| FaceSighting {
                t: mapping.to_memory(look.t),
                rig: rig_at(look.pose),
                left: look.left,
                right: look.right,
                head: look.head,
            })
            .collect();
        Ok((percepts, faces))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::region::PixelBox;

    fn disc(x0: u32, y0: u32) -> SilhouetteMask {
        let bbox = PixelBox {
            x: x0,
            y: y0,
            width: 11,
            height: 11,
        };
        SilhouetteMask::from_fn(bbox, |x, y| {
            (f64::from(x) - f64::from(x0 + 5)).hypot(f64::from(y) - f64::from(y0 + 5)) <= 5.0
        })
    }

    fn object(silhouettes: Option<SilhouettePair>) -> crate::vision::percept::ObjectPercept {
        crate::vision::percept::ObjectPercept {
            left_track: 1,
            right_track: 1,
            position: crate::units::HeadPoint::new(0.0, 0.0, 0.7),
            radius: crate::units::Meters(0.03),
            middle: crate::vision::region::Ellipse {
                centre: crate::units::PixelPoint::new(95.0, 55.0),
                major: 10.0,
                minor: 10.0,
                angle: 0.0,
            },
            mean_colour: crate::units::Rgb8 { r: 200, g: 0, b: 0 },
            area_px: 80.0,
            bbox_fill: 0.78,
            match_cost: 0.1,
            first_seen: SessionTime(1.0),
            silhouettes,
        }
    }

    fn rest_rig() -> Rig {
        Rig::from_config(&crate::geometry::RigConfig::default()).unwrap()
    }

    fn mapping(shift_s: f64) -> Mapping {
        Mapping {
            eyes_session_start: "2026-05-01T10:00:00Z".parse().unwrap(),
            offset_s: 0.0,
            shift_s,
        }
    }

    #[test]
    fn silhouettes_and_faces_cross_the_link_whole() {
        let (left, right) = (disc(100, 50), disc(90, 50));
        let with = object(Some(SilhouettePair {
            left: Silhouette::from_mask(left.clone()),
            right: Silhouette::from_mask(right.clone()),
        }));
        let percepts = StereoPercepts {
            t: SessionTime(2.0),
            objects: vec![with, object(None)],
            ..StereoPercepts::default()
        };
        let look = FaceLook {
            t: SessionTime(1.5),
            pose: HeadPose {
                pan_deg: 10.0,
                tilt_deg: 5.0,
            },
            left: vec![],
            right: vec![],
            head: Some(TablePoint::new(0.0, 0.6, 0.3)),
        };
        let body = EyesPair::new(percepts, vec![look], None);
        assert!(body.silhouettes[0].is_some() && body.silhouettes[1].is_none());
        let bytes = serde_json::to_vec(&body).unwrap();
        let read: EyesPair = serde_json::from_slice(&bytes).unwrap();
        let rest = rest_rig();
        let (percepts, faces) = read
            .into_memory(&mapping(10.0), |pose| {
                // The pose tells the rig apart: the test sees which pose each got.
                let mut rig = rest.clone();
                rig.baseline = crate::units::Meters(pose.pan_deg);
                rig
            })
            .unwrap();
        assert_eq!(percepts.t, SessionTime(12.0));
        assert_eq!(percepts.objects[0].first_seen, SessionTime(11.0));
        let pair = percepts.objects[0].silhouettes.as_ref().unwrap();
        assert_eq!(
            (pair.left.mask(), pair.right.mask()),
            (Some(left), Some(right))
        );
        assert!(percepts.objects[1].silhouettes.is_none());
        assert_eq!(faces.len(), 1);
        assert_eq!(faces[0].t, SessionTime(11.5));
        assert_eq!(faces[0].rig.baseline.0, 10.0);
        assert_eq!(faces[0].head, Some(TablePoint::new(0.0, 0.6, 0.3)));
    }

    #[test]
    fn silhouettes_that_do_not_fit_are_refused() {
        let body = EyesPair {
            percepts: StereoPercepts::default(),
            silhouettes: vec![None],
            faces: vec![],
            memory_gap: None,
        };
        let error = body.into_memory(&mapping(0.0), |_| rest_rig()).unwrap_err();
        assert_eq!(
            error,
            BodyError::Count {
                silhouettes: 1,
                objects: 0
            }
        );
    }
}
