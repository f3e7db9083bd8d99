//! The evaluation on 20 fixed generated episodes (the first 20 test seeds): the whole
//! pipeline on each, scored against the ground truth by physical definitions. Fails
//! when a figure drops below its floor: the floors are the figures measured when they
//! were set, less a margin (docs/EVALUATION.md, "Generated episodes").

use chrono::{DateTime, Utc};
use ripley::camera::synthetic::generator::write_episodes;
use ripley::config::Config;
use ripley::evaluation::{Evaluation, SeedSet, TEST_SEEDS_FROM, episode_files, evaluate_episode};
use std::path::Path;

const EPISODES: usize = 20;

/// Measured on these 20 episodes after the brief-halt, off-table pick-up and
/// carried-out touch rules of 2026-12-24 (pooled over the scored kinds; the lowest
/// kind's figures are far noisier on 20 episodes), and the floors are these less the
/// margin.
const MEASURED_PRECISION: f64 = 0.835;
const MEASURED_RECALL: f64 = 0.828;
const MEASURED_SWITCH_FREE: f64 = 0.90;
const FLOOR_MARGIN: f64 = 0.05;
/// Ceilings: measured (0.267 s, 1, 0.0203 m), plus a margin.
const MAX_TIMING_P95_S: f64 = 0.35;
const MAX_PHANTOM_MOTION: usize = 10;
const MAX_SIZE_ERROR_P95_M: f64 = 0.035;

#[test]
fn twenty_fixed_episodes_hold_their_floors() {
    let dir = tempfile::tempdir().expect("temp dir");
    let episodes = dir.path().join("episodes");
    write_episodes(&episodes, TEST_SEEDS_FROM, EPISODES).expect("episodes written");
    let files = episode_files(&episodes, SeedSet::Test).expect("episodes listed");
    assert_eq!(files.len(), EPISODES);
    let config = Config::load(Path::new("config/default.toml")).expect("shipped config loads");
    let start: DateTime<Utc> = "2026-01-01T12:00:00Z".parse().expect("RFC 3339");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    let mut evaluation = Evaluation::default();
    for (_, path) in &files {
        let (scenario, score) = runtime
            .block_on(evaluate_episode(&config, path, dir.path(), start))
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        evaluation.add(&path.display().to_string(), &scenario, score);
    }
    let report = evaluation.report(5);
    println!("{report}");
    let o = &evaluation.overall;
    let (precision, recall) = o.pooled_precision_recall();
    let timing = ripley::evaluation::quantile(&o.timing_sorted(), 0.95);
    let mut sizes = o.sum.size_error_m.clone();
    sizes.sort_by(f64::total_cmp);
    let size = ripley::evaluation::quantile(&sizes, 0.95);
    assert_eq!(o.episodes, EPISODES);
    assert!(
        precision >= MEASURED_PRECISION - FLOOR_MARGIN,
        "precision {precision}\n{report}"
    );
    assert!(
        recall >= MEASURED_RECALL - FLOOR_MARGIN,
        "recall {recall}\n{report}"
    );
    assert!(
        o.switch_free_share() >= MEASURED_SWITCH_FREE - FLOOR_MARGIN,
        "id-switch-free {}\n{report}",
        o.switch_free_share()
    );
    assert!(timing <= MAX_TIMING_P95_S, "timing p95 {timing}\n{report}");
    assert!(
        o.sum.phantom_motion <= MAX_PHANTOM_MOTION,
        "phantom motion {}\n{report}",
        o.sum.phantom_motion
    );
    assert!(size <= MAX_SIZE_ERROR_P95_M, "size p95 {size}\n{report}");
    // The summary line is the report's last, in its documented form, and says the same.
    let last = report.lines().last().unwrap_or_default();
    let figures = ripley::evaluation::summary_figures(last);
    let keys: Vec<&str> = last
        .split_whitespace()
        .filter_map(|w| w.split('=').next())
        .collect();
    assert_eq!(keys, ripley::evaluation::SUMMARY_KEYS, "{last}");
    assert_eq!(figures.get("episodes"), Some(&(EPISODES as f64)), "{last}");
    assert_eq!(
        figures.get("phantom_motion"),
        Some(&(o.sum.phantom_motion as f64)),
        "{last}"
    );
}
