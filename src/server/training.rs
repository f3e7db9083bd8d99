//! The training desk behind `/v1/training` (seed 7, online training): one
//! [`TrainingSamples`] per camera and class, fed from the live frames, retrained on
//! request, saved into the models directory when asked and swapped into the running
//! segmenters through the [`ModelControl`] without a restart.
//!
//! The algorithm is [`crate::vision::training`]; this holds the session state (behind
//! one mutex: a sample costs a couple of milliseconds, a retrain is computed on a copy
//! outside it) and does the file work (loading the model in use to merge with, saving
//! the retrained one with its ROC beside it, as `ripley train` does).

use crate::frame::{CameraId, Frame};
use crate::server::pipeline_port::{ControlError, ModelControl};
use crate::vision::colour_model::{
    ColourClass, ColourModel, DEFAULT_BINS, model_file_name, sidecar,
};
use crate::vision::roc_plot::{self, RocPlotError};
use crate::vision::training::{
    self, LabelCounts, RetrainOptions, Retrained, SampleArea, SampleLabel, TrainingError,
    TrainingSamples,
};
use chrono::{DateTime, Utc};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use thiserror::Error;

/// Why the desk could not do what was asked.
#[derive(Debug, Error)]
pub enum DeskError {
    /// Sampling or retraining refused the input.
    #[error(transparent)]
    Training(#[from] TrainingError),
    /// A merge was asked, but there is no model in use to merge with.
    #[error(
        "no {camera}-{class} model to merge with: {reason}; retrain from scratch (merge: false)"
    )]
    NoBase {
        /// The camera.
        camera: CameraId,
        /// The class name.
        class: &'static str,
        /// Why not (no models directory, or the file could not be read).
        reason: String,
    },
    /// Saving was asked, but the server knows no models directory.
    #[error("this server has no models directory to save into; retrain with save: false")]
    NoModelsDir,
    /// Writing the model or its ROC failed.
    #[error("saving the retrained model failed: {0}")]
    Save(String),
    /// Drawing the ROC failed.
    #[error(transparent)]
    Plot(#[from] RocPlotError),
    /// The pipeline refused the swap.
    #[error(transparent)]
    Control(#[from] ControlError),
}

/// What a retrain is asked to do.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RetrainRequest {
    /// Best TPR with FPR at most this; best F1 when `None`.
    pub fpr_max: Option<f64>,
    /// Add the counts of the model in use (else from scratch).
    pub merge: bool,
    /// Write the model (and its ROC) into the models directory.
    pub save: bool,
}

/// Where a retrained model was written.
#[derive(Clone, Debug, PartialEq)]
pub struct SavedFiles {
    /// The model, `<dir>/<camera>-<class>.rcm`: the next start loads it.
    pub model: PathBuf,
    /// The sweep, one line a point.
    pub roc_csv: PathBuf,
    /// The ROC plot.
    pub roc_png: PathBuf,
}

/// The last retrain of a camera and class.
#[derive(Clone, Debug)]
pub struct LastRetrain {
    /// The model swapped in and its sweep.
    pub retrained: Retrained,
    /// The ROC plot as PNG.
    pub png: Vec<u8>,
    /// When it was swapped in.
    pub at: DateTime<Utc>,
    /// What was asked.
    pub request: RetrainRequest,
    /// Where it was saved, when it was.
    pub saved: Option<SavedFiles>,
}

/// A camera and class's samples and last retrain.
#[derive(Clone, Debug, Default)]
pub struct SlotStatus {
    /// Foreground counts.
    pub foreground: LabelCounts,
    /// Background counts.
    pub background: LabelCounts,
    /// The last retrain, if any.
    pub last: Option<Arc<LastRetrain>>,
}

struct Slot {
    samples: TrainingSamples,
    last: Option<Arc<LastRetrain>>,
}

impl Slot {
    fn status(&self) -> SlotStatus {
        SlotStatus {
            foreground: self.samples.counts(SampleLabel::Foreground),
            background: self.samples.counts(SampleLabel::Background),
            last: self.last.clone(),
        }
    }
}

/// The training sessions of a server, one a camera and class, made on first use.
pub struct TrainingDesk {
    /// Where the running models were loaded from (merge base) and are saved to.
    models_dir: Option<PathBuf>,
    slots: Mutex<HashMap<(CameraId, ColourClass), Slot>>,
}

impl TrainingDesk {
    /// A desk saving into (and merging with the files of) `models_dir`.
    pub fn new(models_dir: Option<PathBuf>) -> Self {
        Self {
            models_dir,
            slots: Mutex::new(HashMap::new()),
        }
    }

    /// The models directory, if the server has one.
    pub fn models_dir(&self) -> Option<&Path> {
        self.models_dir.as_deref()
    }

    fn with_slot<T>(
        &self,
        camera: CameraId,
        class: ColourClass,
        f: impl FnOnce(&mut Slot) -> T,
    ) -> Result<T, DeskError> {
        let mut slots = self.slots.lock().unwrap_or_else(|p| p.into_inner());
        let slot = match slots.entry((camera, class)) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => e.insert(Slot {
                samples: TrainingSamples::new(DEFAULT_BINS)?,
                last: None,
            }),
        };
        Ok(f(slot))
    }

    /// Samples `area` of `frame` under `label`; returns what the sample added and the
    /// counts after it.
    pub fn sample(
        &self,
        class: ColourClass,
        frame: &Frame,
        label: SampleLabel,
        area: SampleArea,
    ) -> Result<(LabelCounts, SlotStatus), DeskError> {
        self.with_slot(frame.camera, class, |slot| {
            let added = slot
                .samples
                .add(frame.width, frame.height, frame.pixels(), label, area)?;
            Ok((added, slot.status()))
        })?
    }

    /// The counts and last retrain.
    pub fn status(&self, camera: CameraId, class: ColourClass) -> Result<SlotStatus, DeskError> {
        self.with_slot(camera, class, |slot| slot.status())
    }

    /// Forgets the samples (the last retrain and its ROC stay).
    pub fn clear(&self, camera: CameraId, class: ColourClass) -> Result<SlotStatus, DeskError> {
        self.with_slot(camera, class, |slot| {
            slot.samples.clear();
            slot.status()
        })
    }

    /// The last ROC plot, if any retrain ran.
    pub fn roc_png(
        &self,
        camera: CameraId,
        class: ColourClass,
    ) -> Result<Option<Arc<LastRetrain>>, DeskError> {
        self.with_slot(camera, class, |slot| slot.last.clone())
    }

    /// Retrains from the samples, saves when asked, and swaps the model into the
    /// running segmenter through `control` (saved first: a failed save changes nothing).
    pub fn retrain(
        &self,
        camera: CameraId,
        class: ColourClass,
        request: &RetrainRequest,
        control: &dyn ModelControl,
    ) -> Result<Arc<LastRetrain>, DeskError> {
        let (samples, previous) = self.with_slot(camera, class, |slot| {
            (slot.samples.clone(), slot.last.clone())
        })?;
        let base = if request.merge {
            Some(match previous {
                // what this desk swapped in last is the model in use
                Some(last) => last.retrained.model.clone(),
                None => self.load_in_use(camera, class)?,
            })
        } else {
            None
        };
        let options = RetrainOptions {
            fpr_max: request.fpr_max,
            ..RetrainOptions::default()
        };
        let retrained = training::retrain(&samples, base.as_ref(), &options)?;
        let fg = samples.counts(SampleLabel::Foreground);
        let bg = samples.counts(SampleLabel::Background);
        let title = format!(
            "ROC of {camera}-{} (online): {} + {} samples, {} + {} px held out",
            class.as_str(),
            fg.samples,
            bg.samples,
            fg.held_out_pixels,
            bg.held_out_pixels
        );
        let png = roc_plot::png_bytes(&retrained.sweep, &title)?;
        let saved = if request.save {
            Some(self.save(camera, class, &retrained, &png)?)
        } else {
            None
        };
        control.swap(camera, class.as_str(), retrained.model.decision_table())?;
        let last = Arc::new(LastRetrain {
            retrained,
            png,
            at: Utc::now(),
            request: request.clone(),
            saved,
        });
        self.with_slot(camera, class, |slot| slot.last = Some(Arc::clone(&last)))?;
        Ok(last)
    }

    fn load_in_use(&self, camera: CameraId, class: ColourClass) -> Result<ColourModel, DeskError> {
        let no_base = |reason: String| DeskError::NoBase {
            camera,
            class: class.as_str(),
            reason,
        };
        let dir = self
            .models_dir
            .as_deref()
            .ok_or_else(|| no_base("this server has no models directory".into()))?;
        ColourModel::load(&dir.join(model_file_name(camera, class)))
            .map_err(|e| no_base(e.to_string()))
    }

    fn save(
        &self,
        camera: CameraId,
        class: ColourClass,
        retrained: &Retrained,
        png: &[u8],
    ) -> Result<SavedFiles, DeskError> {
        let dir = self.models_dir.as_deref().ok_or(DeskError::NoModelsDir)?;
        let model = dir.join(model_file_name(camera, class));
        let files = SavedFiles {
            roc_csv: sidecar(&model, ".roc.csv"),
            roc_png: sidecar(&model, ".roc.png"),
            model,
        };
        retrained
            .model
            .save(&files.model)
            .map_err(|e| DeskError::Save(e.to_string()))?;
        for (path, bytes) in [
            (&files.roc_csv, retrained.sweep.to_csv().into_bytes()),
            (&files.roc_png, png.to_vec()),
        ] {
            std::fs::write(path, bytes)
                .map_err(|e| DeskError::Save(format!("writing {}: {e}", path.display())))?;
        }
        Ok(files)
    }
}
