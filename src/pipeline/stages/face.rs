//! The face stage: faces looked for in both eyes off the hot path, at `faces.rate_hz`
//! of capture time, matched across the eyes and ranged into the human's head; the
//! sightings go into the situation model (`SituationModel::observe_faces`).
//!
//! The cameras hand this stage every frame, beside the segmenters. The stage keeps only
//! the frames that are due (one pair per period), and gives each due pair to its own
//! worker thread, where the detector lives (it costs tens of milliseconds a frame and
//! `rustface`'s detector cannot move between threads). Frames that are not due are
//! dropped at once. While the worker is busy a live run skips due pairs; a lossless run
//! cannot meet a busy worker: the pair it works on holds both eyes' credits, so no
//! camera delivers before it is done, and the same frames are looked at in every run.

use crate::frame::{CameraId, Frame};
use crate::head::HeadFeed;
use crate::pipeline::flow::Tagged;
use crate::pipeline::stage_shell::{Stage, StageError};
use crate::pipeline::stats::StageStats;
use crate::situation::human::FaceSighting;
use crate::situation::model::SituationModel;
use crate::vision::face::{FaceBox, FaceConfig, FaceDetector, PixelRect, locate_head, pair_faces};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// The stage's name, as in figures and logs: the intake (the actor).
pub const FACES: &str = "faces";
/// The worker's figures: one record per pair looked at (both eyes' detection).
pub const FACE_DETECTOR: &str = "face-detector";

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
    to_worker: SyncSender<DuePair>,
    /// Lossless runs wait for the worker rather than skip a due pair.
    lossless: bool,
    stats: Arc<StageStats>,
}

impl FaceStage {
    /// A face stage whose worker writes into `situation`, ranging with the rig of each
    /// pair's head pose from `head`; the worker's figures go to `worker_stats`. A
    /// `lossless` stage waits for a busy worker instead of skipping the pair.
    pub fn new(
        config: FaceConfig,
        lossless: bool,
        head: Arc<HeadFeed>,
        situation: Arc<Mutex<SituationModel>>,
        stats: Arc<StageStats>,
        worker_stats: Arc<StageStats>,
    ) -> Result<Self, StageError> {
        config.validate().map_err(|e| StageError::new(FACES, e))?;
        // One pair in hand, none queued: a due pair that finds the worker busy is
        // skipped (live), never left waiting with stale pixels.
        let (to_worker, from_stage) = sync_channel::<DuePair>(0);
        let worker = FaceWorker {
            config: config.clone(),
            head,
            situation,
            stats: worker_stats,
            last_face: None,
        };
        std::thread::Builder::new()
            .name("face-detector".into())
            .spawn(move || worker.run(from_stage))
            .map_err(|e| StageError::new(FACES, e))?;
        Ok(Self {
            period_s: config.period_s(),
            max_skew_s: config.max_pair_skew_s,
            next_due: f64::NEG_INFINITY,
            waiting: [None, None],
            to_worker,
            lossless,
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
        let pair = DuePair { left, right };
        let sent = if self.lossless {
            self.to_worker
                .send(pair)
                .map_err(|_| TrySendError::Disconnected(()))
        } else {
            self.to_worker.try_send(pair).map_err(|e| match e {
                TrySendError::Full(_) => TrySendError::Full(()),
                TrySendError::Disconnected(_) => TrySendError::Disconnected(()),
            })
        };
        match sent {
            Ok(()) => self.next_due = tl.max(tr) + self.period_s,
            Err(TrySendError::Full(())) => self.stats.add_dropped(1),
            Err(TrySendError::Disconnected(())) => {
                return Err(StageError::new(FACES, "the face worker stopped"));
            }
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
    situation: Arc<Mutex<SituationModel>>,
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
            match self.look(&mut detector, &pair) {
                Ok(sighting) => {
                    self.stats.record(started.elapsed());
                    tracing::debug!(
                        t = sighting.t.0,
                        left = sighting.left.len(),
                        right = sighting.right.len(),
                        head = ?sighting.head,
                        "faces looked for"
                    );
                    self.situation
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .observe_faces(&sighting);
                }
                Err(e) => {
                    self.stats.add_error();
                    tracing::warn!(error = %e, "face detection skipped a pair");
                }
            }
            // Dropping the pair here gives the cameras' credits back.
            drop(pair);
        }
    }

    fn look(
        &mut self,
        detector: &mut FaceDetector,
        pair: &DuePair,
    ) -> Result<FaceSighting, crate::vision::face::FaceError> {
        let t = pair.left.value.captured_at;
        let left = self.faces_in(detector, &pair.left.value)?;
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
                detector.detect_in(frame.width, frame.height, frame.pixels(), band)?
            }
            None => Vec::new(),
        };
        let (_, rig) = self.head.frame_pose(t);
        // The best-scoring left face that pairs (left faces come best first).
        let head = pair_faces(&left, &right, &self.config)
            .into_iter()
            .min_by_key(|&(l, _)| l)
            .and_then(|(l, r)| locate_head(&rig, &left[l], &right[r]).ok());
        Ok(FaceSighting {
            t,
            left,
            right,
            head,
            rig,
        })
    }

    /// The left eye's faces: inside the region around its last face first, the whole
    /// frame when there was none or nothing is found there.
    fn faces_in(
        &mut self,
        detector: &mut FaceDetector,
        frame: &Frame,
    ) -> Result<Vec<FaceBox>, crate::vision::face::FaceError> {
        let (w, h, rgb) = (frame.width, frame.height, frame.pixels());
        let mut faces = match self.last_face {
            Some(last) => detector.detect_in(w, h, rgb, last.grown(self.config.roi_scale, w, h))?,
            None => Vec::new(),
        };
        if faces.is_empty() {
            faces = detector.detect(w, h, rgb)?;
        }
        self.last_face = faces.first().copied();
        Ok(faces)
    }
}
