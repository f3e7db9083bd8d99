//! `ripley train`: trains a colour model from image + mask pairs, tunes smoothing and
//! prior by an ROC sweep over a held-out split, and writes the model with its sweep.

use super::progress;
use super::train_live::{self, LiveArgs};
use anyhow::{Context, bail};
use regex::Regex;
use ripley::dataset::{self, LabelledImage, PairPaths};
use ripley::vision::colour_model::{ColourModel, DEFAULT_BINS, Prior, sidecar};
use ripley::vision::roc_plot;
use ripley::vision::tuning::{self, SweepConfig};
use std::path::PathBuf;

/// Where labelled images come from (shared by `train` and `eval`).
#[derive(clap::Args, Debug, Clone)]
pub struct DatasetArgs {
    /// Folder of images (png, jpg, jpeg, bmp), paired with masks by file stem.
    #[arg(long)]
    pub images: PathBuf,
    /// Folder of masks: non-zero = foreground (hand/skin).
    #[arg(long)]
    pub masks: PathBuf,
    /// Masks mark foreground with zero (black), as HGR1 does.
    #[arg(long)]
    pub invert_masks: bool,
    /// Use only pairs whose file stem matches this regex (e.g. 'id0[1-8]_').
    #[arg(long)]
    pub select: Option<String>,
}

impl DatasetArgs {
    /// The selected pairs, sorted by stem.
    pub fn pairs(&self) -> anyhow::Result<Vec<PairPaths>> {
        let select = self
            .select
            .as_deref()
            .map(Regex::new)
            .transpose()
            .context("--select is not a valid regex")?;
        Ok(dataset::find_pairs(
            &self.images,
            &self.masks,
            select.as_ref(),
        )?)
    }
}

/// `ripley train` options: from image and mask files (`--images --masks --out`), or
/// from a running service's live view (`--live`).
#[derive(clap::Args, Debug)]
#[command(
    after_help = "From files: writes MODEL, and beside it MODEL.roc.csv (one line per sweep point) and \
MODEL.roc.png (the ROC plot), e.g. left-hand.rcm, left-hand.rcm.roc.csv, left-hand.rcm.roc.png.\n\
Live: `ripley train --live --class hand --camera left --seconds 5` samples the middle of the \
view of a running `ripley serve`, then the background, and the service swaps the retrained \
model in without a restart (--save also writes it into the service's models directory).",
    // The dataset's files are what the live form does without.
    mut_arg("images", |a| a.required(false).required_unless_present("live").conflicts_with("live")),
    mut_arg("masks", |a| a.required(false).required_unless_present("live").conflicts_with("live"))
)]
pub struct TrainArgs {
    #[command(flatten)]
    pub data: Option<DatasetArgs>,
    /// Model file to write (convention: config/models/<camera>-<class>.rcm).
    #[arg(long, required_unless_present = "live", conflicts_with = "live")]
    pub out: Option<PathBuf>,
    /// Choose the best TPR with FPR at most this on the held-out split, instead of best F1.
    #[arg(long)]
    pub fpr_max: Option<f64>,
    #[command(flatten)]
    pub live: LiveArgs,
    /// Bins per colour channel (power of two, 2..=256).
    #[arg(long, default_value_t = DEFAULT_BINS)]
    pub bins: u32,
    /// Fraction of the groups (subjects) held out for the sweep.
    #[arg(long, default_value_t = 0.25)]
    pub holdout_fraction: f64,
    /// Regex whose first capture group names an image's group (e.g. '_(id\d+)_' for
    /// HGR1 subjects): a group is wholly in training or wholly held out.
    /// Without it, each image is its own group.
    #[arg(long)]
    pub split_by: Option<String>,
    /// Smoothing amounts to sweep, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = tuning::DEFAULT_SWEEP_PASSES)]
    pub passes: Vec<u32>,
    /// Laplace alpha added to every histogram cell.
    #[arg(long, default_value_t = ripley::vision::colour_model::DEFAULT_ALPHA)]
    pub alpha: f64,
    /// Extra labelled pixels for training, a UCI `B G R label` file (label 1 = skin).
    #[arg(long)]
    pub extra_pixels: Option<PathBuf>,
    /// Count each extra pixel this many times (UCI has few pixels next to images).
    #[arg(long, default_value_t = 1)]
    pub extra_pixels_weight: u32,
    /// After tuning, add the held-out pixels to the written model's histograms.
    #[arg(long)]
    pub refit_all: bool,
    /// Use every Nth pixel of each image (1 = all); for quick runs.
    #[arg(long, default_value_t = 1)]
    pub pixel_stride: usize,
}

/// Adds every `stride`th pixel of `image` to `model`.
pub fn add_image(model: &mut ColourModel, image: &LabelledImage, stride: usize) {
    let stride = stride.max(1);
    for (px, &fg) in image.rgb.chunks_exact(3).zip(&image.mask).step_by(stride) {
        model.add_pixel(px[0], px[1], px[2], fg);
    }
}

fn histograms_of(
    pairs: &[PairPaths],
    args: &TrainArgs,
    invert_masks: bool,
    what: &str,
) -> anyhow::Result<ColourModel> {
    let mut model = ColourModel::new(args.bins)?;
    let bar = progress::bar(pairs.len(), what);
    for pair in pairs {
        let image = dataset::load_pair(pair, invert_masks)?;
        add_image(&mut model, &image, args.pixel_stride);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(model)
}

/// The chosen operating point, as both forms of `ripley train` print it.
pub fn chosen_line(passes: u64, prior_fg: f64, [tpr, fpr, precision, f1, iou]: [f64; 5]) -> String {
    format!(
        "chosen: passes={passes} prior_fg={prior_fg:.4} tpr={tpr:.4} fpr={fpr:.4} precision={precision:.4} f1={f1:.4} iou={iou:.4} (held out, per pixel)"
    )
}

/// Runs `ripley train`.
pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    if args.live.live {
        return train_live::run(args.live, args.fpr_max);
    }
    let (Some(data), Some(out)) = (&args.data, &args.out) else {
        bail!(
            "ripley train needs --images, --masks and --out (or --live to train from a running service)"
        );
    };
    if !(0.0..1.0).contains(&args.holdout_fraction) || args.holdout_fraction == 0.0 {
        bail!(
            "--holdout-fraction must be in (0, 1), got {}",
            args.holdout_fraction
        );
    }
    let pairs = data.pairs()?;
    let split_by = args
        .split_by
        .as_deref()
        .map(Regex::new)
        .transpose()
        .context("--split-by is not a valid regex")?;
    let (train, held) = dataset::split_by_group(&pairs, split_by.as_ref(), args.holdout_fraction)?;
    if train.is_empty() || held.is_empty() {
        bail!(
            "need images on both sides of the split: {} for training, {} held out (give more images or groups)",
            train.len(),
            held.len()
        );
    }
    println!(
        "images: {} training, {} held out{}",
        train.len(),
        held.len(),
        split_by
            .as_ref()
            .map(|re| format!(" (groups by {re})"))
            .unwrap_or_default()
    );
    let mut model = histograms_of(&train, &args, data.invert_masks, "training")?;
    model.set_alpha(args.alpha)?;
    if let Some(path) = &args.extra_pixels {
        let pixels = dataset::load_uci_pixels(path)?;
        for p in &pixels {
            for _ in 0..args.extra_pixels_weight {
                model.add_pixel(p.r, p.g, p.b, p.is_foreground);
            }
        }
        println!("extra pixels: {} from {}", pixels.len(), path.display());
    }
    let held_out = histograms_of(&held, &args, data.invert_masks, "held out")?;

    let config = SweepConfig::for_model(&model, args.passes.clone(), args.fpr_max);
    let sweep = tuning::sweep(&model, &held_out, &config)?;
    let chosen = *sweep.chosen_point();
    let c = chosen.confusion;
    println!(
        "{}",
        chosen_line(
            u64::from(chosen.passes),
            chosen.prior_fg,
            [c.tpr(), c.fpr(), c.precision(), c.f1(), c.iou()],
        )
    );
    model.set_smoothing_passes(chosen.passes);
    model.set_prior(Prior::Foreground(chosen.prior_fg))?;
    if args.refit_all {
        model.merge_counts(&held_out)?;
    }
    model.save(out)?;
    let csv = sidecar(out, ".roc.csv");
    std::fs::write(&csv, sweep.to_csv()).with_context(|| format!("writing {}", csv.display()))?;
    let png = sidecar(out, ".roc.png");
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let title = format!(
        "ROC of {name}: {} bins, {} held-out images",
        args.bins,
        held.len()
    );
    roc_plot::save_png(&sweep, &title, &png)?;
    println!(
        "wrote {}, {}, {}",
        out.display(),
        csv.display(),
        png.display()
    );
    Ok(())
}
