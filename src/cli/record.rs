//! `ripley record --config C --out DIR --seconds N`: writes what the configured
//! cameras deliver into a folder that `[cameras] source = "replay"` plays back, or
//! (`--format mcap`) into one MCAP file of ROS 2 messages that ROS 2 and Foxglove
//! tools read and `[cameras.replay] mcap = FILE` plays back.

use super::common::{init_logging, load_config};
use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use ripley::camera::clock::SessionClock;
use ripley::camera::mcap::writer::McapRecorder;
use ripley::camera::record::{
    DEFAULT_JPEG_QUALITY, FrameImageFormat, RecordOptions, RecordProgress, Recorder,
    RecordingSummary, record_stereo,
};
use ripley::frame::CameraId;
use ripley::pipeline::assemble::FlowMode;
use ripley::runtime::source_factory;
use ripley::units::Seconds;
use std::io::IsTerminal;
use std::path::PathBuf;

/// Progress bar resolution: tenths of a second of capture time.
const PROGRESS_TICKS_PER_SECOND: f64 = 10.0;

/// How frames are stored on disk.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ImageFormatArg {
    /// A folder of lossless PNG frames.
    Png,
    /// A folder of JPEG frames (see --jpeg-quality).
    Jpeg,
    /// One MCAP file: ROS 2 `sensor_msgs/msg/Image` (rgb8) and `CameraInfo` per eye.
    Mcap,
}

/// Record both cameras into a folder (frames plus a timestamps file per camera) or
/// one MCAP file.
#[derive(clap::Args, Debug)]
pub struct RecordArgs {
    /// The config file (with `RIPLEY__…` overrides); its cameras and rig are recorded.
    #[arg(long)]
    pub config: PathBuf,
    /// The output folder, new or empty; with `--format mcap` a new file (`.mcap`).
    /// Recordings are never overwritten.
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

/// Runs the command.
pub fn run(args: RecordArgs) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        anyhow::bail!(
            "--seconds must be a positive number, found {}",
            args.seconds
        );
    }
    let config = load_config(Some(&args.config))?;
    init_logging(&config);
    // Lossless: the synthetic world renders every frame of both eyes one after the
    // other, so its recording is complete and pairs throughout (paced on the clock, an
    // eye that falls behind skips frames the other may not). Real cameras and replays
    // deliver at their own pace either way.
    // Session time 0 on the wall clock, for the MCAP stamps.
    let (clock, session_start) = (SessionClock::start_now(), std::time::SystemTime::now());
    let open = source_factory(&config, FlowMode::Lossless, clock)?;
    let (mut left, mut right) = (open(CameraId::Left)?, open(CameraId::Right)?);
    let sources = [left.describe(), right.describe()];
    let source_config = serde_json::to_value(&config.cameras).context("serialising [cameras]")?;
    let bar = progress_bar(args.seconds);
    let report = |p: RecordProgress| {
        if let Some(bar) = &bar {
            bar.set_position((p.recorded_s * PROGRESS_TICKS_PER_SECOND) as u64);
            bar.set_message(format!("{} frame {}", p.camera, p.frames));
        }
    };
    let length = Seconds(args.seconds);
    let result: Result<RecordingSummary, _> = match args.format {
        ImageFormatArg::Mcap => {
            let session_start_ns = session_start
                .duration_since(std::time::UNIX_EPOCH)
                .context("the system clock is before 1970")?
                .as_nanos();
            let recorder = McapRecorder::create(
                &args.out,
                &config.rig,
                sources,
                &source_config,
                u64::try_from(session_start_ns).unwrap_or(u64::MAX),
            )?;
            record_stereo(left.as_mut(), right.as_mut(), recorder, length, &report)
        }
        ImageFormatArg::Png | ImageFormatArg::Jpeg => {
            let options = RecordOptions {
                image_format: if args.format == ImageFormatArg::Jpeg {
                    FrameImageFormat::Jpeg
                } else {
                    FrameImageFormat::Png
                },
                jpeg_quality: args.jpeg_quality,
            };
            let recorder =
                Recorder::create(&args.out, &config.rig, sources, source_config, options)?;
            record_stereo(left.as_mut(), right.as_mut(), recorder, length, &report)
        }
    };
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
