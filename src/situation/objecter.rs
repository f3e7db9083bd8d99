//! The objecter (seed 2, figure 2): 2-D region permanence for one camera and one class
//! (hands or objects). It gives the segmenter's regions track ids that stay the same
//! from frame to frame, so the stereo matcher and the situation model can follow a
//! thing, and it hides flicker: a region must be seen for a few frames before its
//! track is reported, and a reported track survives a few frames unseen.
//!
//! Matching: regions to tracks by the gated optimal assignment ([`crate::assignment`])
//! on a cost of position (against the track's predicted centre), size and colour, each
//! term gated.

use crate::assignment::assign;
use crate::frame::SessionTime;
use crate::situation::attributes::delta_e;
use crate::situation::config::ObjecterConfig;
use crate::situation::track::{TRACKING_GATE, TrackLife};
use crate::units::PixelPoint;
use crate::vision::region::Region;
use crate::vision::segmenter::Segmentation;

/// Share of an object region's blocks next to the hand's blocks from which it is the
/// hand's fringe: the strip of blended skin-and-cloth pixels along the hand's outline
/// that the object colours claim. A held object touches the fingers along one side
/// only, so most of its blocks are away from them.
const FRINGE_NEAR_SHARE: f64 = 0.8;
/// A fringe is a sliver of the hand it borders: at most this share of that hand
/// region's area. A thing both colour classes claim whole (an orange ball the skin
/// colours also take) is as large as its hand region and stays an object.
const FRINGE_MAX_AREA_SHARE: f64 = 0.25;

/// Share of the blocks around a skin region that one object region holds from which
/// the skin region is that object's highlight: the specular spot on a glossy ball under
/// a bright lamp is a pale, skin-like patch enclosed by the ball's own colour. A hand
/// reaches in from outside: around its outline lies the cloth, and the arm it joins.
const HIGHLIGHT_RING_SHARE: f64 = 0.75;

/// Bad input to the objecter.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ObjecterError {
    /// Frames must come in capture order.
    #[error("frame at {now} s is older than the previous one at {previous} s")]
    TimeWentBack { previous: f64, now: f64 },
    /// A region whose numbers cannot be tracked.
    #[error("region {label}: {problem}")]
    BadRegion { label: u32, problem: &'static str },
}

/// One reported (confirmed) track.
#[derive(Clone, Debug, PartialEq)]
pub struct Track2D {
    /// Stable id, unique for this objecter (the percepts' `left_track`/`right_track`).
    pub id: u32,
    /// The region last matched to the track. When `seen_now` it is this frame's region
    /// and its `label` indexes this frame's segmentation (for the hand endpoint); when
    /// not, it is an older frame's and its label means nothing now.
    pub region: Region,
    /// Whether a region was matched to the track in this frame.
    pub seen_now: bool,
    /// Frames in a row without a match (0 when `seen_now`).
    pub frames_unseen: u32,
    /// Where the track's centre is expected in this frame (the region's centre when
    /// seen, extrapolated by the track's velocity when not).
    pub predicted_centre: PixelPoint,
    /// Smoothed image velocity of the centre, pixels a second (x, y).
    pub velocity_px_s: (f64, f64),
    /// Capture time of the first frame the track's region was seen, before the
    /// confirmation frames: what an event about the thing is dated to.
    pub first_seen: SessionTime,
}

#[derive(Clone, Debug)]
struct Track {
    id: u32,
    region: Region,
    life: TrackLife,
    first_seen: SessionTime,
    last_seen: SessionTime,
    velocity_px_s: (f64, f64),
}

impl Track {
    fn predicted_centre(&self, now: SessionTime) -> PixelPoint {
        let dt = now.0 - self.last_seen.0;
        let c = self.region.ellipse.centre;
        PixelPoint::new(
            c.x + self.velocity_px_s.0 * dt,
            c.y + self.velocity_px_s.1 * dt,
        )
    }
}

/// 2-D region permanence for one camera and one class.
#[derive(Clone, Debug)]
pub struct Objecter {
    config: ObjecterConfig,
    tracks: Vec<Track>,
    next_id: u32,
    last_time: Option<SessionTime>,
}

impl Objecter {
    /// An objecter with no tracks. The config should have passed
    /// [`ObjecterConfig::validate`].
    pub fn new(config: ObjecterConfig) -> Self {
        Self {
            config,
            tracks: Vec::new(),
            next_id: 1,
            last_time: None,
        }
    }

    /// Takes one frame's regions (captured at `t`) and returns the confirmed tracks,
    /// sorted by id: those seen now and those held while unseen.
    pub fn update(
        &mut self,
        t: SessionTime,
        regions: &[Region],
    ) -> Result<Vec<Track2D>, ObjecterError> {
        if let Some(previous) = self.last_time
            && (t.0 < previous.0 || !t.0.is_finite())
        {
            return Err(ObjecterError::TimeWentBack {
                previous: previous.0,
                now: t.0,
            });
        }
        for region in regions {
            check_region(region)?;
        }
        self.last_time = Some(t);
        let rules = self.config.hysteresis();
        let predicted: Vec<PixelPoint> = self
            .tracks
            .iter()
            .map(|tr| tr.predicted_centre(t))
            .collect();
        let assignment = assign(
            regions.len(),
            self.tracks.len(),
            |r, c| self.cost(&regions[r], &self.tracks[c], predicted[c]),
            &TRACKING_GATE,
        );
        for &(r, c, _) in &assignment.pairs {
            let smoothing = self.config.velocity_smoothing;
            let track = &mut self.tracks[c];
            let dt = t.0 - track.last_seen.0;
            if dt > 0.0 {
                let (old, new) = (track.region.ellipse.centre, regions[r].ellipse.centre);
                let step = ((new.x - old.x) / dt, (new.y - old.y) / dt);
                track.velocity_px_s = (
                    track.velocity_px_s.0 + smoothing * (step.0 - track.velocity_px_s.0),
                    track.velocity_px_s.1 + smoothing * (step.1 - track.velocity_px_s.1),
                );
            }
            track.region = regions[r].clone();
            track.last_seen = t;
            track.life.hit(rules);
        }
        for &c in &assignment.unpaired_columns {
            self.tracks[c].life.miss();
        }
        self.tracks.retain(|track| !track.life.is_expired(rules));
        for region in assignment.unpaired_rows.iter().map(|&r| &regions[r]) {
            let id = self.next_id;
            self.next_id = self.next_id.wrapping_add(1).max(1);
            self.tracks.push(Track {
                id,
                region: region.clone(),
                life: TrackLife::born(rules),
                first_seen: t,
                last_seen: t,
                velocity_px_s: (0.0, 0.0),
            });
        }

        let mut out: Vec<Track2D> = self
            .tracks
            .iter()
            .filter(|track| track.life.is_confirmed())
            .map(|track| Track2D {
                id: track.id,
                region: track.region.clone(),
                seen_now: track.life.misses() == 0,
                frames_unseen: track.life.misses(),
                predicted_centre: track.predicted_centre(t),
                velocity_px_s: track.velocity_px_s,
                first_seen: track.first_seen,
            })
            .collect();
        out.sort_by_key(|track| track.id);
        Ok(out)
    }

    /// Normalised matching cost (1.0 at the gate) or `None` outside a gate.
    fn cost(&self, region: &Region, track: &Track, predicted: PixelPoint) -> Option<f64> {
        let c = &self.config;
        let size_px = (track.region.area_px as f64).sqrt();
        // A track unseen for a while may have drifted from its prediction: widen its gate.
        let widening = 1.0 + track.life.misses() as f64;
        let gate_px = (c.gate_sizes * size_px).max(c.min_gate_px) * widening;
        let centre = region.ellipse.centre;
        let distance = ((centre.x - predicted.x).powi(2) + (centre.y - predicted.y).powi(2)).sqrt();
        let area_ratio = (region.area_px as f64 / track.region.area_px as f64)
            .ln()
            .abs();
        let colour = delta_e(region.mean_colour, track.region.mean_colour);
        let terms = [
            (distance / gate_px, c.position_weight),
            (area_ratio / c.max_area_ratio.ln(), c.size_weight),
            (colour / c.max_colour_delta_e, c.colour_weight),
        ];
        if terms.iter().any(|(term, _)| term.is_nan() || *term > 1.0) {
            return None;
        }
        let total_weight: f64 = terms.iter().map(|(_, w)| w).sum();
        Some(terms.iter().map(|(term, w)| term * w).sum::<f64>() / total_weight)
    }
}

/// Whether two segmentations share one block grid, so that their labels can be
/// compared block by block.
fn same_grid(a: &Segmentation, b: &Segmentation) -> bool {
    a.block == b.block
        && a.grid_width == b.grid_width
        && a.grid_height == b.grid_height
        && a.labels.len() == b.labels.len()
}

/// The hand regions of a frame without the objects' highlights: skin regions that touch
/// no image border, are no larger than an object region, and are enclosed by it (at
/// least [`HIGHLIGHT_RING_SHARE`] of the blocks around them are that object's). Tracked,
/// such a patch is a hand that appears on the object, rests there for the whole episode
/// and touches it. Two segmentations on different block grids cannot be compared: then
/// every hand region is kept.
pub fn without_object_highlights(hands: &Segmentation, objects: &Segmentation) -> Vec<Region> {
    if !same_grid(hands, objects) || objects.regions.is_empty() || hands.regions.is_empty() {
        return hands.regions.clone();
    }
    let (w, h) = (hands.grid_width as usize, hands.grid_height as usize);
    let count = hands.regions.len();
    let mut at_border = vec![false; count];
    // Per hand region: the blocks around it, and of those, how many each object holds.
    let mut ring = vec![0u32; count];
    let mut ring_objects: Vec<Vec<(u16, u32)>> = vec![Vec::new(); count];
    let hand_index = |label: u16| usize::from(label).checked_sub(1).filter(|&k| k < count);
    let mut bordered = Vec::with_capacity(8);
    for by in 0..h {
        for bx in 0..w {
            let label = hands.labels[by * w + bx];
            if let Some(k) = hand_index(label) {
                if bx == 0 || by == 0 || bx + 1 == w || by + 1 == h {
                    at_border[k] = true;
                }
                continue;
            }
            bordered.clear();
            for ny in by.saturating_sub(1)..(by + 2).min(h) {
                for nx in bx.saturating_sub(1)..(bx + 2).min(w) {
                    if let Some(k) = hand_index(hands.labels[ny * w + nx])
                        && !bordered.contains(&k)
                    {
                        bordered.push(k);
                    }
                }
            }
            let object = objects.labels[by * w + bx];
            for &k in &bordered {
                ring[k] += 1;
                if object == 0 {
                    continue;
                }
                match ring_objects[k].iter_mut().find(|(o, _)| *o == object) {
                    Some((_, n)) => *n += 1,
                    None => ring_objects[k].push((object, 1)),
                }
            }
        }
    }
    hands
        .regions
        .iter()
        .enumerate()
        .filter(|&(k, region)| {
            let enclosing = ring_objects[k]
                .iter()
                .max_by_key(|(_, n)| *n)
                .and_then(|&(o, n)| objects.region(o).map(|o| (o, n)));
            let highlight = !at_border[k]
                && enclosing.is_some_and(|(object, n)| {
                    f64::from(n) >= HIGHLIGHT_RING_SHARE * f64::from(ring[k])
                        && region.area_px <= object.area_px
                });
            !highlight
        })
        .map(|(_, region)| region.clone())
        .collect()
}

/// The object regions of a frame without the hand's fringes: regions lying along a
/// hand region's outline (at least [`FRINGE_NEAR_SHARE`] of their blocks within one
/// block of the hand's) and small beside it (at most [`FRINGE_MAX_AREA_SHARE`] of its
/// area). Those are no object: tracked, they become things that appear with the
/// hand, move with it, and are touched and picked up in place of what the hand holds.
/// Two segmentations on different block grids cannot be compared: then every object
/// region is kept.
pub fn without_hand_fringes(objects: &Segmentation, hands: &Segmentation) -> Vec<Region> {
    if !same_grid(objects, hands) || hands.regions.is_empty() {
        return objects.regions.clone();
    }
    let (w, h) = (objects.grid_width as usize, objects.grid_height as usize);
    // Per object region: its blocks, its blocks within one block of a hand block, and
    // the largest hand region it borders.
    let mut blocks = vec![0u32; objects.regions.len()];
    let mut near = vec![0u32; objects.regions.len()];
    let mut bordered_hand_area = vec![0u32; objects.regions.len()];
    for by in 0..h {
        for bx in 0..w {
            let label = usize::from(objects.labels[by * w + bx]);
            let Some(k) = label.checked_sub(1).filter(|&k| k < blocks.len()) else {
                continue;
            };
            blocks[k] += 1;
            let mut near_hand = false;
            for ny in by.saturating_sub(1)..(by + 2).min(h) {
                for nx in bx.saturating_sub(1)..(bx + 2).min(w) {
                    if let Some(hand) = hands.region(hands.labels[ny * w + nx]) {
                        near_hand = true;
                        bordered_hand_area[k] = bordered_hand_area[k].max(hand.area_px);
                    }
                }
            }
            if near_hand {
                near[k] += 1;
            }
        }
    }
    objects
        .regions
        .iter()
        .enumerate()
        .filter(|&(k, region)| {
            let fringe = blocks[k] > 0
                && f64::from(near[k]) >= FRINGE_NEAR_SHARE * f64::from(blocks[k])
                && f64::from(region.area_px)
                    <= FRINGE_MAX_AREA_SHARE * f64::from(bordered_hand_area[k]);
            !fringe
        })
        .map(|(_, region)| region.clone())
        .collect()
}

fn check_region(region: &Region) -> Result<(), ObjecterError> {
    let bad = |problem| ObjecterError::BadRegion {
        label: region.label,
        problem,
    };
    if region.area_px == 0 {
        return Err(bad("has no area"));
    }
    let e = &region.ellipse;
    if !(e.centre.x.is_finite() && e.centre.y.is_finite()) {
        return Err(bad("centre is not a finite number"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::Rgb8;
    use crate::vision::endpoint::drawing::{HandShape, segment};
    use crate::vision::region::{Ellipse, PixelBox};

    fn region(x: f64, y: f64, area: u32, colour: Rgb8) -> Region {
        let side = (area as f64).sqrt();
        Region {
            label: 1,
            area_px: area,
            bbox: PixelBox {
                x: (x - side / 2.0).max(0.0) as u32,
                y: (y - side / 2.0).max(0.0) as u32,
                width: side as u32,
                height: side as u32,
            },
            ellipse: Ellipse {
                centre: PixelPoint::new(x, y),
                major: side,
                minor: side,
                angle: 0.0,
            },
            mean_colour: colour,
        }
    }

    const RED: Rgb8 = Rgb8::new(0xc8, 0x22, 0x1e);
    const GREEN: Rgb8 = Rgb8::new(0x2e, 0x9e, 0x4a);
    const FRAME_S: f64 = 1.0 / 15.0;

    fn at(frame: u32) -> SessionTime {
        SessionTime(frame as f64 * FRAME_S)
    }

    fn objecter() -> Objecter {
        Objecter::new(ObjecterConfig::default())
    }

    #[test]
    fn a_track_is_reported_after_confirm_frames_and_keeps_its_id_under_jitter() {
        let mut o = objecter();
        let jitter = [0.0, 2.0, -1.5, 3.0, -2.5, 1.0, 0.5, -3.0];
        let mut ids = Vec::new();
        for (frame, dx) in jitter.iter().enumerate() {
            let tracks = o
                .update(
                    at(frame as u32),
                    &[region(300.0 + dx, 200.0 - dx, 900, RED)],
                )
                .unwrap();
            if frame < 2 {
                assert!(tracks.is_empty(), "frame {frame}: not confirmed yet");
            } else {
                assert_eq!(tracks.len(), 1);
                assert!(tracks[0].seen_now);
                ids.push(tracks[0].id);
            }
        }
        assert!(ids.windows(2).all(|w| w[0] == w[1]), "{ids:?}");
    }

    #[test]
    fn flicker_neither_appears_nor_disappears() {
        let mut o = objecter();
        // A spurious green region shows for two frames only: never reported.
        for frame in 0..6 {
            let mut regions = vec![region(300.0, 200.0, 900, RED)];
            if frame == 3 || frame == 4 {
                regions.push(region(500.0, 100.0, 400, GREEN));
            }
            let tracks = o.update(at(frame), &regions).unwrap();
            assert!(tracks.len() <= 1, "frame {frame}: {tracks:?}");
        }
        // The red one drops out for hold_frames (4) frames: still reported, same id.
        let id = o.update(at(6), &[region(300.0, 200.0, 900, RED)]).unwrap()[0].id;
        for frame in 7..11 {
            let tracks = o.update(at(frame), &[]).unwrap();
            assert_eq!(tracks.len(), 1, "frame {frame}");
            assert!(!tracks[0].seen_now);
            assert_eq!(tracks[0].frames_unseen, frame - 6);
        }
        let back = o.update(at(11), &[region(301.0, 200.0, 900, RED)]).unwrap();
        assert_eq!(back[0].id, id);
        assert!(back[0].seen_now);
        // Gone for longer than the hold: dropped.
        for frame in 12..16 {
            assert_eq!(o.update(at(frame), &[]).unwrap().len(), 1);
        }
        assert!(o.update(at(16), &[]).unwrap().is_empty());
    }

    #[test]
    fn moving_regions_keep_ids_and_crossing_colours_do_not_swap() {
        let mut o = objecter();
        let mut first_ids = None;
        for frame in 0..20 {
            // Red moves right 12 px a frame, green moves left; they pass 10 px apart
            // vertically around frame 10.
            let dx = 12.0 * frame as f64;
            let regions = [
                region(200.0 + dx, 200.0, 900, RED),
                region(440.0 - dx, 210.0, 900, GREEN),
            ];
            let tracks = o.update(at(frame), &regions).unwrap();
            if frame >= 2 {
                let red = tracks.iter().find(|t| t.region.mean_colour == RED).unwrap();
                let green = tracks
                    .iter()
                    .find(|t| t.region.mean_colour == GREEN)
                    .unwrap();
                match first_ids {
                    None => first_ids = Some((red.id, green.id)),
                    Some(ids) => assert_eq!(ids, (red.id, green.id), "frame {frame}"),
                }
            }
        }
        let last = o.update(at(20), &[region(460.0, 200.0, 900, RED)]).unwrap();
        let red = last.iter().find(|t| t.seen_now).unwrap();
        assert!(red.velocity_px_s.0 > 150.0, "{:?}", red.velocity_px_s);
    }

    #[test]
    fn a_region_far_away_or_of_another_colour_is_a_new_track() {
        let mut o = objecter();
        for frame in 0..3 {
            o.update(at(frame), &[region(100.0, 100.0, 900, RED)])
                .unwrap();
        }
        let tracks = o
            .update(at(3), &[region(100.0, 100.0, 900, GREEN)])
            .unwrap();
        // The red track is held (unseen); the green region is a new, unconfirmed one.
        assert_eq!(tracks.len(), 1);
        assert!(!tracks[0].seen_now);
        let tracks = o.update(at(4), &[region(400.0, 100.0, 900, RED)]).unwrap();
        assert!(tracks.iter().all(|t| !t.seen_now));
    }

    /// A hand reaching down the image, its fingertip at (300, 250).
    fn reaching_hand() -> HandShape {
        HandShape {
            tip: PixelPoint::new(300.0, 250.0),
            direction: (0.0, 1.0),
            arm_length: 150.0,
        }
    }

    #[test]
    fn the_hand_s_fringe_is_no_object_but_what_it_holds_and_a_look_alike_are() {
        let hand = reaching_hand();
        let on_hand = |x: f64, y: f64| hand.contains(x, y);
        // The fringe: a strip a block wide along the hand's left edge.
        let along_edge = |x: f64, y: f64| !hand.contains(x, y) && hand.contains(x + 5.0, y);
        // A ball held at the fingertip: it borders the finger on one side only.
        let held = |x: f64, y: f64| (x - 300.0).hypot(y - 261.0) <= 14.0 && !hand.contains(x, y);
        // A ball the skin colours claim as well: the hand region is the ball itself.
        let ball = |x: f64, y: f64| (x - 550.0).hypot(y - 120.0) <= 15.0;
        let hands = segment(&[&on_hand, &ball]);
        let objects = segment(&[&along_edge, &held, &ball]);
        let fringe = objects.regions[0].clone();
        assert!(fringe.area_px > 200, "the strip is drawn: {fringe:?}");
        let kept = without_hand_fringes(&objects, &hands);
        let kept_centres: Vec<PixelPoint> = kept.iter().map(|r| r.ellipse.centre).collect();
        assert_eq!(
            kept_centres,
            vec![
                objects.regions[1].ellipse.centre,
                objects.regions[2].ellipse.centre
            ],
            "the fringe at {:?} goes, the held and the look-alike ball stay",
            fringe.ellipse.centre
        );
        // With no hand in the frame, nothing is taken away.
        let no_hands = segment(&[]);
        assert_eq!(without_hand_fringes(&objects, &no_hands).len(), 3);
    }

    #[test]
    fn an_objects_highlight_is_no_hand_but_a_hand_on_it_and_a_look_alike_are() {
        let hand = reaching_hand();
        let on_hand = |x: f64, y: f64| hand.contains(x, y);
        // A ball under the fingertip, and a glossy one with a pale spot on its top.
        let touched = |x: f64, y: f64| (x - 300.0).hypot(y - 275.0) <= 25.0;
        let spot = |x: f64, y: f64| (x - 495.0).hypot(y - 295.0) <= 9.0;
        let glossy = |x: f64, y: f64| (x - 500.0).hypot(y - 300.0) <= 30.0;
        // A ball the skin colours claim whole: the cloth is around it, not an object.
        let look_alike = |x: f64, y: f64| (x - 150.0).hypot(y - 380.0) <= 15.0;
        let hands = segment(&[&on_hand, &spot, &look_alike]);
        let objects = segment(&[&touched, &glossy, &look_alike]);
        assert_eq!(hands.regions.len(), 3);
        let kept = without_object_highlights(&hands, &objects);
        let kept_centres: Vec<PixelPoint> = kept.iter().map(|r| r.ellipse.centre).collect();
        let spot_centre = hands.regions[1].ellipse.centre;
        assert_eq!(
            kept_centres,
            vec![
                hands.regions[0].ellipse.centre,
                hands.regions[2].ellipse.centre
            ],
            "the spot at {spot_centre:?} goes, the hand and the look-alike stay",
        );
        // With no object in the frame, nothing is taken away.
        let no_objects = segment(&[]);
        assert_eq!(without_object_highlights(&hands, &no_objects).len(), 3);
    }

    #[test]
    fn bad_input_is_refused_with_its_values() {
        let mut o = objecter();
        o.update(SessionTime(2.0), &[]).unwrap();
        assert_eq!(
            o.update(SessionTime(1.0), &[]).unwrap_err().to_string(),
            "frame at 1 s is older than the previous one at 2 s"
        );
        let mut bad = region(100.0, 100.0, 900, RED);
        bad.ellipse.centre.x = f64::NAN;
        assert!(matches!(
            o.update(SessionTime(3.0), &[bad]),
            Err(ObjecterError::BadRegion { .. })
        ));
        let empty = region(100.0, 100.0, 0, RED);
        assert!(o.update(SessionTime(3.0), &[empty]).is_err());
    }
}
