//! Colour models on real hand photographs (HGR1, `../shared/data/hgr1-skin`), split by
//! subject as `ripley train --split-by '_(id\d+)_' --holdout-fraction 0.25` splits
//! id01–id08 (tuned on id04 and id08, trained on the other six), scored on id09–id12:
//! no person on two sides. Pixels are subsampled (every `STRIDE`th) to keep the debug build fast;
//! docs/EVALUATION.md has the full-resolution figures and the commands. Skipped on a
//! clone without `../shared` (required under CI).

mod common;

use common::requirements::require_shared;
use regex::Regex;
use ripley::dataset::{self, LabelledImage, PairPaths};
use ripley::vision::colour_model::{ColourModel, Prior};
use ripley::vision::skin_baseline;
use ripley::vision::tuning::{self, Confusion, Criterion, SweepConfig};
use std::path::Path;

/// The dataset, under `../shared`.
const HGR: &str = "data/hgr1-skin";
/// Every 7th pixel: a prime stride, so it does not alias with image rows.
const STRIDE: usize = 7;
/// Measured 0.9657 (stride 7, this split, the run above the assert prints it); the
/// floor leaves 0.0157 for changes that should not matter (sampling stride, the sweep's
/// prior grid), not for a model that got worse.
const F1_FLOOR: f64 = 0.95;
/// The FPR cap the evaluation found to transfer across subjects (docs/EVALUATION.md).
const FPR_CAP: f64 = 0.05;

fn pairs(root: &Path, select: &str) -> Vec<PairPaths> {
    let re = Regex::new(select).unwrap();
    dataset::find_pairs(&root.join("images"), &root.join("masks"), Some(&re)).unwrap()
}

fn load(pairs: &[PairPaths]) -> Vec<LabelledImage> {
    pairs
        .iter()
        .map(|p| dataset::load_pair(p, true).unwrap())
        .collect()
}

fn histograms(imgs: &[LabelledImage], bins: u32) -> ColourModel {
    let mut m = ColourModel::new(bins).unwrap();
    for img in imgs {
        for (px, &fg) in img.rgb.chunks_exact(3).zip(&img.mask).step_by(STRIDE) {
            m.add_pixel(px[0], px[1], px[2], fg);
        }
    }
    m
}

fn score(
    table: &ripley::vision::decision_table::DecisionTable,
    imgs: &[LabelledImage],
) -> Confusion {
    let mut c = Confusion::default();
    for img in imgs {
        for (px, &fg) in img.rgb.chunks_exact(3).zip(&img.mask).step_by(STRIDE) {
            c.add(table.is_foreground(px[0], px[1], px[2]), fg);
        }
    }
    c
}

#[test]
fn hgr_model_split_by_subject_beats_a_floor_and_the_ycrcb_threshold() {
    let Some(hgr) = require_shared("real_data", HGR) else {
        return;
    };
    let subject = Regex::new(r"_(id\d+)_").unwrap();
    let (train, tune) =
        dataset::split_by_group(&pairs(&hgr, "_id0[1-8]_"), Some(&subject), 0.25).unwrap();
    assert!(
        tune.iter()
            .all(|p| p.stem.contains("id04") || p.stem.contains("id08"))
    );
    let (train, tune) = (load(&train), load(&tune));
    let test = load(&pairs(&hgr, "_id(09|1[0-2])_"));
    let mut model = histograms(&train, 128);
    let held_out = histograms(&tune, 128);
    let config = SweepConfig {
        criterion: Criterion::BestTprUnderFpr(FPR_CAP),
        ..SweepConfig::default()
    };
    let sweep = tuning::sweep(&model, &held_out, &config).unwrap();
    let chosen = *sweep.chosen_point();
    assert!(chosen.confusion.fpr() <= FPR_CAP);
    model.set_smoothing_passes(chosen.passes);
    model.set_prior(Prior::Foreground(chosen.prior_fg)).unwrap();
    let ours = score(&model.decision_table(), &test);
    let baseline = score(&skin_baseline::skin_table(256).unwrap(), &test);
    println!(
        "chosen passes={} prior={:.4}; test f1={:.4} (tpr {:.4} fpr {:.4}); ycrcb f1={:.4}",
        chosen.passes,
        chosen.prior_fg,
        ours.f1(),
        ours.tpr(),
        ours.fpr(),
        baseline.f1()
    );
    assert!(
        ours.f1() > F1_FLOOR,
        "f1 {:.4} below the floor {F1_FLOOR}",
        ours.f1()
    );
    // measured 0.9657 against 0.9507 for the fixed threshold on the same pixels
    assert!(
        ours.f1() > baseline.f1(),
        "the model must beat the YCrCb threshold"
    );
}
