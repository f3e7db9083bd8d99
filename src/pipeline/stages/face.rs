//! The face stage: faces looked for in both eyes off the hot path, at `faces.rate_hz`
//! of capture time, matched across the eyes and ranged into the human's head; the
//! sightings go into the situation model (`SituationModel::observe_faces`).
//!
//! The cameras hand this stage every frame, beside the segmenters. The stage keeps only
//! the frames that are due (one pair per period), and gives each due pair to its own
//! worker thread ([`off_path`](crate::pipeline::off_path), at a lower priority than the
//! hot path), where the detector lives (it costs tens of milliseconds a frame and
//! `rustface`'s detector cannot move between threads). Frames that are not due are
//! dropped at once. While the worker is busy a live run skips due pairs; a lossless run
//! cannot meet a busy worker: the pair it works on holds both eyes' credits, so no
//! camera delivers before it is done, and the same frames are looked at in every run.

use crate::frame::{CameraId, Frame};
use crate::head::HeadFeed;
use crate::head::mount::HeadPose;
use crate::pipeline::flow::Tagged;
use crate::pipeline::off_path::{Handed, OffPathWorker};
use crate::pipeline::stage_shell::{Stage, StageError};
use crate::pipeline::stats::StageStats;
use crate::situation::human::FaceSighting;
use crate::situation::model::SituationModel;
use crate::vision::face::{FaceBox, FaceConfig, FaceDetector, PixelRect, locate_head, pair_faces};
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// The stage's name, as in figures and logs: the intake (the actor).
pub const FACES: &str = "faces";
/// The worker's figures: one record per pair looked at (both eyes' detection).
pub const FACE_DETECTOR: &str = "face-detector";

/// Where the worker's sightings go: into the situation model in one process, onto the
/// link on the eyes of a split pipeline. Called on the worker's thread.
pub trait FaceSink: Send + Sync {
    /// One pair looked at; `pose` is the head's pose its faces were ranged with (the
    /// memory of a split pipeline rebuilds the sighting's rig from it).
    fn sighted(&self, sighting: &FaceSighting, pose: HeadPose);
}

impl FaceSink for Mutex<SituationModel> {
    fn sighted(&self, sighting: &FaceSighting, _pose: HeadPose) {
        self.lock()
            .unwrap_or_else(|p| p.into_inner())
            .observe_faces(sighting);
    }
}

/// A due stereo pair on its way to the worker.
struct DuePair {
    left: Tagged<Frame>,
    right: Tagged<Frame>,
}

/// Picks the due pairs and hands them to the worker.
pub struct FaceStage {
    period_s: f64,
    max_skew_s: f64,
    next_due: f64,
    waiting: [Option<Tagged<Frame>>; 2],
    /// The detector's thread (a lossless run waits for it rather than skip a due pair).
    worker: OffPathWorker<DuePair>,
    stats: Arc<StageStats>,
}

impl FaceStage {
    /// A face stage whose worker hands its sightings to `sink`, ranging with the rig of each
    /// pair's head pose from `head`; the worker's figures go to `worker_stats`. A
    /// `lossless` stage waits for a busy worker instead of skipping the pair.
    pub fn new(
        config: FaceConfig,
        lossless: bool,
        head: Arc<HeadFeed>,
        sink: Arc<dyn FaceSink>,
        stats: Arc<StageStats>,
        worker_stats: Arc<StageStats>,
    ) -> Result<Self, StageError> {
        config.validate().map_err(|e| StageError::new(FACES, e))?;
        let worker = FaceWorker {
            config: config.clone(),
            head,
            sink,
            stats: worker_stats,
            last_face: None,
        };
        let worker = OffPathWorker::spawn(FACE_DETECTOR, lossless, move |pairs| worker.run(pairs))
            .map_err(|e| StageError::new(FACES, e))?;
        Ok(Self {
            period_s: config.period_s(),
            max_skew_s: config.max_pair_skew_s,
            next_due: f64::NEG_INFINITY,
            waiting: [None, None],
            worker,
            stats,
        })
    }

    fn eye_index(eye: CameraId) -> usize {
        usize::from(eye == CameraId::Right)
    }
}

impl Stage for FaceStage {
    type Input = Frame;

    fn process(&mut self, _index: usize, input: Tagged<Frame>) -> Result<(), StageError> {
        let t = input.value.captured_at.0;
        if t < self.next_due {
            return Ok(());
        }
        let eye = Self::eye_index(input.value.camera);
        self.waiting[eye] = Some(input);
        let [Some(left), Some(right)] = &self.waiting else {
            return Ok(());
        };
        let (tl, tr) = (left.value.captured_at.0, right.value.captured_at.0);
        if (tl - tr).abs() > self.max_skew_s {
            // Not one pair: the older frame will find no partner.
            self.waiting[usize::from(tl > tr)] = None;
            return Ok(());
        }
        let (Some(left), Some(right)) = (self.waiting[0].take(), self.waiting[1].take()) else {
            return Ok(());
        };
        match self.worker.hand(DuePair { left, right }) {
            Ok(Handed::Taken) => self.next_due = tl.max(tr) + self.period_s,
            Ok(Handed::Skipped) => self.stats.add_dropped(1),
            Err(e) => return Err(StageError::new(FACES, e)),
        }
        Ok(())
    }

    /// An eye's stream ended: a frame waiting for a partner from it never gets one, and
    /// must give its credit back.
    fn signalled(&mut self) -> Result<(), StageError> {
        self.waiting = [None, None];
        Ok(())
    }
}

/// The thread the detector lives on.
struct FaceWorker {
    config: FaceConfig,
    head: Arc<HeadFeed>,
    sink: Arc<dyn FaceSink>,
    stats: Arc<StageStats>,
    /// The left eye's best face of the last pair: where the next search looks first.
    last_face: Option<FaceBox>,
}

impl FaceWorker {
    fn run(mut self, pairs: Receiver<DuePair>) {
        let mut detector = match FaceDetector::new(self.config.clone()) {
            Ok(d) => d,
            Err(e) => {
                // The settings were checked by the stage: only a damaged build gets here.
                tracing::error!(error = %e, "face detector unavailable; faces are not looked for");
                return;
            }
        };
        // Ends when the stage (the sender) is dropped: stopped or restarted.
        while let Ok(pair) = pairs.recv() {
            let started = Instant::now();
            let (sighting, pose) = self.look(&mut detector, &pair);
            self.stats.record(started.elapsed());
            tracing::debug!(
                t = sighting.t.0,
                left = sighting.left.len(),
                right = sighting.right.len(),
                head = ?sighting.head,
                "faces looked for"
            );
            self.sink.sighted(&sighting, pose);
            // Dropping the pair here gives the cameras' credits back.
            drop(pair);
        }
    }

    fn look(&mut self, detector: &mut FaceDetector, pair: &DuePair) -> (FaceSighting, HeadPose) {
        let t = pair.left.value.captured_at;
        let left = self.faces_in(detector, &pair.left.value);
        // The right eye sees the same head in the same rows, further left: it is looked
        // at only there, and not at all when the left eye saw no face.
        let right = match left.first() {
            Some(best) => {
                let frame = &pair.right.value;
                let margin = self.config.max_row_difference_px;
                let band = PixelRect {
                    x: 0,
                    y: (best.y - margin).max(0.0) as u32,
                    width: (best.x + best.width * self.config.max_size_ratio)
                        .ceil()
                        .max(0.0) as u32,
                    height: (best.height * self.config.max_size_ratio + 2.0 * margin).ceil() as u32,
                };
                detector.detect_in(frame, band)
            }
            None => Vec::new(),
        };
        let (at, rig) = self.head.frame_pose(t);
        // The best-scoring left face that pairs (left faces come best first).
        let head = pair_faces(&left, &right, &self.config)
            .into_iter()
            .min_by_key(|&(l, _)| l)
            .and_then(|(l, r)| locate_head(&rig, &left[l], &right[r]).ok());
        let sighting = FaceSighting {
            t,
            left,
            right,
            head,
            rig,
        };
        (sighting, at.pose)
    }

    /// The left eye's faces: inside the region around its last face first, the whole
    /// frame when there was none or nothing is found there.
    fn faces_in(&mut self, detector: &mut FaceDetector, frame: &Frame) -> Vec<FaceBox> {
        let around_last = self
            .last_face
            .map(|last| detector.detect_around(frame, &last));
        let faces = match around_last {
            Some(faces) if !faces.is_empty() => faces,
            _ => detector.detect(frame),
        };
        self.last_face = faces.first().copied();
        faces
    }
}
