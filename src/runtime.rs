//! From a validated [`Config`] to a running pipeline: loads the colour models, opens
//! the store, builds the camera sources, the matcher and the situation model. One
//! builder serves `ripley serve` (live) and `ripley simulate` (lossless), so both run
//! the same actors and code paths; [`source_factory`] is the one place cameras are
//! opened (`ripley record` too).

use crate::calibration::{CalibrationError, configured_rig};
use crate::camera::clock::SessionClock;
use crate::camera::config::{CameraConfig, SourceKind, check_recorded_rig};
use crate::camera::mcap::reader::TopicChoice;
use crate::camera::replay::{Replay, ReplayOptions};
use crate::camera::synthetic::SyntheticCamera;
use crate::camera::{CameraError, CameraSource};
use crate::config::Config;
use crate::frame::CameraId;
use crate::geometry::{Rig, RigConfig, RigError};
use crate::head::HeadFeed;
use crate::memory::store::{Store, StoreConfig, StoreError};
use crate::pipeline::assemble::{
    EyesParts, EyesPipeline, FlowMode, PerceptSink, Pipeline, PipelineParts,
};
use crate::pipeline::camera_actor::SourceFactory;
use crate::pipeline::pairing::PairTolerance;
use crate::pipeline::stage_shell::StageError;
use crate::shipped::{ModelsLocation, SearchPlaces, ShippedError, locate_models, locate_scenario};
use crate::situation::model::SituationModel;
use crate::vision::colour_model::ColourClass;
use crate::vision::model_bank::ModelBank;
use crate::vision::stereo::{StereoError, StereoMatcher};
use chrono::{DateTime, Utc};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use thiserror::Error;

/// Why a run cannot start.
#[derive(Debug, Error)]
pub enum RuntimeError {
    /// The colour models or the scenario cannot be had.
    #[error(transparent)]
    Shipped(#[from] ShippedError),
    /// The cameras cannot be opened.
    #[error("cameras: {0}")]
    Camera(#[from] CameraError),
    /// The rig description is unusable.
    #[error("rig: {0}")]
    Rig(#[from] RigError),
    /// `rig.calibration` names a file that cannot be read or describes no usable rig.
    #[error("rig.calibration: {0}")]
    Calibration(#[from] CalibrationError),
    /// The stereo matcher's settings are unusable.
    #[error("stereo: {0}")]
    Stereo(#[from] StereoError),
    /// The store cannot be opened, read or flushed.
    #[error("store: {0}")]
    Store(#[from] StoreError),
    /// A store path that names no file (`ripley simulate --db /`).
    #[error("store: {} is not a file path", .0.display())]
    StoreFile(PathBuf),
    /// The actors did not start.
    #[error("pipeline: {0}")]
    Pipeline(#[from] StageError),
    /// A stage kept failing and its supervisor gave up on it.
    #[error("pipeline: stage {stage} kept failing and was given up on")]
    GaveUp { stage: String },
}

/// Where the colour models of `config` are: `models.dir`, else the search of
/// [`crate::shipped`] from this process's working directory and executable.
pub fn locate_config_models(config: &Config) -> Result<ModelsLocation, RuntimeError> {
    Ok(locate_models(
        config.models.dir.as_deref(),
        &SearchPlaces::of_this_process(),
    )?)
}

/// Loads the models of both cameras and classes from `location`.
pub fn load_models(location: &ModelsLocation) -> Result<Arc<ModelBank>, RuntimeError> {
    let bank = ModelBank::new();
    for camera in CameraId::BOTH {
        for class in ColourClass::ALL {
            bank.swap(
                camera,
                class,
                location.load(camera, class)?.decision_table(),
            );
        }
    }
    Ok(bank)
}

/// The one place cameras are opened, for every command: a factory that opens a
/// camera's source, again after a failure. Live synthetic sources run on the session
/// clock; lossless ones deliver frame after frame as fast as asked. A replay is one
/// reader for both eyes, so an eye opened again rejoins the other on the same pair.
/// Real cameras come wrapped in [`crate::camera::retry::Retrying`]: a missing or
/// unplugged device is retried with back-off when frames are asked for, not here.
pub fn source_factory(
    config: &Config,
    flow: FlowMode,
    clock: SessionClock,
) -> Result<SourceFactory, RuntimeError> {
    let head = Arc::new(HeadFeed::from_config(pipeline_rig(config)?, &config.head));
    source_factory_with_head(config, flow, clock, head)
}

/// The rig the pipeline ranges with: `[rig]`'s ideal one, or the one its
/// `calibration` file describes (see [`configured_rig`]).
pub fn pipeline_rig(config: &Config) -> Result<Rig, RuntimeError> {
    let rig = configured_rig(&config.rig)?;
    tracing::info!(rig = %rig.origin(), "stereo rig");
    Ok(rig)
}

/// [`source_factory`] whose synthetic world turns its head about `head`'s neck and
/// writes its scripted poses (`[[head]]`) into `head`, as a motor controller would.
/// The world is rendered through `[rig]`'s ideal rig with the scenario's `[lens]`:
/// the physical truth, which a calibration file only estimates.
pub fn source_factory_with_head(
    config: &Config,
    flow: FlowMode,
    clock: SessionClock,
    head: Arc<HeadFeed>,
) -> Result<SourceFactory, RuntimeError> {
    let cameras = &config.cameras;
    cameras.validate(&config.rig).map_err(CameraError::from)?;
    match cameras.source {
        SourceKind::Synthetic => {
            let settings = cameras.synthetic.clone();
            let location = locate_scenario(
                settings.scenario.as_deref(),
                &SearchPlaces::of_this_process(),
            );
            let scenario = Arc::new(location.load()?);
            let rig = scenario.world_rig(&Rig::from_config(&config.rig)?);
            tracing::info!(scenario = %location, "synthetic cameras");
            Ok(Arc::new(move |camera| {
                let source = SyntheticCamera::new(
                    Arc::clone(&scenario),
                    rig.clone(),
                    settings.clone(),
                    camera,
                )
                .looping(settings.looping)
                .with_head(Arc::clone(&head));
                let source = match flow {
                    FlowMode::Live => source.on_clock(&clock),
                    FlowMode::Lossless => source,
                };
                Ok(Box::new(source) as Box<dyn CameraSource>)
            }))
        }
        SourceKind::V4l => v4l_factory(cameras, &config.rig, clock),
        SourceKind::Replay => {
            let settings = &cameras.replay;
            let options = ReplayOptions {
                speed: settings.speed,
                pair_tolerance: PairTolerance::from_millis(settings.pair_tolerance_ms),
            };
            let recording = settings.mcap.as_ref().unwrap_or(&settings.dir);
            let replay = match &settings.mcap {
                Some(file) => Replay::open_mcap(
                    file,
                    options,
                    &TopicChoice {
                        left: settings.left_topic.clone(),
                        right: settings.right_topic.clone(),
                    },
                    (config.rig.width, config.rig.height),
                ),
                None => Replay::open(&settings.dir, options),
            }
            .map_err(|e| CameraError::Unavailable {
                camera: CameraId::Left,
                source_name: recording.display().to_string(),
                reason: e.to_string(),
            })?;
            if let Some(recorded) = replay.recorded_rig() {
                let key = match settings.mcap {
                    Some(_) => "cameras.replay.mcap",
                    None => "cameras.replay.dir",
                };
                check_recorded_rig(key, recording, recorded, &config.rig)
                    .map_err(CameraError::from)?;
            }
            Ok(Arc::new(move |camera| {
                Ok(Box::new(replay.source(camera)) as Box<dyn CameraSource>)
            }))
        }
    }
}

#[cfg(feature = "v4l")]
fn v4l_factory(
    cameras: &CameraConfig,
    rig: &RigConfig,
    clock: SessionClock,
) -> Result<SourceFactory, RuntimeError> {
    use crate::camera::config::control_settings;
    use crate::camera::retry::Retrying;
    use crate::camera::v4l::{V4lCamera, V4lOptions};
    let (cameras, rig) = (cameras.clone(), rig.clone());
    Ok(Arc::new(move |camera| {
        let device = cameras.v4l.device(camera);
        let (width, height) = device.size(&rig);
        let controls_key = format!("cameras.v4l.{camera}.controls");
        let options = V4lOptions {
            device: device.device.clone(),
            width,
            height,
            fps: device.fps,
            format: device.format,
            buffers: cameras.v4l.buffers,
            frame_timeout: Duration::from_millis(cameras.v4l.frame_timeout_ms),
            controls: control_settings(&controls_key, &device.controls)?,
            controls_key,
        };
        Ok(Box::new(Retrying::new(
            camera,
            device.device.display().to_string(),
            cameras.retry.clone(),
            move || V4lCamera::open(camera, &options, &clock),
        )) as Box<dyn CameraSource>)
    }))
}

#[cfg(not(feature = "v4l"))]
fn v4l_factory(
    _cameras: &CameraConfig,
    _rig: &RigConfig,
    _clock: SessionClock,
) -> Result<SourceFactory, RuntimeError> {
    Err(CameraError::Unsupported {
        camera: CameraId::Left,
        reason: crate::camera::config::V4L_FEATURE_MISSING.to_owned(),
    }
    .into())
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
    start_with_models(config, options, &locate_config_models(config)?).await
}

/// [`start`] with the colour models from `models` (`ripley serve` keeps the location
/// to save trained models there).
pub async fn start_with_models(
    config: &Config,
    options: RunOptions,
    models: &ModelsLocation,
) -> Result<Pipeline, RuntimeError> {
    let rig = pipeline_rig(config)?;
    let head = Arc::new(HeadFeed::from_config(rig.clone(), &config.head));
    let open_source = source_factory_with_head(
        config,
        options.flow,
        SessionClock::start_now(),
        Arc::clone(&head),
    )?;
    launch(config, options, open_source, models, rig, head).await
}

/// [`start`] with the frames coming from `open_source` instead of the configured
/// cameras (the pipeline bench feeds frames rendered beforehand from memory); every
/// other part is built from `config` exactly as for `serve` and `simulate`.
pub async fn start_with_source(
    config: &Config,
    options: RunOptions,
    open_source: SourceFactory,
) -> Result<Pipeline, RuntimeError> {
    let rig = pipeline_rig(config)?;
    let head = Arc::new(HeadFeed::from_config(rig.clone(), &config.head));
    launch(
        config,
        options,
        open_source,
        &locate_config_models(config)?,
        rig,
        head,
    )
    .await
}

/// The eyes' stages' parts for `config`.
fn eyes_parts(
    config: &Config,
    flow: FlowMode,
    open_source: SourceFactory,
    models: &ModelsLocation,
    rig: Rig,
    head: Arc<HeadFeed>,
) -> Result<EyesParts, RuntimeError> {
    tracing::info!(models = %models, "colour models");
    Ok(EyesParts {
        head,
        open_source,
        flow,
        models: load_models(models)?,
        segmenter: config.segmenter.clone(),
        objecter: config.situation.objecter.clone(),
        endpoint: config.endpoint.clone(),
        matcher: StereoMatcher::new(rig, config.stereo.clone())?,
        pair_tolerance: PairTolerance::from_millis(config.pipeline.pair_tolerance_ms),
        faces: config.faces.clone(),
    })
}

async fn launch(
    config: &Config,
    options: RunOptions,
    open_source: SourceFactory,
    models: &ModelsLocation,
    rig: Rig,
    head: Arc<HeadFeed>,
) -> Result<Pipeline, RuntimeError> {
    let eyes = eyes_parts(
        config,
        options.flow,
        open_source,
        models,
        rig.clone(),
        Arc::clone(&head),
    )?;
    launch_memory(config, options, Some(eyes), rig, head).await
}

/// The memory's stages for `config`, and `eyes` when they run in this pipeline.
async fn launch_memory(
    config: &Config,
    options: RunOptions,
    eyes: Option<EyesParts>,
    rig: Rig,
    head: Arc<HeadFeed>,
) -> Result<Pipeline, RuntimeError> {
    // The store is opened last: it writes the session row, so a start refused for
    // anything else leaves the file as it was.
    let store_config = options.store.unwrap_or_else(|| config.storage.clone());
    let store = Store::open(store_config, options.session_start)?;
    // A store file with earlier sessions: ids go on after theirs and the objects the
    // last run saw keep their ids when they are seen again.
    let past = store.past_session()?;
    let mut situation =
        SituationModel::new(rig.clone(), config.situation.clone()).with_human(config.human.clone());
    situation.resume(&past);
    // A memory without eyes segments nothing: its bank stays empty.
    let models = eyes
        .as_ref()
        .map_or_else(ModelBank::new, |e| Arc::clone(&e.models));
    let parts = PipelineParts {
        rig,
        eyes,
        head,
        flow: options.flow,
        models,
        situation: Arc::new(Mutex::new(situation)),
        events: config.events.clone(),
        shape: config.shape.clone(),
        store: Arc::new(Mutex::new(store)),
        flush_every: Duration::from_millis(config.storage.flush_interval_ms),
        restart: config.supervision.clone(),
        session_start: options.session_start,
    };
    Pipeline::start(parts).await.map_err(RuntimeError::from)
}

/// The memory of a split pipeline (`--role memory`): situation model, memory and
/// store; the stereo percepts go in through [`Pipeline::percepts_inlet`].
pub async fn start_memory(config: &Config, options: RunOptions) -> Result<Pipeline, RuntimeError> {
    let rig = pipeline_rig(config)?;
    let head = Arc::new(HeadFeed::from_config(rig.clone(), &config.head));
    launch_memory(config, options, None, rig, head).await
}

/// The eyes of a split pipeline (`--role eyes`), live, with the colour models from
/// `models`: each pair's percepts go to `sink`.
pub async fn start_eyes(
    config: &Config,
    models: &ModelsLocation,
    session_start: DateTime<Utc>,
    sink: Arc<dyn PerceptSink>,
) -> Result<EyesPipeline, RuntimeError> {
    let rig = pipeline_rig(config)?;
    let head = Arc::new(HeadFeed::from_config(rig.clone(), &config.head));
    let open_source = source_factory_with_head(
        config,
        FlowMode::Live,
        SessionClock::start_now(),
        Arc::clone(&head),
    )?;
    let eyes = eyes_parts(config, FlowMode::Live, open_source, models, rig, head)?;
    EyesPipeline::start(eyes, config.supervision.clone(), session_start, sink)
        .await
        .map_err(RuntimeError::from)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::record::{RecordOptions, Recorder};
    use crate::frame::{Frame, SessionTime};

    fn config(text: &str) -> Config {
        Config::parse(std::path::Path::new("ripley.toml"), text, Vec::new()).unwrap()
    }

    fn open(config: &Config) -> Result<SourceFactory, RuntimeError> {
        source_factory(config, FlowMode::Lossless, SessionClock::start_now())
    }

    #[test]
    fn replay_opens_through_the_factory_and_checks_the_size() {
        let dir = tempfile::tempdir().unwrap();
        let rig = RigConfig {
            width: 16,
            height: 16,
            ..RigConfig::default()
        };
        let mut recorder = Recorder::create(
            dir.path(),
            &rig,
            ["l".into(), "r".into()],
            serde_json::Value::Null,
            RecordOptions::default(),
        )
        .unwrap();
        for camera in CameraId::BOTH {
            recorder
                .write(&Frame::new(camera, 0, SessionTime(0.0), 16, 16, vec![9; 768]).unwrap())
                .unwrap();
        }
        recorder.finish(0).unwrap();
        let replay = format!(
            "[cameras]\nsource = \"replay\"\n[cameras.replay]\ndir = {:?}\nspeed = \"fast\"\n",
            dir.path().display().to_string()
        );
        let small = config(&format!("{replay}[rig]\nwidth = 16\nheight = 16\n"));
        let factory = open(&small).unwrap();
        let (mut left, mut right) = (
            factory(CameraId::Left).unwrap(),
            factory(CameraId::Right).unwrap(),
        );
        assert_eq!(left.next_frame().unwrap().map(|f| f.pixels()[0]), Some(9));
        assert_eq!(
            right.next_frame().unwrap().map(|f| f.camera),
            Some(CameraId::Right)
        );
        assert!(left.next_frame().unwrap().is_none());
        let error = open(&config(&replay)).err().unwrap().to_string();
        assert!(error.contains("cameras.replay.dir:"), "{error}");
        assert!(
            error.contains("recorded at 16x16, the rig is 720x480"),
            "{error}"
        );
    }

    #[test]
    fn a_missing_recording_fails_at_start_naming_the_folder() {
        let error = open(&config(
            "[cameras]\nsource = \"replay\"\n[cameras.replay]\ndir = \"/nonexistent/ripley-rec\"\n",
        ))
        .err()
        .unwrap()
        .to_string();
        assert!(error.contains("/nonexistent/ripley-rec"), "{error}");
    }

    #[test]
    fn the_synthetic_factory_plays_the_demo_on_both_eyes() {
        let factory = open(&Config::default()).unwrap();
        for camera in CameraId::BOTH {
            let mut source = factory(camera).unwrap();
            assert!(source.describe().contains("demo"), "{}", source.describe());
            let frame = source.next_frame().unwrap().unwrap();
            assert_eq!((frame.camera, frame.seq, frame.width), (camera, 0, 720));
        }
    }

    #[cfg(not(feature = "v4l"))]
    #[test]
    fn v4l_without_the_feature_says_how_to_build_it() {
        let error = open(&config("[cameras]\nsource = \"v4l\"\n"))
            .err()
            .unwrap();
        assert!(
            error
                .to_string()
                .contains(crate::camera::config::V4L_FEATURE_MISSING),
            "{error}"
        );
    }

    #[cfg(feature = "v4l")]
    #[test]
    fn v4l_with_a_missing_device_fails_when_read_not_at_open() {
        let factory = open(&config(
            "[cameras]\nsource = \"v4l\"\n[cameras.retry]\ninitial_ms = 1\nmax_ms = 1\ngive_up_after = 2\n[cameras.v4l.left]\ndevice = \"/dev/video-ripley-missing-l\"\n[cameras.v4l.right]\ndevice = \"/dev/video-ripley-missing-r\"",
        ))
        .unwrap();
        let error = factory(CameraId::Left).unwrap().next_frame().unwrap_err();
        assert!(matches!(error, CameraError::Unavailable { .. }), "{error}");
        assert!(
            error.to_string().contains("/dev/video-ripley-missing-l"),
            "{error}"
        );
    }
}
