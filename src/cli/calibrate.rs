//! `ripley calibrate`: a stereo pair's calibration from chessboard views, and with
//! `--table` the head's pose from views of a board lying on the table (docs/CAMERAS.md,
//! "Calibrating a stereo pair"). With `--live` the views come from the configured
//! cameras instead, collected as ROS's calibrator does (`calibration::live`). The
//! numerics are OpenCV's (feature `opencv`); a build without it still has the
//! command, which says how to get it.

#[cfg(feature = "opencv")]
use std::path::Path;
use std::path::PathBuf;

/// What a build without the `opencv` feature answers.
#[cfg(not(feature = "opencv"))]
const OPENCV_FEATURE_MISSING: &str = "ripley calibrate needs the opencv feature, which this \
     build lacks: apt install libopencv-dev clang libclang-dev, then cargo build --features opencv";

#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// Folder of the left eye's board views (pairs are named alike: left07.jpg, right07.jpg).
    #[arg(long, required_unless_present = "live", conflicts_with = "live")]
    left: Option<PathBuf>,
    /// Folder of the right eye's board views.
    #[arg(long, required_unless_present = "live", conflicts_with = "live")]
    right: Option<PathBuf>,
    /// Collect the views from the cameras of --config (the synthetic world by
    /// default) while a board is moved in front of them; calibrate once they cover
    /// the image (x, y, size, skew, as ROS's camera_calibration judges it).
    #[arg(long, conflicts_with = "table")]
    live: bool,
    /// With --live: the config whose cameras are read (with `RIPLEY__…` overrides).
    #[arg(long, requires = "live")]
    config: Option<PathBuf>,
    /// With --live: play this scenario on the synthetic cameras (overrides the config's cameras).
    #[arg(long, requires = "live")]
    scenario: Option<PathBuf>,
    /// With --live: give up after this many seconds of capture time without enough coverage.
    #[arg(long, requires = "live", default_value_t = 120.0)]
    seconds: f64,
    /// Inner corners of the chessboard, COLUMNSxROWS (9x6 for a board of 10×7 squares).
    #[arg(long, default_value = "9x6")]
    board: String,
    /// The side of one square, millimetres (the unit of the baseline printed).
    #[arg(long)]
    square_mm: f64,
    /// The calibration file (TOML). Without --table it is written, with each eye's ROS
    /// camera_info beside it (FILE's stem + .left.yaml / .right.yaml); with --table
    /// it must hold a stereo calibration, and the head's pose is added to it.
    #[arg(long)]
    out: PathBuf,
    /// The views show a board lying flat on the table, its long side along the table's
    /// x axis: solve the head's pose in table coordinates.
    #[arg(long)]
    table: bool,
    /// With --table: where the board's origin corner (the inner corner at the board's
    /// far left as the head sees it) lies on the table, "X,Y" in metres
    /// (default: the board centred on the table centre).
    #[arg(long, requires = "table", allow_hyphen_values = true)]
    board_origin: Option<String>,
}

/// "X,Y" in metres.
#[cfg(feature = "opencv")]
fn parse_origin(text: &str) -> anyhow::Result<[f64; 2]> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let numbers: Option<Vec<f64>> = parts.iter().map(|p| p.parse().ok()).collect();
    match numbers.as_deref() {
        Some([x, y]) if x.is_finite() && y.is_finite() => Ok([*x, *y]),
        _ => {
            anyhow::bail!("--board-origin {text:?}: expected X,Y in table metres, e.g. -0.1,0.0625")
        }
    }
}

#[cfg(not(feature = "opencv"))]
pub fn run(_args: CalibrateArgs) -> anyhow::Result<()> {
    anyhow::bail!(OPENCV_FEATURE_MISSING)
}

#[cfg(feature = "opencv")]
pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    use anyhow::Context;
    use ripley::calibration::solve::{calibrate_stereo, calibrate_table};
    use ripley::calibration::table::centred_board_origin;
    use ripley::calibration::{Board, Calibration};
    use ripley::units::Meters;

    let board = Board::parse(&args.board, Meters(args.square_mm / 1000.0))?;
    if args.live {
        return live::run(&args, board);
    }
    let (Some(left), Some(right)) = (&args.left, &args.right) else {
        anyhow::bail!("--left and --right name the folders of board views (or use --live)");
    };
    let views = read_views(left, right)?;
    if args.table {
        let mut calibration = Calibration::load(&args.out).with_context(|| {
            format!(
                "--table adds the head's pose to a stereo calibration: run ripley calibrate \
                 without --table first to write {}",
                args.out.display()
            )
        })?;
        let origin = match &args.board_origin {
            Some(text) => parse_origin(text)?,
            None => centred_board_origin(&board),
        };
        let report = calibrate_table(&views, &board, &calibration, origin)?;
        for rejection in &report.rejected {
            println!("{rejection}");
        }
        for (view, rms) in &report.views {
            println!("view {view} rms_px={rms:.4}");
        }
        let pose = report.pose;
        let triple = |p: [f64; 3]| format!("{:.4},{:.4},{:.4}", p[0], p[1], p[2]);
        println!(
            "views agree within {:.1} mm and {:.2} degrees",
            pose.spread_m * 1000.0,
            pose.spread_deg
        );
        println!(
            "table views={} rms_px={:.4} head_position={} look_at={}",
            pose.views,
            pose.rms_px,
            triple(pose.head_position),
            triple(pose.look_at)
        );
        calibration.table = Some(pose);
        calibration.save(&args.out)?;
        return Ok(());
    }

    let report = calibrate_stereo(&views, &board)?;
    finish(&report, &args.out)
}

/// Prints the rejections and each view's error, writes the files, and ends with the
/// summary line.
#[cfg(feature = "opencv")]
fn finish(report: &ripley::calibration::solve::StereoReport, out: &Path) -> anyhow::Result<()> {
    for rejection in &report.rejected {
        println!("{rejection}");
    }
    for v in &report.views {
        println!(
            "view {} rms_px={:.4} left={:.4} right={:.4}",
            v.view,
            v.rms_px(),
            v.left_px,
            v.right_px
        );
    }
    let c = &report.calibration;
    println!(
        "rms_px left={:.4} right={:.4} stereo={:.4}",
        c.left.rms_px, c.right.rms_px, c.stereo.rms_px
    );
    c.write_files(out)?;
    println!("{}", c.summary_line());
    Ok(())
}

/// `--live`: the configured cameras, paired by capture time, through the collector.
#[cfg(feature = "opencv")]
mod live {
    use super::CalibrateArgs;
    use crate::cli::common::{init_logging, load_config};
    use ripley::calibration::Board;
    use ripley::calibration::live::{LiveCollector, Look};
    use ripley::camera::clock::SessionClock;
    use ripley::camera::config::SourceKind;
    use ripley::frame::{CameraId, Frame};
    use ripley::pipeline::assemble::FlowMode;
    use ripley::pipeline::pairing::{PairTolerance, Pairer};
    use ripley::runtime::source_factory;

    pub fn run(args: &CalibrateArgs, board: Board) -> anyhow::Result<()> {
        if !(args.seconds.is_finite() && args.seconds > 0.0) {
            anyhow::bail!(
                "--seconds must be a positive number, found {}",
                args.seconds
            );
        }
        let mut config = load_config(args.config.as_deref())?;
        if let Some(s) = &args.scenario {
            config.cameras.source = SourceKind::Synthetic;
            config.cameras.synthetic.scenario = Some(s.clone());
        }
        init_logging(&config);
        // Lossless: the synthetic world renders every frame of both eyes; real
        // cameras deliver at their own pace either way.
        let open = source_factory(&config, FlowMode::Lossless, SessionClock::start_now())?;
        let mut sources = [open(CameraId::Left)?, open(CameraId::Right)?];
        let mut collector = LiveCollector::new(board, config.rig.width, config.rig.height);
        let mut pairer: Pairer<Frame> = Pairer::new(PairTolerance::from_millis(
            config.pipeline.pair_tolerance_ms,
        ));
        for (eye, source) in CameraId::BOTH.into_iter().zip(&sources) {
            pairer.set_negotiated_period(eye, source.status().frame_interval);
        }
        println!(
            "live calibration: move the {}x{} board through the view of {} and {}",
            board.columns,
            board.rows,
            sources[0].describe(),
            sources[1].describe()
        );
        let mut ended = [false; 2];
        loop {
            let mut pairs = Vec::new();
            for (k, (eye, source)) in CameraId::BOTH.into_iter().zip(&mut sources).enumerate() {
                if ended[k] {
                    continue;
                }
                match source.next_frame()? {
                    Some(frame) => pairs.extend(pairer.push(eye, frame.captured_at, frame).pairs),
                    None => {
                        ended[k] = true;
                        pairs.extend(pairer.end(eye).pairs);
                    }
                }
            }
            for pair in pairs {
                let t = pair.left.captured_at.0;
                if let Look::Kept(_) = collector.look(&pair.left, &pair.right)? {
                    let coverage = collector.coverage();
                    println!(
                        "t={t:.2}s kept view {}: {}",
                        coverage.views,
                        coverage.line()
                    );
                }
                if collector.coverage().ready {
                    println!(
                        "coverage suffices after {} pairs: calibrating",
                        collector.pairs_seen()
                    );
                    let report = collector.calibrate()?;
                    return super::finish(&report, &args.out);
                }
                if t > args.seconds {
                    anyhow::bail!(
                        "coverage did not suffice in {} s ({} pairs looked at): {}; show the \
                         board nearer and farther, at the edges of the view and tilted",
                        args.seconds,
                        collector.pairs_seen(),
                        collector.coverage().line()
                    );
                }
            }
            if ended.iter().all(|e| *e) {
                anyhow::bail!(
                    "the cameras' streams ended before coverage sufficed ({} pairs looked at): {}",
                    collector.pairs_seen(),
                    collector.coverage().line()
                );
            }
        }
    }
}

/// The view files of a folder, by extension.
#[cfg(feature = "opencv")]
fn view_files(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    use anyhow::Context;
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))? {
        let path = entry?.path();
        let is_image = path
            .extension()
            .map(|e| e.to_string_lossy().to_lowercase())
            .is_some_and(|e| ripley::calibration::VIEW_EXTENSIONS.contains(&e.as_str()));
        if is_image {
            files.push(path);
        }
    }
    if files.is_empty() {
        anyhow::bail!(
            "{}: no images ({})",
            dir.display(),
            ripley::calibration::VIEW_EXTENSIONS.join(", ")
        );
    }
    Ok(files)
}

/// Every pair of the two folders, decoded to 8-bit grey. A file OpenCV cannot decode
/// is an error naming it.
#[cfg(feature = "opencv")]
fn read_views(
    left: &Path,
    right: &Path,
) -> anyhow::Result<Vec<ripley::calibration::solve::ViewPair>> {
    use opencv::core::MatTraitConst;
    use opencv::imgcodecs;
    let read = |path: &Path| -> anyhow::Result<opencv::core::Mat> {
        let text = path
            .to_str()
            .ok_or_else(|| anyhow::anyhow!("{}: not a UTF-8 path", path.display()))?;
        let image = imgcodecs::imread(text, imgcodecs::IMREAD_GRAYSCALE)?;
        if image.empty() {
            anyhow::bail!("{}: not an image OpenCV can decode", path.display());
        }
        Ok(image)
    };
    let pairs = ripley::calibration::pair_view_files(&view_files(left)?, &view_files(right)?)?;
    pairs
        .into_iter()
        .map(|p| {
            Ok(ripley::calibration::solve::ViewPair {
                left: read(&p.left)?,
                right: read(&p.right)?,
                name: p.name,
            })
        })
        .collect()
}

#[cfg(all(test, feature = "opencv"))]
mod tests {
    use super::*;

    #[test]
    fn board_origins_parse_and_bad_ones_are_named() {
        assert_eq!(parse_origin("-0.1, 0.05").unwrap(), [-0.1, 0.05]);
        for bad in ["1", "a,b", "1,2,3", "nan,0"] {
            let e = parse_origin(bad).unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }
}
