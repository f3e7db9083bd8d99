//! `ripley record --config C --out DIR --seconds N`: writes what the configured
//! cameras deliver into a folder that `[cameras] source = "replay"` plays back.

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use ripley::camera::clock::SessionClock;
use ripley::camera::config::{CameraConfig, open_stereo};
use ripley::camera::record::{
    DEFAULT_JPEG_QUALITY, FrameImageFormat, RecordOptions, RecordProgress, Recorder, record_stereo,
};
use ripley::geometry::RigConfig;
use ripley::units::Seconds;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// Progress bar resolution: tenths of a second of capture time.
const PROGRESS_TICKS_PER_SECOND: f64 = 10.0;

/// How frames are stored on disk.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum ImageFormatArg {
    /// Lossless PNG.
    Png,
    /// JPEG (see --jpeg-quality).
    Jpeg,
}

/// Record both cameras into a folder (frames plus a timestamps file per camera).
#[derive(clap::Args, Debug)]
pub struct RecordArgs {
    /// The TOML config file; its [cameras] and [rig] tables are used.
    #[arg(long)]
    pub config: PathBuf,
    /// The output folder: new or empty (recordings are never overwritten).
    #[arg(long)]
    pub out: PathBuf,
    /// Seconds of capture time to record.
    #[arg(long)]
    pub seconds: f64,
    /// How frames are stored.
    #[arg(long, value_enum, default_value = "png")]
    pub format: ImageFormatArg,
    /// JPEG quality, 1–100.
    #[arg(long, default_value_t = DEFAULT_JPEG_QUALITY, value_parser = clap::value_parser!(u8).range(1..=100))]
    pub jpeg_quality: u8,
}

/// The two tables `record` needs from the config file.
#[derive(serde::Deserialize, Default)]
#[serde(default)]
struct CameraAndRigTables {
    cameras: CameraConfig,
    rig: RigConfig,
}

// ---------------------------------------------------------------------------------
// INTEGRATOR: until the service's full config type lands, `record` reads only the
// [cameras] and [rig] tables (other tables are ignored). Replace this function with
// the full config's loader and take `.cameras` and `.rig` from it.
fn read_camera_and_rig_tables(path: &Path) -> anyhow::Result<(CameraConfig, RigConfig)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let tables: CameraAndRigTables =
        toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    Ok((tables.cameras, tables.rig))
}
// ---------------------------------------------------------------------------------

/// Runs the command.
pub fn run(args: RecordArgs) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        anyhow::bail!(
            "--seconds must be a positive number, found {}",
            args.seconds
        );
    }
    let (cameras, rig) = read_camera_and_rig_tables(&args.config)?;
    ripley::geometry::Rig::from_config(&rig).context("the [rig] table")?;
    let clock = SessionClock::start_now();
    let (mut left, mut right) = open_stereo(&cameras, &rig, &clock)?;
    let options = RecordOptions {
        image_format: match args.format {
            ImageFormatArg::Png => FrameImageFormat::Png,
            ImageFormatArg::Jpeg => FrameImageFormat::Jpeg,
        },
        jpeg_quality: args.jpeg_quality,
    };
    let recorder = Recorder::create(
        &args.out,
        &rig,
        [left.describe(), right.describe()],
        serde_json::to_value(&cameras).context("serialising [cameras]")?,
        options,
    )?;
    let bar = progress_bar(args.seconds);
    let report = |p: RecordProgress| {
        if let Some(bar) = &bar {
            bar.set_position((p.recorded_s * PROGRESS_TICKS_PER_SECOND) as u64);
            bar.set_message(format!("{} frame {}", p.camera, p.frames));
        }
    };
    let result = record_stereo(
        left.as_mut(),
        right.as_mut(),
        recorder,
        Seconds(args.seconds),
        &report,
    );
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let summary = result.with_context(|| format!("recording into {}", args.out.display()))?;
    println!(
        "recorded {:.2} s into {}: {} left and {} right frames ({} bad frames skipped)",
        summary.duration_s,
        args.out.display(),
        summary.left_frames,
        summary.right_frames,
        summary.skipped_bad_frames
    );
    Ok(())
}

/// A bar on a terminal only: scripts and CI get the summary line alone.
fn progress_bar(seconds: f64) -> Option<ProgressBar> {
    if !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = ProgressBar::new((seconds * PROGRESS_TICKS_PER_SECOND) as u64);
    if let Ok(style) = ProgressStyle::with_template("recording [{bar:30}] {percent}% {msg}") {
        bar.set_style(style);
    }
    Some(bar)
}
