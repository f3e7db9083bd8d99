//! Evaluation on generated episodes (`ripley evaluate`, docs/EVALUATION.md): the whole
//! pipeline on every episode, scored against the ground truth by physical definitions
//! ([`episode`]), summed over all episodes and over groups of them by action and by
//! condition ([`Tally`]), printed as a table whose last line is the summary.
//!
//! The seeds are split: episodes of seeds below [`TEST_SEEDS_FROM`] are the
//! development set (tune on them), the others the test set (report them).

pub mod episode;
pub mod replay;

pub use episode::{EpisodeScore, SCORED_KINDS, score_episode};

use crate::camera::synthetic::Scenario;
use crate::camera::synthetic::truth::scenario_truth;
use crate::config::Config;
use crate::geometry::{Rig, RigError};
use crate::memory::event::EventKind;
use crate::runtime::RuntimeError;
use crate::simulation::simulate;
use chrono::{DateTime, Utc};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Episodes of this seed and above are the test set; below, the development set.
pub const TEST_SEEDS_FROM: u64 = 1_000_000;

/// Which episodes of a folder to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SeedSet {
    /// Seeds below [`TEST_SEEDS_FROM`].
    Dev,
    /// Seeds from [`TEST_SEEDS_FROM`].
    Test,
    /// Every episode.
    All,
}

impl std::str::FromStr for SeedSet {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "dev" => Ok(SeedSet::Dev),
            "test" => Ok(SeedSet::Test),
            "all" => Ok(SeedSet::All),
            other => Err(format!(
                "unknown seed set '{other}' (expected dev, test or all)"
            )),
        }
    }
}

impl SeedSet {
    /// Whether an episode of `seed` belongs to this set.
    pub fn contains(self, seed: u64) -> bool {
        match self {
            SeedSet::Dev => seed < TEST_SEEDS_FROM,
            SeedSet::Test => seed >= TEST_SEEDS_FROM,
            SeedSet::All => true,
        }
    }
}

/// Why an evaluation could not run.
#[derive(Debug, thiserror::Error)]
pub enum EvaluationError {
    /// The episodes folder could not be listed.
    #[error("cannot list episodes in {path}: {source}")]
    List {
        path: PathBuf,
        source: std::io::Error,
    },
    /// An episode file is not a valid scenario.
    #[error(transparent)]
    Scenario(#[from] crate::camera::synthetic::ScenarioError),
    /// The rig of the config is unusable.
    #[error(transparent)]
    Rig(#[from] RigError),
    /// The pipeline failed on an episode.
    #[error("episode {path}: {source}")]
    Run { path: PathBuf, source: RuntimeError },
    /// Saved moments could not be kept or replayed.
    #[error(transparent)]
    Replay(#[from] replay::ReplayError),
}

/// The episode files (`*.toml`) of `dir` whose seed is in `set`, in seed order.
pub fn episode_files(dir: &Path, set: SeedSet) -> Result<Vec<(u64, PathBuf)>, EvaluationError> {
    let list = |source| EvaluationError::List {
        path: dir.to_path_buf(),
        source,
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(list)? {
        let path = entry.map_err(list)?.path();
        if path.extension().is_some_and(|e| e == "toml") {
            let scenario = Scenario::load(&path)?;
            if set.contains(scenario.seed) {
                files.push((scenario.seed, path));
            }
        }
    }
    files.sort();
    Ok(files)
}

/// What one episode is, for the breakdowns: its groups (`action=touch`, `cloth=grey`, …).
pub fn groups_of(scenario: &Scenario) -> Vec<String> {
    let label = |k: &str| scenario.labels.get(k).cloned();
    let number = |k: &str| label(k).and_then(|v| v.parse::<f64>().ok());
    let c = &scenario.conditions;
    let mut groups = vec![format!(
        "action={}",
        label("action").unwrap_or_else(|| "none".into())
    )];
    if let Some(approach) = label("approach") {
        groups.push(format!("approach={approach}"));
    }
    if let Some(from) = label("point_from") {
        groups.push(format!("point_from={from}"));
    }
    if let Some(lift) = number("lift_m") {
        groups.push(bucket(
            lift,
            &[(0.05, "lift=2-5cm"), (0.15, "lift=5-15cm")],
            "lift=15-25cm",
        ));
    }
    if let Some(speed) = number("speed_mps") {
        groups.push(bucket(
            speed,
            &[(0.2, "speed<0.2"), (0.5, "speed=0.2-0.5")],
            "speed>=0.5",
        ));
    }
    groups.push(bucket(
        c.light,
        &[(0.8, "light=dim"), (1.25, "light=normal")],
        "light=bright",
    ));
    groups.push(bucket(
        c.temperature_k,
        &[
            (5000.0, "temperature=warm"),
            (7500.0, "temperature=neutral"),
        ],
        "temperature=cool",
    ));
    if c.drift != 0.0 {
        groups.push("light_drift".into());
    }
    if c.exposure_s > 0.0 {
        groups.push("motion_blur".into());
    }
    if c.noise_sigma.is_some() {
        groups.push("sensor_noise".into());
    }
    if c.left_tinge != [1.0; 3] || c.right_tinge != [1.0; 3] {
        groups.push("camera_tinge".into());
    }
    groups.push(format!("cloth={}", c.cloth.as_str()));
    if !scenario.second_hand.is_empty() {
        groups.push("two_hands".into());
    }
    if matches!(label("action").as_deref(), Some("occlude" | "out_of_view")) {
        groups.push("occlusion".into());
    }
    if label("close_hues").as_deref() == Some("true") {
        groups.push("close_hues".into());
    }
    groups
}

/// The name of the first bucket whose upper limit `value` is below, else `last`.
fn bucket(value: f64, limits: &[(f64, &str)], last: &str) -> String {
    limits
        .iter()
        .find(|(limit, _)| value < *limit)
        .map_or(last, |(_, name)| name)
        .to_string()
}

/// The figures of a summary line (`key=value` words), by key.
pub fn summary_figures(line: &str) -> BTreeMap<String, f64> {
    line.split_whitespace()
        .filter_map(|w| {
            let (key, value) = w.split_once('=')?;
            Some((key.to_string(), value.parse().ok()?))
        })
        .collect()
}

/// The keys of the summary line, in its order.
pub const SUMMARY_KEYS: [&str; 7] = [
    "episodes",
    "precision",
    "recall",
    "timing_p95_s",
    "id_switch_free",
    "phantom_motion",
    "size_error_p95_m",
];

/// The p-th quantile (0..1) of sorted values, nearest rank; 0 for none.
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted.get(rank - 1).copied().unwrap_or(0.0)
}

/// Scores summed over episodes.
#[derive(Clone, Debug, Default)]
pub struct Tally {
    pub episodes: usize,
    pub episodes_without_switch: usize,
    /// Every count added up, every list of errors joined (findings left out).
    pub sum: EpisodeScore,
}

impl Tally {
    /// Adds one episode's score.
    pub fn add(&mut self, score: &EpisodeScore) {
        self.episodes += 1;
        self.episodes_without_switch += usize::from(score.id_switches == 0);
        let sum = &mut self.sum;
        for (kind, c) in &score.kinds {
            let t = sum.kinds.entry(*kind).or_default();
            t.matched += c.matched;
            t.detected += c.detected;
            t.truth += c.truth;
            t.timing_s.extend(&c.timing_s);
        }
        sum.id_switches += score.id_switches;
        sum.spurious_appearances += score.spurious_appearances;
        sum.phantom_motion += score.phantom_motion;
        sum.early_dated += score.early_dated;
        sum.centre_error_m.extend(&score.centre_error_m);
        sum.tip_error_m.extend(&score.tip_error_m);
        sum.size_error_m.extend(&score.size_error_m);
        sum.shapes.add(&score.shapes);
    }

    /// The voxel models' line: `shapes scored=N shape_accuracy=A extent_error_p95_m=E
    /// biggest_right=B/M`.
    pub fn shapes_line(&self) -> String {
        let s = &self.sum.shapes;
        let share = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
        format!(
            "shapes scored={} shape_accuracy={:.3} extent_error_p50_m={:.4} extent_error_p95_m={:.4} biggest_right={}/{}",
            s.scored,
            share(s.right, s.scored),
            quantile(&Self::sorted(&s.extent_error_m), 0.5),
            quantile(&Self::sorted(&s.extent_error_m), 0.95),
            s.biggest_right,
            s.biggest_cases
        )
    }

    fn sorted(values: &[f64]) -> Vec<f64> {
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        v
    }

    /// Precision and recall of one kind (1 where there is nothing to count).
    pub fn precision_recall(&self, kind: EventKind) -> (f64, f64) {
        let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
        self.sum.kinds.get(&kind).map_or((1.0, 1.0), |c| {
            (ratio(c.matched, c.detected), ratio(c.matched, c.truth))
        })
    }

    /// The lowest precision and the lowest recall over the scored kinds.
    pub fn lowest_precision_recall(&self) -> (f64, f64) {
        SCORED_KINDS.iter().fold((1.0f64, 1.0f64), |(p, r), k| {
            let (pk, rk) = self.precision_recall(*k);
            (p.min(pk), r.min(rk))
        })
    }

    /// Precision and recall over every scored kind together (matches over detections,
    /// over truths): a figure that moves with any kind, where the lowest sticks at 0.
    pub fn pooled_precision_recall(&self) -> (f64, f64) {
        let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
        let sum =
            |f: fn(&episode::KindCounts) -> usize| self.sum.kinds.values().map(f).sum::<usize>();
        let matched = sum(|c| c.matched);
        (
            ratio(matched, sum(|c| c.detected)),
            ratio(matched, sum(|c| c.truth)),
        )
    }

    /// Timing errors of every match, sorted (the per-kind lists are not: they are
    /// appended episode by episode).
    pub fn timing_sorted(&self) -> Vec<f64> {
        Self::sorted(
            &self
                .sum
                .kinds
                .values()
                .flat_map(|c| c.timing_s.iter().copied())
                .collect::<Vec<_>>(),
        )
    }

    /// The share of episodes with no identity switch.
    pub fn switch_free_share(&self) -> f64 {
        if self.episodes == 0 {
            1.0
        } else {
            self.episodes_without_switch as f64 / self.episodes as f64
        }
    }

    /// The summary line: `episodes=N precision=P recall=R timing_p95_s=T id_switch_free=F
    /// phantom_motion=K size_error_p95_m=E`.
    pub fn summary_line(&self) -> String {
        let (p, r) = self.lowest_precision_recall();
        format!(
            "episodes={} precision={p:.3} recall={r:.3} timing_p95_s={:.3} id_switch_free={:.3} phantom_motion={} size_error_p95_m={:.4}",
            self.episodes,
            quantile(&self.timing_sorted(), 0.95),
            self.switch_free_share(),
            self.sum.phantom_motion,
            quantile(&Self::sorted(&self.sum.size_error_m), 0.95),
        )
    }

    /// One row of the breakdown table.
    fn row(&self, name: &str) -> String {
        let (p, r) = self.lowest_precision_recall();
        let timing = self.timing_sorted();
        format!(
            "| {name} | {} | {p:.3} | {r:.3} | {:.3} | {:.3} | {} | {} | {:.4} | {:.4} | {:.4} |",
            self.episodes,
            quantile(&timing, 0.95),
            self.switch_free_share(),
            self.sum.phantom_motion,
            self.sum.spurious_appearances,
            quantile(&Self::sorted(&self.sum.centre_error_m), 0.95),
            quantile(&Self::sorted(&self.sum.tip_error_m), 0.95),
            quantile(&Self::sorted(&self.sum.size_error_m), 0.95),
        )
    }
}

/// The evaluation of a set of episodes.
#[derive(Clone, Debug, Default)]
pub struct Evaluation {
    /// Over every episode.
    pub overall: Tally,
    /// Per group (`action=touch`, `cloth=grey`, …).
    pub groups: BTreeMap<String, Tally>,
    /// Per episode: its file name, how many things went wrong, and what.
    pub episodes: Vec<(String, usize, EpisodeScore)>,
}

impl Evaluation {
    /// Adds one scored episode.
    pub fn add(&mut self, name: &str, scenario: &Scenario, score: EpisodeScore) {
        self.overall.add(&score);
        for group in groups_of(scenario) {
            self.groups.entry(group).or_default().add(&score);
        }
        let wrong = score.findings.missed.len() + score.findings.spurious.len() + score.id_switches;
        self.episodes.push((name.to_string(), wrong, score));
    }

    /// The report: per kind, per group, the worst episodes; the summary line last.
    pub fn report(&self, worst: usize) -> String {
        let mut out = String::new();
        let o = &self.overall;
        out.push_str("| kind | truth | detected | matched | precision | recall | timing p50 s | timing p95 s |\n");
        out.push_str("| --- | --- | --- | --- | --- | --- | --- | --- |\n");
        for kind in SCORED_KINDS {
            let c = o.sum.kinds.get(&kind).cloned().unwrap_or_default();
            let timing = Tally::sorted(&c.timing_s);
            let (p, r) = o.precision_recall(kind);
            let _ = writeln!(
                out,
                "| {kind} | {} | {} | {} | {p:.3} | {r:.3} | {:.3} | {:.3} |",
                c.truth,
                c.detected,
                c.matched,
                quantile(&timing, 0.5),
                quantile(&timing, 0.95)
            );
        }
        let (pooled_p, pooled_r) = o.pooled_precision_recall();
        let _ = writeln!(
            out,
            "\npooled over the kinds: precision {pooled_p:.3} recall {pooled_r:.3}"
        );
        let centre = Tally::sorted(&o.sum.centre_error_m);
        let tip = Tally::sorted(&o.sum.tip_error_m);
        let size = Tally::sorted(&o.sum.size_error_m);
        let _ = writeln!(
            out,
            "identity: {} id switches, {:.3} of episodes without one; {} spurious appeared/disappeared; \
             {} motion events on objects that never moved; {} events dated more than 1 s before their detection",
            o.sum.id_switches,
            o.switch_free_share(),
            o.sum.spurious_appearances,
            o.sum.phantom_motion,
            o.sum.early_dated
        );
        let _ = writeln!(
            out,
            "3-D error: object centres p50 {:.4} m p95 {:.4} m; hand tip p50 {:.4} m p95 {:.4} m; object size p50 {:.4} m p95 {:.4} m\n",
            quantile(&centre, 0.5),
            quantile(&centre, 0.95),
            quantile(&tip, 0.5),
            quantile(&tip, 0.95),
            quantile(&size, 0.5),
            quantile(&size, 0.95)
        );
        let _ = writeln!(out, "{}\n", o.shapes_line());
        out.push_str("| group | episodes | precision (lowest kind) | recall (lowest kind) | timing p95 s | id-switch-free | phantom motion | spurious appear/disappear | centre p95 m | tip p95 m | size p95 m |\n");
        out.push_str("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
        for (name, tally) in &self.groups {
            out.push_str(&tally.row(name));
            out.push('\n');
        }
        let mut ranked: Vec<&(String, usize, EpisodeScore)> = self.episodes.iter().collect();
        ranked.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        out.push_str("\nworst episodes:\n");
        for (name, wrong, score) in ranked.into_iter().take(worst) {
            let _ = writeln!(
                out,
                "{name}: {wrong} wrong ({} id switches); missed {:?}; spurious {:?}",
                score.id_switches, score.findings.missed, score.findings.spurious
            );
        }
        out.push_str(&o.summary_line());
        out
    }
}

/// Runs one episode through the whole pipeline of `config` (its store in `work`) and
/// scores it.
pub async fn evaluate_episode(
    config: &Config,
    path: &Path,
    work: &Path,
    session_start: DateTime<Utc>,
) -> Result<(Scenario, EpisodeScore), EvaluationError> {
    evaluate_episode_with_moments(config, path, work, session_start, None).await
}

/// As [`evaluate_episode`], with the run's moments kept in `moments` (a folder): when
/// the episode's moments are there from an earlier run, only the detectors of `config`
/// are replayed over them ([`replay`]: the situation model must be the one that made
/// them); when not, the whole pipeline runs, keeping every moment, and saves them.
pub async fn evaluate_episode_with_moments(
    config: &Config,
    path: &Path,
    work: &Path,
    session_start: DateTime<Utc>,
    moments: Option<&Path>,
) -> Result<(Scenario, EpisodeScore), EvaluationError> {
    let scenario = Scenario::load(path)?;
    let truth = scenario_truth(&scenario, &Rig::from_config(&config.rig)?);
    let saved = moments.map(|dir| dir.join(format!("episode-{}.moments.jsonl", scenario.seed)));
    if let Some(file) = saved.as_ref().filter(|f| f.exists()) {
        let moments = replay::load_moments(file)?;
        let events = replay::replay_detectors(&config.events, &moments, work, session_start)?;
        let score = score_episode(&scenario, &truth, &events, &moments);
        return Ok((scenario, score));
    }
    let config = match saved {
        Some(_) => replay::keep_every_moment(config),
        None => config.clone(),
    };
    let db = work.join(format!("episode-{}.sqlite3", scenario.seed));
    let run = simulate(&config, path, &db, session_start)
        .await
        .map_err(|source| EvaluationError::Run {
            path: path.to_path_buf(),
            source,
        })?;
    // The store is only the run's way to hand over its moments; it is not kept.
    remove_store(&db);
    if let Some(file) = &saved {
        replay::save_moments(file, &run.moments)?;
    }
    let score = score_episode(&scenario, &truth, &run.events, &run.moments);
    Ok((scenario, score))
}

/// Removes a scratch store file with its WAL and shared-memory files.
fn remove_store(db: &Path) {
    for suffix in ["", "-wal", "-shm"] {
        let mut name = db.as_os_str().to_owned();
        name.push(suffix);
        let _ = std::fs::remove_file(PathBuf::from(name));
    }
}
