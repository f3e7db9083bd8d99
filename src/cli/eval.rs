//! `ripley eval`: scores a colour model (or the YCrCb baseline) through the segmenter
//! on image + mask pairs: per image and pooled over all pixels, for the segmenter's
//! final mask (blocks, area filter) and for the raw per-pixel decision beside it.

use super::progress;
use super::train::DatasetArgs;
use anyhow::bail;
use ripley::dataset;
use ripley::vision::colour_model::ColourModel;
use ripley::vision::decision_table::DecisionTable;
use ripley::vision::segmenter::{Segmentation, Segmenter, SegmenterConfig};
use ripley::vision::skin_baseline;
use ripley::vision::tuning::Confusion;
use std::path::PathBuf;

/// `ripley eval` options.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "The last line is `overall tpr=… fpr=… precision=… f1=… iou=…` for the final \
mask (a pixel is foreground iff its block's region label is not 0), pixels pooled over all images."
)]
pub struct EvalArgs {
    #[command(flatten)]
    pub data: DatasetArgs,
    /// Model file to evaluate.
    #[arg(
        long,
        required_unless_present = "baseline_ycrcb",
        conflicts_with = "baseline_ycrcb"
    )]
    pub model: Option<PathBuf>,
    /// Evaluate the fixed YCrCb skin threshold (133 ≤ Cr ≤ 173, 77 ≤ Cb ≤ 127) instead.
    #[arg(long)]
    pub baseline_ycrcb: bool,
    /// Segmenter block edge, pixels.
    #[arg(long, default_value_t = SegmenterConfig::default().block)]
    pub block: u32,
    /// Segmenter minimum region area, blocks.
    #[arg(long, default_value_t = SegmenterConfig::default().min_area_blocks)]
    pub min_area_blocks: u32,
    /// Print only the overall lines.
    #[arg(long)]
    pub quiet: bool,
}

fn line(c: &Confusion) -> String {
    format!(
        "tpr={:.4} fpr={:.4} precision={:.4} f1={:.4} iou={:.4}",
        c.tpr(),
        c.fpr(),
        c.precision(),
        c.f1(),
        c.iou()
    )
}

/// Runs `ripley eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let table: DecisionTable = match (&args.model, args.baseline_ycrcb) {
        (Some(path), false) => ColourModel::load(path)?.decision_table(),
        (None, true) => skin_baseline::skin_table(skin_baseline::EXACT_BINS)?,
        _ => bail!("give exactly one of --model or --baseline-ycrcb"),
    };
    let mut segmenter = Segmenter::new(SegmenterConfig {
        block: args.block,
        min_area_blocks: args.min_area_blocks,
        refine_pixels: false,
        ..SegmenterConfig::default()
    })?;
    let pairs = args.data.pairs()?;
    let mut raw_total = Confusion::default();
    let mut final_total = Confusion::default();
    let mut segmentation = Segmentation::default();
    let bar = progress::bar(pairs.len(), "evaluating");
    for pair in &pairs {
        let image = dataset::load_pair(pair, args.data.invert_masks)?;
        segmenter.segment_into(
            &table,
            image.width,
            image.height,
            &image.rgb,
            &mut segmentation,
        )?;
        let mut raw = Confusion::default();
        let mut fin = Confusion::default();
        let width = image.width as usize;
        for (i, (px, &truth)) in image.rgb.chunks_exact(3).zip(&image.mask).enumerate() {
            raw.add(table.is_foreground(px[0], px[1], px[2]), truth);
            let (x, y) = ((i % width) as u32, (i / width) as u32);
            fin.add(segmentation.label_at(x, y) != 0, truth);
        }
        if !args.quiet {
            bar.suspend(|| {
                println!("{} final {} | raw {}", pair.stem, line(&fin), line(&raw));
            });
        }
        raw_total.merge(&raw);
        final_total.merge(&fin);
        bar.inc(1);
    }
    bar.finish_and_clear();
    println!("images={} pixels={}", pairs.len(), final_total.total());
    println!("overall raw {}", line(&raw_total));
    println!("overall {}", line(&final_total));
    Ok(())
}
