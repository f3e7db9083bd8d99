//! `ripley scenarios generate`: episodes sampled from the grammar of table-top actions
//! (`camera::synthetic::generator`), written as scenario files.

use anyhow::Context;
use ripley::camera::synthetic::generator::write_episodes;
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
    }
}
