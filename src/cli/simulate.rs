//! `ripley simulate`: the whole actor pipeline on the synthetic world, headless, as fast
//! as it goes, deterministic; events as JSON lines and, with `[[expect]]`, the score.

use super::common::{init_logging, load_config, runtime};
use anyhow::Context;
use chrono::{DateTime, Utc};
use ripley::camera::synthetic::Scenario;
use ripley::simulation::{score, simulate};
use std::io::Write;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct SimulateArgs {
    /// The scenario to play (config/scenarios/*.toml).
    #[arg(long)]
    scenario: PathBuf,
    /// Keep the store in this SQLite file (default: a temporary file, removed after).
    #[arg(long)]
    db: Option<PathBuf>,
    /// Write one JSON object per event here.
    #[arg(long)]
    events_out: PathBuf,
    /// Config file (default: the built-in defaults, as config/default.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Wall-clock time of the scenario's start, RFC 3339 (default: now). Fix it for
    /// byte-identical output across runs.
    #[arg(long)]
    start: Option<String>,
}

pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    let config = load_config(args.config.as_deref())?;
    init_logging(&config);
    let scenario = Scenario::load(&args.scenario)?;
    let start: DateTime<Utc> = match &args.start {
        Some(s) => DateTime::parse_from_rfc3339(s)
            .with_context(|| format!("--start {s}: not an RFC 3339 time"))?
            .with_timezone(&Utc),
        None => Utc::now(),
    };
    let temp = tempfile::tempdir().context("cannot make a temporary directory")?;
    let db = args
        .db
        .clone()
        .unwrap_or_else(|| temp.path().join("simulate.sqlite3"));
    let run = runtime()?.block_on(simulate(&config, &args.scenario, &db, start))?;
    let mut out = std::io::BufWriter::new(
        std::fs::File::create(&args.events_out)
            .with_context(|| format!("cannot create {}", args.events_out.display()))?,
    );
    for e in &run.events {
        serde_json::to_writer(&mut out, e)?;
        out.write_all(b"\n")?;
    }
    out.flush()?;
    let frames = run
        .stages
        .iter()
        .find(|s| s.stage == "pipeline")
        .map_or(0, |s| s.processed);
    println!(
        "scenario {}: {} stereo pairs, {} events -> {}",
        scenario.name,
        frames,
        run.events.len(),
        args.events_out.display()
    );
    if !scenario.expect.is_empty() {
        let s = score(&scenario, &run.events);
        for m in &s.missed {
            println!("missed: {m}");
        }
        for m in &s.spurious {
            println!("spurious: {m}");
        }
        println!(
            "events precision={:.3} recall={:.3} timing_error_s={:.3}",
            s.precision, s.recall, s.timing_error_s
        );
    }
    Ok(())
}
