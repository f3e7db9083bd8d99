//! The shipped colour models (`config/models/*.rcm`, made by
//! `scripts/train-default-models.sh`) against the synthetic world they were trained
//! on: re-trained in-process from FRESH frames (other scenarios and other seeds than
//! the script's, so other cloth textures, noise and poses) with the script's
//! settings, both the re-trained and the shipped models must still separate hand,
//! objects and table on a second set of fresh frames, judged on the segmenter's final
//! mask (blocks and area filter: what the pipeline sees), not the raw per-pixel
//! decision.
//!
//! The pass marks are below the figures measured when the test was written (printed
//! with `--nocapture`) by a margin that rendering noise cannot eat but a model that
//! stopped separating the classes — a table cloth or a skin colour the models no
//! longer fit, an objects model firing on the hand — cannot meet.

use ripley::camera::synthetic::{
    CLASS_FIRST_OBJECT, CLASS_HAND, CLASS_TABLE, RenderedView, Scenario, SyntheticConfig,
    SyntheticWorld,
};
use ripley::dataset::{PairPaths, split_by_group};
use ripley::frame::CameraId;
use ripley::geometry::{Rig, RigConfig};
use ripley::vision::colour_model::{
    ColourClass, ColourModel, DEFAULT_ALPHA, DEFAULT_BINS, Prior, model_file_name,
};
use ripley::vision::segmenter::{Segmentation, Segmenter, SegmenterConfig};
use ripley::vision::tuning::{self, Confusion, Criterion, SweepConfig};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Training frames: none of the script's scenarios (it uses demo and pick-place),
/// together showing every object colour of the evaluation scenarios.
const TRAIN_SCENARIOS: [(&str, u64); 3] = [("touch", 7001), ("occlusion", 7002), ("one-eye", 7003)];
/// Evaluation frames: the script's scenarios, with seeds it never rendered.
const EVAL_SCENARIOS: [(&str, u64); 2] = [("demo", 9001), ("pick-place", 9002)];
/// Frames per scenario (spread evenly over those with the hand in view); few, so
/// the test stays quick in the debug profile, enough for a held-out split.
const TRAIN_FRAMES: u64 = 4;
const EVAL_FRAMES: u64 = 3;
/// The script's `ripley train --fpr-max 0.001`.
const SCRIPT_FPR_MAX: f64 = 0.001;
/// `ripley train`'s default held-out share (the script keeps it).
const HOLDOUT_FRACTION: f64 = 0.25;

/// Pass marks on the final mask, per class, pooled over the evaluation frames and
/// both eyes: the share of the class's pixels found…
/// (measured: hand 0.96, objects 0.93 in each eye, for both model sets: what the
/// 5-pixel blocks lose at the outlines)…
const MIN_TPR: [(ColourClass, f64); 2] = [(ColourClass::Hand, 0.90), (ColourClass::Objects, 0.85)];
/// …the share of table pixels claimed (measured 0.0006–0.0010, block outlines
/// again)…
const MAX_TABLE_FPR: f64 = 0.005;
/// …and the share of the *other* class's pixels claimed (the hand model on the
/// objects, the objects model on the hand): the two models must not overlap
/// (measured 0).
const MAX_CROSS_FPR: f64 = 0.02;
/// The per-pixel decision before the blocks, against everything not of the class:
/// found share (measured 1.0000) and claimed share (at most 0.00002), the script's
/// operating point being FPR ≤ 0.001 on its held-out frames.
const MIN_RAW_TPR: f64 = 0.98;
const MAX_RAW_FPR: f64 = 0.001;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn rig() -> Rig {
    Rig::from_config(&RigConfig::default()).expect("default rig")
}

/// One eye's frame with its truth and a stem like `touch-0042` (what the script
/// names its pooled files).
struct Labelled {
    stem: String,
    view: RenderedView,
}

/// Both eyes of `frames` frames of `name` rendered with `seed`, spread over the
/// frames where the hand is in view.
fn render(name: &str, seed: u64, frames: u64) -> Vec<(CameraId, Labelled)> {
    let path = root().join("config/scenarios").join(format!("{name}.toml"));
    let mut scenario = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
    scenario.seed = seed;
    let with_hand: Vec<u64> = (0..scenario.frame_count())
        .filter(|&k| scenario.hand_at(scenario.frame_time(k)).is_some())
        .collect();
    assert!(
        with_hand.len() as u64 >= frames,
        "{name}: only {} frames show the hand",
        with_hand.len()
    );
    let mut world = SyntheticWorld::new(Arc::new(scenario), rig(), &SyntheticConfig::default());
    let mut out = Vec::new();
    for i in 0..frames {
        let index = with_hand[((2 * i + 1) as usize * with_hand.len()) / (2 * frames as usize)];
        let view = world.render(index).expect("render");
        let stem = format!("{name}-{index:04}");
        for (camera, eye) in [(CameraId::Left, view.left), (CameraId::Right, view.right)] {
            out.push((
                camera,
                Labelled {
                    stem: stem.clone(),
                    view: eye,
                },
            ));
        }
    }
    out
}

fn is_class(class: ColourClass, c: u8) -> bool {
    match class {
        ColourClass::Hand => c == CLASS_HAND,
        ColourClass::Objects => c >= CLASS_FIRST_OBJECT,
    }
}

fn histograms(frames: &[&Labelled], class: ColourClass) -> ColourModel {
    let mut model = ColourModel::new(DEFAULT_BINS).expect("bins");
    for f in frames {
        let mask: Vec<bool> = f.view.classes.iter().map(|&c| is_class(class, c)).collect();
        let frame = &f.view.frame;
        model
            .train_masked(frame.width, frame.height, frame.pixels(), &mask)
            .expect("train");
    }
    model
}

/// What `ripley train --images … --masks … --fpr-max 0.001` does with these frames:
/// the same held-out split (each frame its own group), histograms, and ROC sweep.
fn train(frames: &[&Labelled], class: ColourClass) -> ColourModel {
    let mut sorted = frames.to_vec();
    sorted.sort_by(|a, b| a.stem.cmp(&b.stem));
    // The split only reads the stems.
    let pairs: Vec<PairPaths> = sorted
        .iter()
        .map(|f| PairPaths {
            stem: f.stem.clone(),
            image: PathBuf::new(),
            mask: PathBuf::new(),
        })
        .collect();
    let (train_pairs, held_pairs) = split_by_group(&pairs, None, HOLDOUT_FRACTION).expect("split");
    let pick = |chosen: &[PairPaths]| -> Vec<&Labelled> {
        sorted
            .iter()
            .copied()
            .filter(|f| chosen.iter().any(|p| p.stem == f.stem))
            .collect()
    };
    let mut model = histograms(&pick(&train_pairs), class);
    model.set_alpha(DEFAULT_ALPHA).expect("alpha");
    let held_out = histograms(&pick(&held_pairs), class);
    let mut priors = tuning::default_priors();
    priors.push(model.prior_foreground());
    let sweep = tuning::sweep(
        &model,
        &held_out,
        &SweepConfig {
            passes: tuning::DEFAULT_SWEEP_PASSES.to_vec(),
            priors,
            criterion: Criterion::BestTprUnderFpr(SCRIPT_FPR_MAX),
        },
    )
    .expect("sweep");
    let chosen = *sweep.chosen_point();
    model.set_smoothing_passes(chosen.passes);
    model
        .set_prior(Prior::Foreground(chosen.prior_fg))
        .expect("prior");
    model
}

/// The final mask of `model` against the truth: found share of its class, and
/// claimed shares of the table and of the other class.
#[derive(Default)]
struct Separation {
    own: Confusion,
    table: Confusion,
    other: Confusion,
    /// The per-pixel decision before the blocks, all classes (for the record).
    raw: Confusion,
}

fn separation(model: &ColourModel, class: ColourClass, frames: &[&Labelled]) -> Separation {
    let table = model.decision_table();
    let mut segmenter = Segmenter::new(SegmenterConfig::default()).expect("segmenter");
    let mut segmentation = Segmentation::default();
    let mut s = Separation::default();
    for f in frames {
        let frame = &f.view.frame;
        segmenter
            .segment_into(
                &table,
                frame.width,
                frame.height,
                frame.pixels(),
                &mut segmentation,
            )
            .expect("segment");
        let width = frame.width as usize;
        for (i, &c) in f.view.classes.iter().enumerate() {
            let (x, y) = ((i % width) as u32, (i / width) as u32);
            let claimed = segmentation.label_at(x, y) != 0;
            let px = &frame.pixels()[3 * i..3 * i + 3];
            s.raw
                .add(table.is_foreground(px[0], px[1], px[2]), is_class(class, c));
            if is_class(class, c) {
                s.own.add(claimed, true);
            } else if c == CLASS_TABLE {
                s.table.add(claimed, false);
            } else {
                s.other.add(claimed, false);
            }
        }
    }
    s
}

/// Every model passes the marks; the failures named otherwise.
fn check(
    label: &str,
    models: &dyn Fn(CameraId, ColourClass) -> ColourModel,
    eval: &[(CameraId, Labelled)],
) {
    let mut failures = Vec::new();
    for (class, min_tpr) in MIN_TPR {
        let mut pooled = Separation::default();
        for camera in CameraId::BOTH {
            let frames: Vec<&Labelled> = eval
                .iter()
                .filter(|(c, _)| *c == camera)
                .map(|(_, f)| f)
                .collect();
            let s = separation(&models(camera, class), class, &frames);
            println!(
                "{label} {}: tpr={:.4} table_fpr={:.5} cross_fpr={:.5} | raw tpr={:.4} fpr={:.5} ({} {} pixels)",
                model_file_name(camera, class),
                s.own.tpr(),
                s.table.fpr(),
                s.other.fpr(),
                s.raw.tpr(),
                s.raw.fpr(),
                s.own.total(),
                class.as_str()
            );
            pooled.own.merge(&s.own);
            pooled.table.merge(&s.table);
            pooled.other.merge(&s.other);
            pooled.raw.merge(&s.raw);
        }
        let name = class.as_str();
        if pooled.own.tpr() < min_tpr {
            failures.push(format!(
                "{label} {name}: finds {:.4} of its pixels, needs {min_tpr}",
                pooled.own.tpr()
            ));
        }
        if pooled.table.fpr() > MAX_TABLE_FPR {
            failures.push(format!(
                "{label} {name}: claims {:.5} of the table, at most {MAX_TABLE_FPR}",
                pooled.table.fpr()
            ));
        }
        if pooled.other.fpr() > MAX_CROSS_FPR {
            failures.push(format!(
                "{label} {name}: claims {:.5} of the other class, at most {MAX_CROSS_FPR}",
                pooled.other.fpr()
            ));
        }
        if pooled.raw.tpr() < MIN_RAW_TPR || pooled.raw.fpr() > MAX_RAW_FPR {
            failures.push(format!(
                "{label} {name}: per-pixel tpr {:.4} fpr {:.5}, needs >= {MIN_RAW_TPR} and <= {MAX_RAW_FPR}",
                pooled.raw.tpr(),
                pooled.raw.fpr()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn retrained_and_shipped_models_separate_hand_objects_and_table_on_fresh_frames() {
    let training: Vec<(CameraId, Labelled)> = TRAIN_SCENARIOS
        .iter()
        .flat_map(|&(name, seed)| render(name, seed, TRAIN_FRAMES))
        .collect();
    let retrained = |camera: CameraId, class: ColourClass| {
        let frames: Vec<&Labelled> = training
            .iter()
            .filter(|(c, _)| *c == camera)
            .map(|(_, f)| f)
            .collect();
        train(&frames, class)
    };
    let eval: Vec<(CameraId, Labelled)> = EVAL_SCENARIOS
        .iter()
        .flat_map(|&(name, seed)| render(name, seed, EVAL_FRAMES))
        .collect();
    check("retrained", &retrained, &eval);
    let shipped = |camera: CameraId, class: ColourClass| {
        let path = root()
            .join("config/models")
            .join(model_file_name(camera, class));
        ColourModel::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    };
    check("shipped", &shipped, &eval);
}
