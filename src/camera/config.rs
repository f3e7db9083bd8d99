//! `[cameras]` configuration: which source feeds the two eyes and each kind's
//! settings, validated with errors that name the key. `runtime::source_factory` is
//! what turns it into sources.
//!
//! ```toml
//! [cameras]
//! source = "v4l"                 # synthetic | v4l | replay
//!
//! [cameras.v4l.left]
//! device = "/dev/video0"
//! fps = 15
//! format = "yuyv"                # yuyv | mjpeg
//!
//! [cameras.v4l.right]
//! device = "/dev/video2"
//!
//! [cameras.replay]
//! dir = "recordings/2024-05-01"  # relative to the config file's folder
//! speed = "recorded"             # recorded | fast
//! ```

use super::replay::ReplaySpeed;
use super::retry::RetryPolicy;
use super::synthetic::{SyntheticConfig, SyntheticConfigError};
use crate::frame::CameraId;
use crate::geometry::RigConfig;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The highest frame rate accepted: above it a value is a typo, not a camera.
pub const MAX_FPS: u32 = 240;
/// Driver buffers: at least two (one filling, one being read); more than this only adds latency.
pub const BUFFERS_RANGE: std::ops::RangeInclusive<u32> = 2..=32;
/// The largest left/right capture gap a replay may accept as one moment, milliseconds.
pub const MAX_PAIR_TOLERANCE_MS: f64 = 1_000.0;
/// What a build without the feature says when asked for real cameras.
pub const V4L_FEATURE_MISSING: &str = "built without the v4l feature: cargo build --features v4l";

/// A configuration value that cannot work; `key` is its full TOML path.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error("{key}: {problem}")]
pub struct ConfigError {
    /// The key, e.g. `cameras.v4l.left.fps`.
    pub key: String,
    /// What is wrong and what would be right.
    pub problem: String,
}

fn invalid(key: impl Into<String>, problem: impl Into<String>) -> ConfigError {
    ConfigError {
        key: key.into(),
        problem: problem.into(),
    }
}

/// Which kind of source feeds the eyes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SourceKind {
    /// The scenario-driven synthetic stereo world.
    #[default]
    Synthetic,
    /// Two Video4Linux cameras (cargo feature `v4l`).
    V4l,
    /// A folder written by `ripley record`.
    Replay,
}

/// `[cameras]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Which kind of source feeds the eyes; only that kind's table is used.
    pub source: SourceKind,
    /// `[cameras.synthetic]`: the synthetic world's scenario, sensor and light.
    pub synthetic: SyntheticConfig,
    /// `[cameras.v4l]`: the real cameras' settings.
    pub v4l: V4lSettings,
    /// `[cameras.replay]`: the recording to play.
    pub replay: ReplaySettings,
    /// `[cameras.retry]`: reconnecting a real camera that is missing or unplugged.
    pub retry: RetryPolicy,
}

/// `[cameras.v4l]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct V4lSettings {
    /// `[cameras.v4l.left]`: the left eye's device.
    pub left: V4lDevice,
    /// `[cameras.v4l.right]`: the right eye's device.
    pub right: V4lDevice,
    /// Driver buffers per camera (memory-mapped).
    pub buffers: u32,
    /// A camera that delivers no frame for this long counts as disconnected, milliseconds.
    pub frame_timeout_ms: u64,
}

impl Default for V4lSettings {
    /// `/dev/video0` and `/dev/video2`: a UVC camera registers two nodes (video and
    /// metadata), so a second camera usually lands on the third node.
    fn default() -> Self {
        Self {
            left: V4lDevice::at("/dev/video0"),
            right: V4lDevice::at("/dev/video2"),
            buffers: 4,
            frame_timeout_ms: 2_000,
        }
    }
}

impl V4lSettings {
    /// The device of `camera`.
    pub fn device(&self, camera: CameraId) -> &V4lDevice {
        match camera {
            CameraId::Left => &self.left,
            CameraId::Right => &self.right,
        }
    }
}

/// The pixel format asked of the driver; frames are converted to RGB8.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PixelFormat {
    /// Packed YUV 4:2:2 (BT.601, limited range): uncompressed, every webcam has it.
    #[default]
    Yuyv,
    /// Motion JPEG: higher resolutions and rates over USB 2.
    Mjpeg,
}

impl PixelFormat {
    /// The V4L2 four-character code.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Yuyv => *b"YUYV",
            PixelFormat::Mjpeg => *b"MJPG",
        }
    }
}

/// `[cameras.v4l.left]` / `[cameras.v4l.right]`: one device.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct V4lDevice {
    /// The device node, e.g. `/dev/video0` (or a stable `/dev/v4l/by-id/...` link).
    pub device: PathBuf,
    /// Capture width, pixels; defaults to `rig.width` and must equal it (the rig's
    /// intrinsics describe the image).
    #[serde(default)]
    pub width: Option<u32>,
    /// Capture height, pixels; defaults to `rig.height` and must equal it.
    #[serde(default)]
    pub height: Option<u32>,
    /// Frames per second asked of the driver.
    #[serde(default = "default_fps")]
    pub fps: u32,
    /// The pixel format asked of the driver.
    #[serde(default)]
    pub format: PixelFormat,
    /// V4L2 controls set after every opening, by name (docs/CAMERAS.md lists them),
    /// e.g. `exposure_auto = 1` (manual), `exposure_absolute = 250`,
    /// `white_balance_temperature_auto = false`; unset: the camera's own settings.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub controls: BTreeMap<String, ControlValue>,
}

/// A control's value as written in the config: a number, or a switch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ControlValue {
    /// A switch (`true` is 1).
    Switch(bool),
    /// A number in the camera's range for the control.
    Number(i64),
}

impl ControlValue {
    /// The value V4L2 takes.
    pub fn value(self) -> i64 {
        match self {
            ControlValue::Switch(on) => i64::from(on),
            ControlValue::Number(n) => n,
        }
    }
}

/// The V4L2 controls ripley sets by name. Listed (and applied) automatic switches
/// first: a manual value holds only once its automatic mode is off.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum V4lControl {
    /// `exposure_auto`: 1 manual, 3 aperture priority (UVC's automatic).
    ExposureAuto,
    /// `exposure_auto_priority`: whether auto exposure may lower the frame rate.
    ExposureAutoPriority,
    /// `white_balance_temperature_auto`: automatic white balance.
    WhiteBalanceTemperatureAuto,
    /// `focus_auto`: continuous autofocus.
    FocusAuto,
    /// `exposure_absolute`: exposure time, 100 µs units.
    ExposureAbsolute,
    /// `white_balance_temperature`: kelvin.
    WhiteBalanceTemperature,
    /// `focus_absolute`: the lens position.
    FocusAbsolute,
    /// `gain`.
    Gain,
    /// `brightness`.
    Brightness,
    /// `contrast`.
    Contrast,
    /// `saturation`.
    Saturation,
    /// `sharpness`.
    Sharpness,
    /// `backlight_compensation`.
    BacklightCompensation,
    /// `power_line_frequency`: 0 off, 1 50 Hz, 2 60 Hz (against lamp flicker).
    PowerLineFrequency,
}

impl V4lControl {
    /// Every control, in the order they are applied.
    pub const ALL: [V4lControl; 14] = [
        V4lControl::ExposureAuto,
        V4lControl::ExposureAutoPriority,
        V4lControl::WhiteBalanceTemperatureAuto,
        V4lControl::FocusAuto,
        V4lControl::ExposureAbsolute,
        V4lControl::WhiteBalanceTemperature,
        V4lControl::FocusAbsolute,
        V4lControl::Gain,
        V4lControl::Brightness,
        V4lControl::Contrast,
        V4lControl::Saturation,
        V4lControl::Sharpness,
        V4lControl::BacklightCompensation,
        V4lControl::PowerLineFrequency,
    ];

    /// The name in config (v4l2-ctl's, for the controls it names so).
    pub fn name(self) -> &'static str {
        match self {
            V4lControl::ExposureAuto => "exposure_auto",
            V4lControl::ExposureAutoPriority => "exposure_auto_priority",
            V4lControl::WhiteBalanceTemperatureAuto => "white_balance_temperature_auto",
            V4lControl::FocusAuto => "focus_auto",
            V4lControl::ExposureAbsolute => "exposure_absolute",
            V4lControl::WhiteBalanceTemperature => "white_balance_temperature",
            V4lControl::FocusAbsolute => "focus_absolute",
            V4lControl::Gain => "gain",
            V4lControl::Brightness => "brightness",
            V4lControl::Contrast => "contrast",
            V4lControl::Saturation => "saturation",
            V4lControl::Sharpness => "sharpness",
            V4lControl::BacklightCompensation => "backlight_compensation",
            V4lControl::PowerLineFrequency => "power_line_frequency",
        }
    }

    /// The control of a config name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// One control asked of a camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ControlSetting {
    /// Which control.
    pub control: V4lControl,
    /// The value asked.
    pub value: i64,
}

/// The controls of a device's `controls` table, checked by name, in the order they
/// are applied; `key` is the table's full key for errors.
pub fn control_settings(
    key: &str,
    controls: &BTreeMap<String, ControlValue>,
) -> Result<Vec<ControlSetting>, ConfigError> {
    let mut settings = controls
        .iter()
        .map(|(name, value)| {
            V4lControl::from_name(name)
                .map(|control| ControlSetting {
                    control,
                    value: value.value(),
                })
                .ok_or_else(|| {
                    let known: Vec<&str> = V4lControl::ALL.iter().map(|c| c.name()).collect();
                    invalid(
                        format!("{key}.{name}"),
                        format!("is not a control ripley knows; known: {}", known.join(", ")),
                    )
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    settings.sort_by_key(|s| s.control);
    Ok(settings)
}

fn default_fps() -> u32 {
    15
}

impl V4lDevice {
    /// A device at `path` with the default rate and format.
    pub fn at(path: impl Into<PathBuf>) -> Self {
        Self {
            device: path.into(),
            width: None,
            height: None,
            fps: default_fps(),
            format: PixelFormat::default(),
            controls: BTreeMap::new(),
        }
    }

    /// The capture size: the configured one, else the rig's.
    pub fn size(&self, rig: &RigConfig) -> (u32, u32) {
        (
            self.width.unwrap_or(rig.width),
            self.height.unwrap_or(rig.height),
        )
    }
}

/// `[cameras.replay]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplaySettings {
    /// The folder `ripley record` wrote (relative to the config file's folder).
    pub dir: PathBuf,
    /// An MCAP file instead of a folder: ripley's own (`ripley record --format mcap`)
    /// or another tool's, with `sensor_msgs` images (relative to the config's folder).
    pub mcap: Option<PathBuf>,
    /// The left eye's image topic in the MCAP file; found by convention when absent
    /// (the image topic with `left` as a word of its name).
    pub left_topic: Option<String>,
    /// The right eye's image topic in the MCAP file, likewise.
    pub right_topic: Option<String>,
    /// `recorded` (the captured pace) or `fast` (as fast as frames decode).
    pub speed: ReplaySpeed,
    /// Left and right frames at most this far apart in capture time pair,
    /// milliseconds; 0 derives it from the recording's frame period.
    pub pair_tolerance_ms: f64,
}

impl Default for ReplaySettings {
    fn default() -> Self {
        Self {
            dir: PathBuf::new(),
            mcap: None,
            left_topic: None,
            right_topic: None,
            speed: ReplaySpeed::Recorded,
            // Derived: two free-running webcams' frames are up to half a period apart.
            pair_tolerance_ms: 0.0,
        }
    }
}

impl CameraConfig {
    /// Checks the selected source's settings (and the retry policy) against the rig.
    pub fn validate(&self, rig: &RigConfig) -> Result<(), ConfigError> {
        validate_retry(&self.retry)?;
        match self.source {
            SourceKind::Synthetic => validate_synthetic(&self.synthetic)?,
            SourceKind::V4l => validate_v4l(&self.v4l, rig)?,
            SourceKind::Replay => {
                let replay = &self.replay;
                match &replay.mcap {
                    Some(file) if file.as_os_str().is_empty() => {
                        return Err(invalid(
                            "cameras.replay.mcap",
                            "is empty: name an MCAP file",
                        ));
                    }
                    Some(_) if !replay.dir.as_os_str().is_empty() => {
                        return Err(invalid(
                            "cameras.replay.mcap",
                            "and cameras.replay.dir are both set: name one recording",
                        ));
                    }
                    Some(_) => {}
                    None if replay.dir.as_os_str().is_empty() => {
                        return Err(invalid(
                            "cameras.replay.dir",
                            "is empty: name a folder written by `ripley record` (or set cameras.replay.mcap)",
                        ));
                    }
                    None => {
                        if let Some(key) = [
                            ("left_topic", &replay.left_topic),
                            ("right_topic", &replay.right_topic),
                        ]
                        .into_iter()
                        .find_map(|(key, topic)| topic.is_some().then_some(key))
                        {
                            return Err(invalid(
                                format!("cameras.replay.{key}"),
                                "names an MCAP topic, but cameras.replay.mcap is not set",
                            ));
                        }
                    }
                }
                for (key, topic) in [
                    ("left_topic", &replay.left_topic),
                    ("right_topic", &replay.right_topic),
                ] {
                    if topic.as_ref().is_some_and(|t| t.trim().is_empty()) {
                        return Err(invalid(
                            format!("cameras.replay.{key}"),
                            "is empty: name a topic or leave the key out",
                        ));
                    }
                }
                let tolerance = replay.pair_tolerance_ms;
                if !(0.0..=MAX_PAIR_TOLERANCE_MS).contains(&tolerance) {
                    return Err(invalid(
                        "cameras.replay.pair_tolerance_ms",
                        format!(
                            "must be 0 (derived from the recording's frame period) to {MAX_PAIR_TOLERANCE_MS}, found {tolerance}"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

fn validate_synthetic(synthetic: &SyntheticConfig) -> Result<(), ConfigError> {
    if synthetic
        .scenario
        .as_ref()
        .is_some_and(|s| s.as_os_str().is_empty())
    {
        return Err(invalid(
            "cameras.synthetic.scenario",
            "is empty: name a scenario file, or leave the key out for the demo",
        ));
    }
    synthetic
        .validate()
        .map_err(|SyntheticConfigError::Invalid { key, problem }| {
            invalid(format!("cameras.synthetic.{key}"), problem)
        })
}

fn validate_retry(retry: &RetryPolicy) -> Result<(), ConfigError> {
    if retry.initial_ms == 0 {
        return Err(invalid("cameras.retry.initial_ms", "must be at least 1"));
    }
    if retry.max_ms < retry.initial_ms {
        return Err(invalid(
            "cameras.retry.max_ms",
            format!(
                "{} is below initial_ms = {}",
                retry.max_ms, retry.initial_ms
            ),
        ));
    }
    if !(retry.multiplier.is_finite() && retry.multiplier >= 1.0) {
        return Err(invalid(
            "cameras.retry.multiplier",
            format!("must be a number of at least 1, found {}", retry.multiplier),
        ));
    }
    if retry.give_up_after == Some(0) {
        return Err(invalid(
            "cameras.retry.give_up_after",
            "must be at least 1 (leave it out to retry forever)",
        ));
    }
    Ok(())
}

fn validate_v4l(v4l: &V4lSettings, rig: &RigConfig) -> Result<(), ConfigError> {
    if !BUFFERS_RANGE.contains(&v4l.buffers) {
        return Err(invalid(
            "cameras.v4l.buffers",
            format!(
                "must be {}..={}, found {}",
                BUFFERS_RANGE.start(),
                BUFFERS_RANGE.end(),
                v4l.buffers
            ),
        ));
    }
    if v4l.frame_timeout_ms == 0 {
        return Err(invalid(
            "cameras.v4l.frame_timeout_ms",
            "must be at least 1",
        ));
    }
    for camera in CameraId::BOTH {
        let key = |field: &str| format!("cameras.v4l.{camera}.{field}");
        let device = v4l.device(camera);
        let path = device.device.as_os_str();
        if path.is_empty() {
            return Err(invalid(
                key("device"),
                "is empty: name a device such as /dev/video0",
            ));
        }
        if path.as_encoded_bytes().contains(&0) {
            return Err(invalid(key("device"), "contains a NUL byte"));
        }
        for (field, configured, rig_value) in [
            ("width", device.width, rig.width),
            ("height", device.height, rig.height),
        ] {
            if let Some(value) = configured.filter(|&v| v != rig_value) {
                return Err(invalid(
                    key(field),
                    format!(
                        "{value} differs from rig.{field} = {rig_value}: the rig's intrinsics must describe the camera's image"
                    ),
                ));
            }
        }
        let (width, _) = device.size(rig);
        if device.format == PixelFormat::Yuyv && width % 2 != 0 {
            return Err(invalid(
                key("width"),
                format!("YUYV needs an even width, found {width}"),
            ));
        }
        if !(1..=MAX_FPS).contains(&device.fps) {
            return Err(invalid(
                key("fps"),
                format!("must be 1..={MAX_FPS}, found {}", device.fps),
            ));
        }
        control_settings(&key("controls"), &device.controls)?;
    }
    if v4l.left.device == v4l.right.device {
        return Err(invalid(
            "cameras.v4l.right.device",
            format!(
                "{} is also the left eye's device",
                v4l.right.device.display()
            ),
        ));
    }
    Ok(())
}

/// A recording's frames must have the rig's size; other rig differences (pose,
/// baseline) are allowed but logged, since the recording's geometry then differs.
pub fn check_recorded_rig(
    key: &str,
    dir: &Path,
    recorded: &RigConfig,
    rig: &RigConfig,
) -> Result<(), ConfigError> {
    if (recorded.width, recorded.height) != (rig.width, rig.height) {
        return Err(invalid(
            key,
            format!(
                "{} was recorded at {}x{}, the rig is {}x{}",
                dir.display(),
                recorded.width,
                recorded.height,
                rig.width,
                rig.height
            ),
        ));
    }
    if recorded != rig {
        tracing::warn!(dir = %dir.display(), "replay: the recording's rig differs from the configured rig");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<CameraConfig, toml::de::Error> {
        toml::from_str(text)
    }

    #[test]
    fn defaults_are_synthetic_and_valid() {
        let config = parse("").unwrap();
        assert_eq!(config, CameraConfig::default());
        assert_eq!(config.source, SourceKind::Synthetic);
        config.validate(&RigConfig::default()).unwrap();
    }

    #[test]
    fn v4l_tables_parse_with_per_eye_defaults() {
        let config = parse(
            r#"
            source = "v4l"
            [v4l.left]
            device = "/dev/video4"
            fps = 30
            format = "mjpeg"
            "#,
        )
        .unwrap();
        assert_eq!(config.v4l.left.device, PathBuf::from("/dev/video4"));
        assert_eq!(config.v4l.left.format, PixelFormat::Mjpeg);
        assert_eq!(config.v4l.right.device, PathBuf::from("/dev/video2"));
        assert_eq!(config.v4l.left.size(&RigConfig::default()), (720, 480));
        config.validate(&RigConfig::default()).unwrap();
    }

    #[test]
    fn unknown_keys_and_values_are_refused() {
        let error = parse("[v4l.left]\ndevice = \"/dev/video0\"\nfsp = 30\n").unwrap_err();
        assert!(error.to_string().contains("fsp"), "{error}");
        let error = parse("source = \"usb\"").unwrap_err();
        assert!(error.to_string().contains("usb"), "{error}");
        let error = parse("[replay]\ndir = \"x\"\nspeed = \"slow\"").unwrap_err();
        assert!(error.to_string().contains("slow"), "{error}");
    }

    fn problem(text: &str) -> String {
        parse(text)
            .unwrap()
            .validate(&RigConfig::default())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn validation_names_the_key() {
        assert_eq!(
            problem("source = \"v4l\"\n[v4l.right]\ndevice = \"/dev/video2\"\nfps = 0"),
            "cameras.v4l.right.fps: must be 1..=240, found 0"
        );
        assert_eq!(
            problem("source = \"v4l\"\n[v4l.left]\ndevice = \"/dev/video0\"\nwidth = 640"),
            "cameras.v4l.left.width: 640 differs from rig.width = 720: the rig's intrinsics must describe the camera's image"
        );
        assert_eq!(
            problem("source = \"v4l\"\n[v4l.right]\ndevice = \"/dev/video0\""),
            "cameras.v4l.right.device: /dev/video0 is also the left eye's device"
        );
        assert!(problem("source = \"replay\"").starts_with("cameras.replay.dir: is empty"));
        assert!(
            problem("source = \"replay\"\n[replay]\ndir = \"r\"\npair_tolerance_ms = -5")
                .starts_with("cameras.replay.pair_tolerance_ms")
        );
        assert_eq!(
            problem("[retry]\ninitial_ms = 500\nmax_ms = 100"),
            "cameras.retry.max_ms: 100 is below initial_ms = 500"
        );
        assert!(problem("[retry]\ngive_up_after = 0").starts_with("cameras.retry.give_up_after"));
        // Only the selected source's table is checked.
        parse("source = \"synthetic\"\n[v4l.left]\ndevice = \"/dev/video0\"\nfps = 0")
            .unwrap()
            .validate(&RigConfig::default())
            .unwrap();
    }

    #[test]
    fn controls_are_read_by_name_in_applying_order_and_bad_names_named() {
        let config = parse(
            r#"
            source = "v4l"
            [v4l.left]
            device = "/dev/video0"
            [v4l.left.controls]
            exposure_absolute = 250
            exposure_auto = 1
            white_balance_temperature_auto = false
            "#,
        )
        .unwrap();
        config.validate(&RigConfig::default()).unwrap();
        let settings = control_settings("k", &config.v4l.left.controls).unwrap();
        assert_eq!(
            settings,
            [
                ControlSetting {
                    control: V4lControl::ExposureAuto,
                    value: 1
                },
                ControlSetting {
                    control: V4lControl::WhiteBalanceTemperatureAuto,
                    value: 0
                },
                ControlSetting {
                    control: V4lControl::ExposureAbsolute,
                    value: 250
                },
            ]
        );
        let error = problem(
            "source = \"v4l\"\n[v4l.right]\ndevice = \"/dev/video2\"\n[v4l.right.controls]\nexposure = 3",
        );
        assert!(
            error.starts_with("cameras.v4l.right.controls.exposure: is not a control ripley knows; known: exposure_auto,"),
            "{error}"
        );
        let error = parse("source = \"v4l\"\n[v4l.left]\ndevice = \"/dev/video0\"\n[v4l.left.controls]\ngain = \"high\"").unwrap_err();
        assert!(error.to_string().contains("gain"), "{error}");
        for control in V4lControl::ALL {
            assert_eq!(V4lControl::from_name(control.name()), Some(control));
        }
    }

    #[test]
    fn synthetic_settings_are_checked_under_their_full_key() {
        assert_eq!(
            problem("[synthetic]\nnoise_sigma = 100.0"),
            "cameras.synthetic.noise_sigma: 100 is not between 0 and 64"
        );
        assert!(problem("[synthetic]\nscenario = \"\"").starts_with("cameras.synthetic.scenario"));
        let config =
            parse("[synthetic]\nscenario = \"touch.toml\"\nlooping = false\nshadows = false")
                .unwrap();
        assert_eq!(config.synthetic.scenario, Some(PathBuf::from("touch.toml")));
        assert!(!config.synthetic.looping && !config.synthetic.shadows);
    }
}
