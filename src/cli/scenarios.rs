//! `ripley scenarios generate`: episodes sampled from the grammar of table-top actions
//! (`camera::synthetic::generator`), written as scenario files. `ripley scenarios
//! truth`: the events a scenario's geometry implies by the physical definitions of
//! docs/EVENTS.md, written as `[[expect]]` entries to paste into the file.

use super::common::load_config;
use anyhow::Context;
use ripley::camera::synthetic::Scenario;
use ripley::camera::synthetic::generator::write_episodes;
use ripley::camera::synthetic::truth::{expectations_toml, scenario_truth};
use ripley::geometry::Rig;
use ripley::memory::event::EventKind;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct ScenariosArgs {
    #[command(subcommand)]
    command: ScenariosCommand,
}

#[derive(clap::Subcommand, Debug)]
enum ScenariosCommand {
    /// Write N generated episodes, seeds S, S+1, …, as `episode-<seed>.toml` into a folder.
    Generate(GenerateArgs),
    /// Print the events a scenario's geometry implies (docs/EVENTS.md, "Ground truth")
    /// as `[[expect]]` entries, seen through the configured rig.
    Truth(TruthArgs),
}

#[derive(clap::Args, Debug)]
struct TruthArgs {
    /// The scenario file.
    scenario: PathBuf,
    /// Only these kinds, comma-separated (e.g. touch_start,touch_end); all when absent.
    #[arg(long, value_delimiter = ',')]
    kinds: Vec<EventKind>,
    /// Config file whose `[rig]` sees the scene (default: the built-in defaults).
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
struct GenerateArgs {
    /// The first episode's seed.
    #[arg(long)]
    seed: u64,
    /// How many episodes.
    #[arg(long)]
    count: usize,
    /// The folder to write them into (made if missing).
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: ScenariosArgs) -> anyhow::Result<()> {
    match args.command {
        ScenariosCommand::Generate(g) => {
            let paths = write_episodes(&g.out, g.seed, g.count)
                .with_context(|| format!("generating into {}", g.out.display()))?;
            println!(
                "generated {} episodes (seeds {}..{}) into {}",
                paths.len(),
                g.seed,
                g.seed.saturating_add(g.count as u64),
                g.out.display()
            );
            Ok(())
        }
        ScenariosCommand::Truth(t) => {
            let config = load_config(t.config.as_deref())?;
            let scenario = Scenario::load(&t.scenario)?;
            let events = scenario_truth(&scenario, &Rig::from_config(&config.rig)?);
            println!(
                "# {}: the geometry's events (docs/EVENTS.md, \"Ground truth\")\n",
                scenario.name
            );
            print!("{}", expectations_toml(&scenario, &events, &t.kinds));
            Ok(())
        }
    }
}
