//! `ripley evaluate`: the whole pipeline on every generated episode of a folder, scored
//! against the ground truth by physical definitions; the table, then the summary line
//! `episodes=N precision=P recall=R timing_p95_s=T id_switch_free=F phantom_motion=K
//! size_error_p95_m=E` (docs/EVALUATION.md).

use super::common::{load_config, runtime};
use anyhow::Context;
use chrono::{DateTime, Utc};
use ripley::evaluation::{Evaluation, SeedSet, episode_files, evaluate_episode_with_moments};
use std::path::PathBuf;

/// A fixed session start: runs are comparable and the store's times reproducible.
const SESSION_START: &str = "2026-01-01T12:00:00Z";

#[derive(clap::Args, Debug)]
pub struct EvaluateArgs {
    /// The folder of episode files (`ripley scenarios generate`).
    #[arg(long)]
    episodes: PathBuf,
    /// Which seeds: dev (below 1000000), test (from 1000000) or all.
    #[arg(long, default_value = "all")]
    seeds: SeedSet,
    /// Run at most this many episodes (the first by seed).
    #[arg(long)]
    limit: Option<usize>,
    /// How many of the worst episodes to list.
    #[arg(long, default_value_t = 10)]
    worst: usize,
    /// Config file (default: the built-in defaults, as config/default.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Keep each episode's moments in this folder; an episode whose moments are there
    /// already only has the event detectors replayed over them (for tuning detectors:
    /// the situation model must be the one that made them).
    #[arg(long)]
    moments: Option<PathBuf>,
}

pub fn run(args: EvaluateArgs) -> anyhow::Result<()> {
    let config = load_config(args.config.as_deref())?;
    let mut files = episode_files(&args.episodes, args.seeds)?;
    if let Some(limit) = args.limit {
        files.truncate(limit);
    }
    anyhow::ensure!(
        !files.is_empty(),
        "no episodes of the {:?} seeds in {}",
        args.seeds,
        args.episodes.display()
    );
    let start: DateTime<Utc> = SESSION_START.parse().context("the fixed session start")?;
    let work = tempfile::tempdir().context("cannot make a temporary directory")?;
    if let Some(dir) = &args.moments {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot make the moments folder {}", dir.display()))?;
    }
    let rt = runtime()?;
    let mut evaluation = Evaluation::default();
    let started = std::time::Instant::now();
    for (k, (_, path)) in files.iter().enumerate() {
        let (scenario, score) = rt.block_on(evaluate_episode_with_moments(
            &config,
            path,
            work.path(),
            start,
            args.moments.as_deref(),
        ))?;
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        evaluation.add(&name, &scenario, score);
        eprintln!(
            "[{}/{}] {name} ({:.1} s elapsed)",
            k + 1,
            files.len(),
            started.elapsed().as_secs_f64()
        );
    }
    println!("{}", evaluation.report(args.worst));
    Ok(())
}
