//! `ripley calibrate`: a stereo pair's calibration from chessboard views, and with
//! `--table` the head's pose from views of a board lying on the table (docs/CAMERAS.md,
//! "Calibrating a stereo pair"). The numerics are OpenCV's (feature `opencv`); a build
//! without it still has the command, which says how to get it.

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
    #[arg(long)]
    left: PathBuf,
    /// Folder of the right eye's board views.
    #[arg(long)]
    right: PathBuf,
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

/// `<stem>.left.yaml` / `<stem>.right.yaml` beside the calibration file.
#[cfg(feature = "opencv")]
fn camera_info_path(out: &Path, eye: &str) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "calibration".into());
    out.with_file_name(format!("{stem}.{eye}.yaml"))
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
    use ripley::frame::CameraId;
    use ripley::units::Meters;

    let board = Board::parse(&args.board, Meters(args.square_mm / 1000.0))?;
    let views = read_views(&args.left, &args.right)?;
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
    c.save(&args.out)?;
    for eye in CameraId::BOTH {
        let path = camera_info_path(&args.out, eye.as_str());
        std::fs::write(&path, c.camera_info_yaml(eye))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    println!(
        "calibration pairs={} rms_px={:.4} fx={:.3} fy={:.3} baseline={:.3}",
        c.pairs,
        c.stereo.rms_px,
        c.left.fx,
        c.left.fy,
        c.stereo.baseline().0 * 1000.0
    );
    Ok(())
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
    fn camera_info_files_sit_beside_the_calibration() {
        assert_eq!(
            camera_info_path(Path::new("/a/stereo.toml"), "left"),
            PathBuf::from("/a/stereo.left.yaml")
        );
    }

    #[test]
    fn board_origins_parse_and_bad_ones_are_named() {
        assert_eq!(parse_origin("-0.1, 0.05").unwrap(), [-0.1, 0.05]);
        for bad in ["1", "a,b", "1,2,3", "nan,0"] {
            let e = parse_origin(bad).unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }
}
