//! The whole configuration: one section per subsystem, each owned (with its defaults
//! and its checks) by the module it configures. `config/default.toml` documents every
//! key (generated from these types by `scripts/gen-default-config.py`).
//!
//! Loading is raw TOML + `RIPLEY__SECTION__KEY` environment overrides → typed
//! sections (unknown keys are errors, with file and line: [`crate::config_loader`])
//! → [`Config::validate`], which runs every section's own checks and names the key.
//! Relative paths in a config file are taken from the file's folder; from the
//! environment or the command line, from the working directory ([`Config::PATH_KEYS`]).

use crate::camera::config::{CameraConfig, SourceKind};
use crate::config_loader::{ConfigError, load_layered, parse_layered};
use crate::geometry::{Rig, RigConfig};
use crate::head::HeadConfig;
use crate::link::LinkConfig;
use crate::memory::detectors::EventsConfig;
use crate::memory::store::StoreConfig;
use crate::pipeline::flow::{Bytes, FrameMemory, SourceBuffers};
use crate::pipeline::supervisor::RestartPolicy;
use crate::server::ServerConfig;
use crate::situation::config::SituationConfig;
use crate::situation::human::HumanConfig;
use crate::situation::shape::ShapeConfig;
use crate::vision::endpoint::EndpointConfig;
use crate::vision::face::FaceConfig;
use crate::vision::segmenter::SegmenterConfig;
use crate::vision::stereo::StereoConfig;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `[models]`: where the colour models are.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelsConfig {
    /// Folder of `<camera>-<class>.rcm` files (left-hand.rcm, left-objects.rcm, …),
    /// relative to the config file's folder; trained by `ripley train`. Unset: the
    /// shipped models, searched as README "Configuration" says.
    pub dir: Option<PathBuf>,
}

/// `[pipeline]`: flow between stages.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// Each eye's frame is paired with the nearest in capture time of the other eye;
    /// one with no partner closer than this is dropped, milliseconds (0 to 1000).
    /// Unset or 0: derived, half the frame period the eyes deliver at plus 5 ms.
    pub pair_tolerance_ms: f64,
    /// The memory both eyes' frames in flight may take, MiB (64 to 1048576): every
    /// place a frame is held, the camera source's and the segmenter's buffers
    /// (`pipeline::flow::FrameMemory`). A rig size that cannot fit is refused at start.
    pub memory_budget_mb: u64,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            pair_tolerance_ms: 0.0,
            memory_budget_mb: 1024,
        }
    }
}

/// `pipeline.memory_budget_mb` bounds: below, not even a small camera's frames fit;
/// above, a mistyped figure (1 TiB).
const MEMORY_BUDGET_MB: std::ops::RangeInclusive<u64> = 64..=1_048_576;

/// Log output format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object a line (for log shippers).
    Json,
}

/// `[logging]`: what the service logs, and how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoggingConfig {
    /// `text` (human-readable lines) or `json` (one object a line).
    pub format: LogFormat,
    /// A `tracing` filter, e.g. `info` or `ripley=debug,info`; `RUST_LOG` wins when set.
    /// One that does not parse is refused.
    pub filter: String,
}

impl Default for LoggingConfig {
    fn default() -> Self {
        Self {
            format: LogFormat::Text,
            filter: "info".to_string(),
        }
    }
}

/// The whole configuration: one field per `[section]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// `[server]`: the HTTP API, stream and dashboard.
    pub server: ServerConfig,
    /// `[cameras]`: which source feeds the eyes (synthetic world, V4L, replay).
    pub cameras: CameraConfig,
    /// `[rig]`: the stereo head's geometry.
    pub rig: RigConfig,
    /// `[head]`: the head's neck and its pose stream (defaults: a fixed rig).
    pub head: HeadConfig,
    /// `[models]`: the colour models.
    pub models: ModelsConfig,
    /// `[segmenter]`: blocks and regions.
    pub segmenter: SegmenterConfig,
    /// `[endpoint]`: the hand tip.
    pub endpoint: EndpointConfig,
    /// `[stereo]`: matching regions across the eyes.
    pub stereo: StereoConfig,
    /// `[situation]`: the situation model.
    pub situation: SituationConfig,
    /// `[events]`: the event detectors.
    pub events: EventsConfig,
    /// `[faces]`: face detection beside the hot path (rate, sizes, search region).
    pub faces: FaceConfig,
    /// `[human]`: how faces make the human of the situation model.
    pub human: HumanConfig,
    /// `[shape]`: the objects' voxel models beside the hot path (voxels, refinement).
    pub shape: ShapeConfig,
    /// `[storage]`: the SQLite store.
    pub storage: StoreConfig,
    /// `[pipeline]`: flow between stages.
    pub pipeline: PipelineConfig,
    /// `[supervision]`: restarting failed stages.
    pub supervision: RestartPolicy,
    /// `[logging]`: log format and filter.
    pub logging: LoggingConfig,
    /// `[link]`: the process's role; eyes and memory as two processes over Zenoh.
    pub link: LinkConfig,
}

/// A second between the eyes' frames is no stereo pair at any frame rate.
const MAX_PAIR_TOLERANCE_MS: f64 = 1000.0;

/// Where a config came from, for messages.
const BUILT_IN: &str = "<built-in defaults>";

impl Config {
    /// The keys that hold file-system paths: relative values in a config file are
    /// taken from the file's folder.
    pub const PATH_KEYS: [&'static str; 8] = [
        "models.dir",
        "rig.calibration",
        "cameras.synthetic.scenario",
        "cameras.replay.dir",
        "cameras.replay.mcap",
        "cameras.v4l.left.device",
        "cameras.v4l.right.device",
        "storage.data_dir",
    ];

    /// Reads `path` (with environment overrides) and checks every section.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let config: Config = load_layered(path, &Self::PATH_KEYS)?;
        config.validate(path)?;
        Ok(config)
    }

    /// The built-in defaults with environment overrides, checked.
    pub fn defaults_with_env() -> Result<Config, ConfigError> {
        let path = Path::new(BUILT_IN);
        let config: Config = parse_layered(path, "", std::env::vars(), &Self::PATH_KEYS)?;
        config.validate(path)?;
        Ok(config)
    }

    /// Parses config text as if read from the file `path`, with the overrides in `env`,
    /// and checks it.
    pub fn parse(
        path: &Path,
        text: &str,
        env: impl IntoIterator<Item = (String, String)>,
    ) -> Result<Config, ConfigError> {
        let config: Config = parse_layered(path, text, env, &Self::PATH_KEYS)?;
        config.validate(path)?;
        Ok(config)
    }

    /// Every section's own checks; the error names the file and the key.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |message: String| ConfigError::InvalidNoLine {
            path: path.to_path_buf(),
            message,
        };
        self.server.validate().map_err(|e| bad(e.to_string()))?;
        Rig::from_config(&self.rig).map_err(|e| bad(e.to_string()))?;
        self.head.validate().map_err(|e| bad(e.to_string()))?;
        self.cameras
            .validate(&self.rig)
            .map_err(|e| bad(e.to_string()))?;
        crate::vision::segmenter::Segmenter::new(self.segmenter.clone())
            .map_err(|e| bad(format!("segmenter: {e}")))?;
        self.segmenter
            .cloth
            .validate()
            .map_err(|e| bad(e.to_string()))?;
        self.endpoint.validate().map_err(|e| bad(e.to_string()))?;
        self.stereo.validate().map_err(|e| bad(e.to_string()))?;
        self.situation.validate().map_err(|e| bad(e.to_string()))?;
        self.events.validate().map_err(|e| bad(e.to_string()))?;
        self.faces.validate().map_err(|e| bad(e.to_string()))?;
        self.human.validate().map_err(|e| bad(e.to_string()))?;
        self.shape.validate().map_err(|e| bad(e.to_string()))?;
        self.storage.validate().map_err(|e| bad(e.to_string()))?;
        self.link.validate().map_err(|e| bad(e.to_string()))?;
        let tolerance = self.pipeline.pair_tolerance_ms;
        if !(0.0..=MAX_PAIR_TOLERANCE_MS).contains(&tolerance) {
            return Err(bad(format!(
                "pipeline.pair_tolerance_ms = {tolerance}: must be 0 to {MAX_PAIR_TOLERANCE_MS} ms"
            )));
        }
        self.check_memory_budget().map_err(bad)?;
        self.supervision
            .validate()
            .map_err(|e| bad(e.to_string()))?;
        tracing_subscriber::EnvFilter::builder()
            .parse(&self.logging.filter)
            .map_err(|e| {
                bad(format!(
                    "logging.filter = {:?}: not a tracing filter: {e}",
                    self.logging.filter
                ))
            })?;
        Ok(())
    }
}

impl Config {
    /// The frames in flight at the rig's size, with this config's source and segmenter.
    pub fn frame_memory(&self) -> FrameMemory {
        let source = match self.cameras.source {
            SourceKind::Synthetic => SourceBuffers::Synthetic,
            SourceKind::V4l => SourceBuffers::V4l {
                driver_buffers: self.cameras.v4l.buffers,
            },
            SourceKind::Replay => SourceBuffers::Replay,
        };
        FrameMemory {
            width: self.rig.width,
            height: self.rig.height,
            block: self.segmenter.block,
            source,
        }
    }

    fn check_memory_budget(&self) -> Result<(), String> {
        let budget_mb = self.pipeline.memory_budget_mb;
        if !MEMORY_BUDGET_MB.contains(&budget_mb) {
            return Err(format!(
                "pipeline.memory_budget_mb = {budget_mb}: must be {} to {} MiB",
                MEMORY_BUDGET_MB.start(),
                MEMORY_BUDGET_MB.end()
            ));
        }
        let budget = Bytes::from_mib(budget_mb);
        let memory = self.frame_memory();
        let needed = memory.total();
        if needed > budget {
            let (width, height) = memory.largest_frame_like_this(budget);
            // The source as the config file spells it, quotes included.
            let source = serde_json::to_string(&self.cameras.source).unwrap_or_default();
            return Err(format!(
                "rig.width x rig.height = {}x{} with cameras.source = {source} and segmenter.block = {} \
                 needs {needed} for the frames in flight; pipeline.memory_budget_mb = {budget_mb} \
                 holds at most {width}x{height} at this aspect: lower the size or raise the budget",
                self.rig.width, self.rig.height, self.segmenter.block,
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        Config::default().validate(Path::new("x")).unwrap();
    }

    #[test]
    fn shipped_config_files_parse_and_validate() {
        for f in [
            "config/default.toml",
            "config/v4l-stereo.toml",
            "config/replay.toml",
        ] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(f);
            let text = std::fs::read_to_string(&path).unwrap();
            let c: Config =
                parse_layered(&path, &text, Vec::<(String, String)>::new(), &[]).unwrap();
            // The replay folder and the devices need not exist to be a valid config.
            if c.cameras.source == crate::camera::config::SourceKind::Synthetic {
                c.validate(&path).unwrap();
            } else {
                Rig::from_config(&c.rig).unwrap();
            }
        }
    }

    #[test]
    fn default_toml_holds_exactly_the_built_in_defaults() {
        // config/default.toml is generated (scripts/gen-default-config.py); if a default
        // changes in the code, regenerate it.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/default.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let c: Config = parse_layered(&path, &text, Vec::<(String, String)>::new(), &[]).unwrap();
        assert_eq!(
            c,
            Config::default(),
            "config/default.toml is stale: run scripts/gen-default-config.py"
        );
    }

    #[test]
    fn typo_in_a_section_names_file_and_line() {
        let e = parse_layered::<Config>(
            Path::new("c.toml"),
            "[rig]\nbaseline_m = 0.1\nhfov = 60\n",
            Vec::<(String, String)>::new(),
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("config c.toml, line 3"), "{e}");
        assert!(e.contains("hfov"), "{e}");
    }

    #[test]
    fn supervision_pair_tolerance_and_log_filter_are_checked() {
        let refused = |edit: fn(&mut Config), key: &str| {
            let mut c = Config::default();
            edit(&mut c);
            let e = c.validate(Path::new("c.toml")).unwrap_err().to_string();
            assert!(e.contains(key), "{key}: {e}");
        };
        refused(
            |c| c.pipeline.pair_tolerance_ms = 1e308,
            "pipeline.pair_tolerance_ms",
        );
        refused(
            |c| c.supervision.window_s = f64::INFINITY,
            "supervision.window_s",
        );
        refused(
            |c| c.supervision.initial_backoff_ms = 0,
            "supervision.initial_backoff_ms",
        );
        refused(
            |c| c.supervision.max_restarts = 0,
            "supervision.max_restarts",
        );
        refused(
            |c| c.logging.filter = "ripley=loud".into(),
            "logging.filter",
        );
    }

    #[test]
    fn a_rig_size_whose_frames_cannot_fit_the_memory_budget_is_refused() {
        let mut c = Config::default();
        c.rig.width = 8192;
        c.rig.height = 8192;
        let e = c.validate(Path::new("c.toml")).unwrap_err().to_string();
        assert!(
            e.contains(
                "rig.width x rig.height = 8192x8192 with cameras.source = \"synthetic\" and \
                 segmenter.block = 5 needs 19.6 GiB for the frames in flight; \
                 pipeline.memory_budget_mb = 1024 holds at most "
            ),
            "{e}"
        );
        // The size it names fits, and so does the rig once the budget holds it.
        let largest = e
            .split("holds at most ")
            .nth(1)
            .and_then(|rest| rest.split(' ').next())
            .and_then(|size| size.split_once('x'))
            .map(|(w, h)| (w.parse::<u32>().unwrap(), h.parse::<u32>().unwrap()))
            .unwrap();
        assert_eq!(largest.0, largest.1, "square rig, square answer: {e}");
        (c.rig.width, c.rig.height) = largest;
        c.validate(Path::new("c.toml")).unwrap();
        c.rig.width = 8192;
        c.rig.height = 8192;
        c.pipeline.memory_budget_mb = 20 * 1024;
        c.validate(Path::new("c.toml")).unwrap();
        c.pipeline.memory_budget_mb = 10;
        let e = c.validate(Path::new("c.toml")).unwrap_err().to_string();
        assert!(
            e.contains("pipeline.memory_budget_mb = 10: must be 64 to 1048576 MiB"),
            "{e}"
        );
    }

    #[test]
    fn bad_value_names_key() {
        let c: Config = parse_layered(
            Path::new("c.toml"),
            "[rig]\nbaseline_m = -0.1\n",
            Vec::<(String, String)>::new(),
            &[],
        )
        .unwrap();
        let e = c.validate(Path::new("c.toml")).unwrap_err().to_string();
        assert!(e.contains("rig.baseline_m"), "{e}");
    }

    #[test]
    fn every_path_key_of_a_file_is_taken_from_its_folder() {
        let text = "[models]\ndir = \"m\"\n[cameras]\nsource = \"replay\"\n\
                    [cameras.synthetic]\nscenario = \"s.toml\"\n[cameras.replay]\ndir = \"r\"\n\
                    [cameras.v4l.left]\ndevice = \"l\"\n[cameras.v4l.right]\ndevice = \"d\"\n\
                    [storage]\ndata_dir = \"data\"\n[rig]\ncalibration = \"stereo.toml\"\n";
        let c = Config::parse(Path::new("/srv/ripley/ripley.toml"), text, Vec::new()).unwrap();
        let at = |name: &str| PathBuf::from("/srv/ripley").join(name);
        assert_eq!(c.models.dir, Some(at("m")));
        assert_eq!(c.cameras.synthetic.scenario, Some(at("s.toml")));
        assert_eq!(c.cameras.replay.dir, at("r"));
        assert_eq!(c.cameras.v4l.left.device, at("l"));
        assert_eq!(c.cameras.v4l.right.device, at("d"));
        assert_eq!(c.storage.data_dir, at("data"));
        assert_eq!(c.rig.calibration, Some(at("stereo.toml")));
        // From the environment: relative to the working directory.
        let env = vec![("RIPLEY__MODELS__DIR".to_string(), "mine".to_string())];
        let c = Config::parse(Path::new("/srv/ripley/ripley.toml"), text, env).unwrap();
        assert_eq!(c.models.dir, Some(PathBuf::from("mine")));
    }
}
