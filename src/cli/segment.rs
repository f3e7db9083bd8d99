//! `ripley segment`: segments every frame of a folder with one decision table, writes
//! the regions and ellipses as JSON, and times the segmenter on one thread.
//!
//! Timing follows the OpenCV peer's method so the figures compare side by side: all
//! frames are decoded into memory first (decoding is not timed), one untimed warm-up
//! pass produces the JSON, then `--repeat` passes time every frame separately; the last
//! line printed is `ms_per_frame=<median over all timed frames>`. With 100 frames
//! (~100 MB) the pixels come from DRAM each time, as a new camera frame would.

use anyhow::{Context, ensure};
use indicatif::{ProgressBar, ProgressStyle};
use ripley::vision::colour_model::ColourModel;
use ripley::vision::decision_table::DecisionTable;
use ripley::vision::region::Region;
use ripley::vision::segmenter::{Segmentation, Segmenter, SegmenterConfig};
use serde::Serialize;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Frame files read, by extension (lower case).
const FRAME_EXTENSIONS: [&str; 5] = ["png", "ppm", "pnm", "jpg", "jpeg"];
/// Decimals kept in the JSON for positions and lengths (pixels), as the peer writes them.
const LENGTH_DECIMALS: i32 = 4;
/// Decimals kept in the JSON for angles (radians), as the peer writes them.
const ANGLE_DECIMALS: i32 = 6;

/// Arguments of `ripley segment`.
#[derive(clap::Args, Debug)]
pub struct SegmentArgs {
    /// Colour model file, or a raw decision table of exactly bins³ bytes (0/1, index
    /// (R>>s)<<2b | (G>>s)<<b | B>>s, as the peer's --dump-lut writes for 32 bins).
    #[arg(long)]
    pub model: PathBuf,
    /// Folder of frames (PNG, PPM or JPEG), segmented in file-name order.
    #[arg(long)]
    pub frames: PathBuf,
    /// Where to write the regions as JSON.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Block edge, pixels.
    #[arg(long, default_value_t = SegmenterConfig::default().block)]
    pub block: u32,
    /// Regions with fewer blocks are dropped.
    #[arg(long, default_value_t = SegmenterConfig::default().min_area_blocks)]
    pub min_area: u32,
    /// Timed passes over all frames after the warm-up pass.
    #[arg(long, default_value_t = 3)]
    pub repeat: u32,
}

/// One decoded frame.
pub(super) struct LoadedFrame {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

/// One region in the JSON, in the peer's field names so outputs can be compared.
#[derive(Serialize)]
struct RegionJson {
    label: u32,
    area_px: u32,
    area_blocks: u32,
    /// x, y, width, height in pixels.
    bbox: [u32; 4],
    centroid: [f64; 2],
    ellipse: EllipseJson,
    /// `#rrggbb`.
    mean_colour: String,
}

#[derive(Serialize)]
struct EllipseJson {
    cx: f64,
    cy: f64,
    major: f64,
    minor: f64,
    angle_rad: f64,
}

#[derive(Serialize)]
struct FrameJson {
    frame: String,
    width: u32,
    height: u32,
    regions: Vec<RegionJson>,
}

#[derive(Serialize)]
struct TimingJson {
    ms_per_frame_median: f64,
    ms_per_frame_p10: f64,
    ms_per_frame_p90: f64,
    timed_frames: usize,
    decode_ms_per_frame_untimed: f64,
}

#[derive(Serialize)]
struct ReportJson {
    tool: &'static str,
    threads: u32,
    settings: SettingsJson,
    timing: TimingJson,
    frames: Vec<FrameJson>,
}

#[derive(Serialize)]
struct SettingsJson {
    block: u32,
    min_area_blocks: u32,
    bins: u32,
    table_fg_cells: usize,
}

/// Runs `ripley segment`.
pub fn run(args: SegmentArgs) -> anyhow::Result<()> {
    let table = load_table(&args.model)?;
    let config = SegmenterConfig {
        block: args.block,
        min_area_blocks: args.min_area,
        // The seed's block-level regions: what the OpenCV peer is compared with.
        refine_pixels: false,
        ..SegmenterConfig::default()
    };
    let mut segmenter = Segmenter::new(config.clone()).context("bad segmenter settings")?;
    let paths = list_frames(&args.frames)?;
    let progress = progress_bar(paths.len() * 2);

    let decode_start = Instant::now();
    let mut frames = Vec::with_capacity(paths.len());
    for path in &paths {
        progress.set_message("decoding");
        frames.push(load_frame(path)?);
        progress.inc(1);
    }
    let decode_ms = decode_start.elapsed().as_secs_f64() * 1e3 / frames.len() as f64;

    // Warm-up pass: untimed, and the one whose results go into the JSON.
    let mut segmentation = Segmentation::default();
    let mut results = Vec::with_capacity(frames.len());
    progress.set_message("segmenting");
    for frame in &frames {
        segmenter
            .segment_into(
                &table,
                frame.width,
                frame.height,
                &frame.rgb,
                &mut segmentation,
            )
            .with_context(|| format!("segmenting {}", frame.name))?;
        results.push(frame_json(frame, &segmentation));
        progress.inc(1);
    }
    progress.finish_and_clear();

    let mut times_ms = Vec::with_capacity(frames.len() * args.repeat as usize);
    for _ in 0..args.repeat {
        for frame in &frames {
            let start = Instant::now();
            segmenter
                .segment_into(
                    &table,
                    frame.width,
                    frame.height,
                    &frame.rgb,
                    &mut segmentation,
                )
                .with_context(|| format!("segmenting {}", frame.name))?;
            times_ms.push(start.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(&segmentation);
        }
    }
    times_ms.sort_by(f64::total_cmp);
    let timing = TimingJson {
        ms_per_frame_median: percentile(&times_ms, 50.0),
        ms_per_frame_p10: percentile(&times_ms, 10.0),
        ms_per_frame_p90: percentile(&times_ms, 90.0),
        timed_frames: times_ms.len(),
        decode_ms_per_frame_untimed: decode_ms,
    };

    let region_total: usize = results.iter().map(|f| f.regions.len()).sum();
    println!(
        "frames={} block={} min_area={} bins={} table_fg_cells={} regions_total={} timed_frames={}",
        frames.len(),
        config.block,
        config.min_area_blocks,
        table.bins(),
        table.foreground_cells(),
        region_total,
        timing.timed_frames
    );
    println!(
        "p10={:.4} p90={:.4} decode_ms_per_frame={:.3} (untimed)",
        timing.ms_per_frame_p10, timing.ms_per_frame_p90, decode_ms
    );
    let median = timing.ms_per_frame_median;
    if let Some(out) = &args.out {
        let report = ReportJson {
            tool: "ripley segment",
            threads: 1,
            settings: SettingsJson {
                block: config.block,
                min_area_blocks: config.min_area_blocks,
                bins: table.bins(),
                table_fg_cells: table.foreground_cells(),
            },
            timing,
            frames: results,
        };
        let file = std::fs::File::create(out)
            .with_context(|| format!("cannot create {}", out.display()))?;
        serde_json::to_writer_pretty(std::io::BufWriter::new(file), &report)
            .with_context(|| format!("cannot write {}", out.display()))?;
    }
    println!("ms_per_frame={median:.4}");
    Ok(())
}

/// The decision table in `path`: a raw table of exactly bins³ bytes, or else a colour
/// model file (`ripley train` writes them), compiled to its decision table.
fn load_table(path: &Path) -> anyhow::Result<DecisionTable> {
    let bytes =
        std::fs::read(path).with_context(|| format!("cannot read model {}", path.display()))?;
    match raw_table_bins(bytes.len()) {
        Some(bins) => DecisionTable::from_cells(bins, bytes)
            .with_context(|| format!("bad decision table {}", path.display())),
        None => ColourModel::from_bytes(&bytes)
            .map(|model| model.decision_table())
            .with_context(|| {
                format!(
                    "{} is neither a colour model nor a raw decision table (bins³ bytes: 32768 for 32 bins)",
                    path.display()
                )
            }),
    }
}

/// Bins a channel of a raw table of `len` bytes: `len` must be bins³ for a power-of-two
/// bins count that `DecisionTable` accepts.
fn raw_table_bins(len: usize) -> Option<u32> {
    (1..=8)
        .map(|bits: u32| 1u32 << bits)
        .find(|&bins| (bins as usize).pow(3) == len)
}

/// Frame files in `dir`, sorted by name.
pub(super) fn list_frames(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list frames in {}", dir.display()))?;
    let mut paths = Vec::new();
    for entry in entries {
        let path = entry
            .with_context(|| format!("cannot list frames in {}", dir.display()))?
            .path();
        let is_frame = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| FRAME_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()));
        if is_frame && path.is_file() {
            paths.push(path);
        }
    }
    ensure!(
        !paths.is_empty(),
        "no frames ({}) in {}",
        FRAME_EXTENSIONS.join(", "),
        dir.display()
    );
    paths.sort();
    Ok(paths)
}

pub(super) fn load_frame(path: &Path) -> anyhow::Result<LoadedFrame> {
    let image = image::ImageReader::open(path)
        .with_context(|| format!("cannot open frame {}", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("cannot read frame {}", path.display()))?
        .decode()
        .with_context(|| format!("cannot decode frame {}", path.display()))?
        .into_rgb8();
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(LoadedFrame {
        name,
        width: image.width(),
        height: image.height(),
        rgb: image.into_raw(),
    })
}

fn frame_json(frame: &LoadedFrame, segmentation: &Segmentation) -> FrameJson {
    let block_area = segmentation.block * segmentation.block;
    FrameJson {
        frame: frame.name.clone(),
        width: frame.width,
        height: frame.height,
        regions: segmentation
            .regions
            .iter()
            .map(|r| region_json(r, block_area))
            .collect(),
    }
}

fn region_json(region: &Region, block_area: u32) -> RegionJson {
    let e = &region.ellipse;
    let (cx, cy) = (
        round(e.centre.x, LENGTH_DECIMALS),
        round(e.centre.y, LENGTH_DECIMALS),
    );
    RegionJson {
        label: region.label,
        area_px: region.area_px,
        area_blocks: region.area_px / block_area.max(1),
        bbox: [
            region.bbox.x,
            region.bbox.y,
            region.bbox.width,
            region.bbox.height,
        ],
        centroid: [cx, cy],
        ellipse: EllipseJson {
            cx,
            cy,
            major: round(e.major, LENGTH_DECIMALS),
            minor: round(e.minor, LENGTH_DECIMALS),
            angle_rad: round(e.angle, ANGLE_DECIMALS),
        },
        mean_colour: region.mean_colour.to_hex(),
    }
}

fn round(value: f64, decimals: i32) -> f64 {
    let scale = 10f64.powi(decimals);
    (value * scale).round() / scale
}

/// The value at `pct` percent of sorted `values` (linear interpolation, as numpy's
/// default), 0 when there are none.
fn percentile(sorted: &[f64], pct: f64) -> f64 {
    let Some(last) = sorted.len().checked_sub(1) else {
        return 0.0;
    };
    let rank = pct / 100.0 * last as f64;
    let (low, high) = (rank.floor() as usize, rank.ceil() as usize);
    let (a, b) = (
        sorted.get(low).copied().unwrap_or(0.0),
        sorted.get(high).copied().unwrap_or(0.0),
    );
    a + (b - a) * (rank - low as f64)
}

/// A progress bar on a terminal, nothing otherwise (scripts and CI read stdout).
fn progress_bar(len: usize) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len as u64);
    if let Ok(style) = ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_table_sizes_are_cubes_of_powers_of_two() {
        assert_eq!(raw_table_bins(32768), Some(32));
        assert_eq!(raw_table_bins(4096), Some(16));
        assert_eq!(raw_table_bins(1 << 24), Some(256));
        assert_eq!(raw_table_bins(32767), None);
        assert_eq!(raw_table_bins(0), None);
        assert_eq!(raw_table_bins(27), None);
    }

    #[test]
    fn percentile_interpolates_like_numpy() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(percentile(&v, 50.0), 2.5);
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert_eq!(percentile(&v, 100.0), 4.0);
        assert_eq!(percentile(&[], 50.0), 0.0);
    }

    #[test]
    fn a_file_that_is_neither_model_nor_table_names_the_problem() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model.bin");
        std::fs::write(&path, [0u8; 100]).unwrap();
        let err = format!("{:#}", load_table(&path).unwrap_err());
        assert!(
            err.contains("neither a colour model nor a raw decision table"),
            "{err}"
        );
        let path = dir.path().join("lut.bin");
        let mut cells = vec![0u8; 32768];
        cells[5] = 1;
        std::fs::write(&path, &cells).unwrap();
        let table = load_table(&path).unwrap();
        assert_eq!((table.bins(), table.foreground_cells()), (32, 1));
    }

    #[test]
    fn a_colour_model_file_loads_as_its_decision_table() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("skin.rcm");
        let mut model = ColourModel::new(32).unwrap();
        for _ in 0..50 {
            model.add_pixel(200, 120, 90, true);
            model.add_pixel(20, 30, 120, false);
        }
        model.save(&path).unwrap();
        let table = load_table(&path).unwrap();
        assert_eq!(table.bins(), 32);
        assert!(table.is_foreground(200, 120, 90));
        assert!(!table.is_foreground(20, 30, 120));
    }
}
