//! From a validated [`Config`] to a running pipeline: loads the colour models, opens
//! the store, builds the camera sources, the matcher and the situation model. One
//! builder serves `ripley serve` (live) and `ripley simulate` (lossless), so both run
//! the same actors and code paths.

use crate::camera::clock::SessionClock;
use crate::camera::config::{SourceKind, open_stereo};
use crate::camera::synthetic::{Scenario, SyntheticCamera};
use crate::camera::{CameraError, CameraSource};
use crate::config::Config;
use crate::frame::CameraId;
use crate::geometry::Rig;
use crate::memory::store::{Store, StoreConfig};
use crate::pipeline::assemble::{FlowMode, Pipeline, PipelineParts};
use crate::pipeline::camera_actor::SourceFactory;
use crate::pipeline::stages::ModelBank;
use crate::situation::model::SituationModel;
use crate::vision::colour_model::{ColourClass, ColourModel, model_file_name};
use crate::vision::stereo::StereoMatcher;
use chrono::{DateTime, Utc};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum RuntimeError {
    #[error(
        "colour model {path}: {message} (train one with scripts/train-default-models.sh or `ripley train`)"
    )]
    Model { path: PathBuf, message: String },
    #[error("scenario: {0}")]
    Scenario(String),
    #[error("rig: {0}")]
    Rig(String),
    #[error("stereo: {0}")]
    Stereo(String),
    #[error("store: {0}")]
    Store(String),
    #[error("pipeline: {0}")]
    Pipeline(String),
}

/// Loads `<dir>/<camera>-<class>.rcm` for both cameras and classes.
pub fn load_models(dir: &Path) -> Result<Arc<ModelBank>, RuntimeError> {
    let bank = ModelBank::new();
    for camera in CameraId::BOTH {
        for class in [ColourClass::Hand, ColourClass::Objects] {
            let path = dir.join(model_file_name(camera, class));
            let model = ColourModel::load(&path).map_err(|e| RuntimeError::Model {
                path: path.clone(),
                message: e.to_string(),
            })?;
            bank.swap(camera, class, model.decision_table());
        }
    }
    Ok(bank)
}

/// Opens a camera's source (again, after a failure). Live synthetic sources run on
/// the session clock; lossless ones deliver frame after frame as fast as asked.
pub fn source_factory(
    config: &Config,
    flow: FlowMode,
    clock: SessionClock,
) -> Result<SourceFactory, RuntimeError> {
    let rig = Rig::from_config(&config.rig).map_err(|e| RuntimeError::Rig(e.to_string()))?;
    match config.cameras.source {
        SourceKind::Synthetic => {
            let settings = &config.cameras.synthetic;
            let scenario = Arc::new(
                Scenario::load(&settings.scenario)
                    .map_err(|e| RuntimeError::Scenario(e.to_string()))?,
            );
            let (synthetic, looping) = (config.synthetic.clone(), settings.looping);
            Ok(Arc::new(move |camera| {
                let source = SyntheticCamera::new(
                    Arc::clone(&scenario),
                    rig.clone(),
                    synthetic.clone(),
                    camera,
                )
                .looping(looping);
                let source = match flow {
                    FlowMode::Live => source.on_clock(&clock),
                    FlowMode::Lossless => source,
                };
                Ok(Box::new(source) as Box<dyn CameraSource>)
            }))
        }
        SourceKind::V4l | SourceKind::Replay => {
            let (cameras, rig_config) = (config.cameras.clone(), config.rig.clone());
            Ok(Arc::new(
                move |camera| -> Result<Box<dyn CameraSource>, CameraError> {
                    // Each eye reopens on its own; the other eye's half is dropped unopened
                    // (V4L sources open lazily).
                    let (left, right) = open_stereo(&cameras, &rig_config, &clock)?;
                    Ok(match camera {
                        CameraId::Left => left,
                        CameraId::Right => right,
                    })
                },
            ))
        }
    }
}

/// What a run needs besides the config.
pub struct RunOptions {
    pub flow: FlowMode,
    /// The store file; the config's data directory and file name when `None`.
    pub store: Option<StoreConfig>,
    /// Wall-clock time of session time 0.
    pub session_start: DateTime<Utc>,
}

/// Builds and starts the pipeline for `config`.
pub async fn start(config: &Config, options: RunOptions) -> Result<Pipeline, RuntimeError> {
    let open_source = source_factory(config, options.flow, SessionClock::start_now())?;
    start_with_source(config, options, open_source).await
}

/// [`start`] with the frames coming from `open_source` instead of the configured
/// cameras (the pipeline bench feeds frames rendered beforehand from memory); every
/// other part is built from `config` exactly as for `serve` and `simulate`.
pub async fn start_with_source(
    config: &Config,
    options: RunOptions,
    open_source: SourceFactory,
) -> Result<Pipeline, RuntimeError> {
    let rig = Rig::from_config(&config.rig).map_err(|e| RuntimeError::Rig(e.to_string()))?;
    let models = load_models(&config.models.dir)?;
    let matcher = StereoMatcher::new(rig.clone(), config.stereo.clone())
        .map_err(|e| RuntimeError::Stereo(e.to_string()))?;
    // The store is opened last: it writes the session row, so a start refused for
    // anything else leaves the file as it was.
    let store_config = options.store.unwrap_or_else(|| config.storage.clone());
    let store = Store::open(store_config, options.session_start)
        .map_err(|e| RuntimeError::Store(e.to_string()))?;
    // A store file with earlier sessions: ids go on after theirs and the objects the
    // last run saw keep their ids when they are seen again.
    let past = store
        .past_session()
        .map_err(|e| RuntimeError::Store(e.to_string()))?;
    let mut situation = SituationModel::new(rig.clone(), config.situation.clone());
    situation.resume(&past);
    let parts = PipelineParts {
        rig: rig.clone(),
        open_source,
        flow: options.flow,
        models,
        segmenter: config.segmenter.clone(),
        objecter: config.situation.objecter.clone(),
        endpoint: config.endpoint.clone(),
        matcher,
        pair_tolerance: Duration::from_secs_f64(config.pipeline.pair_tolerance_ms / 1000.0),
        situation: Arc::new(Mutex::new(situation)),
        events: config.events.clone(),
        store: Arc::new(Mutex::new(store)),
        flush_every: Duration::from_millis(config.storage.flush_interval_ms),
        restart: config.supervision.clone(),
        session_start: options.session_start,
    };
    Pipeline::start(parts)
        .await
        .map_err(|e| RuntimeError::Pipeline(e.to_string()))
}
