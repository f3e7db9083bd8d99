//! Command-line commands, one file each. Every command keeps the form its issue fixed
//! (scripts and CI call them).

use clap::{Parser, Subcommand};

mod segment;

#[derive(Parser, Debug)]
#[command(
    name = "ripley",
    version,
    about = "Stereo eyes and an event memory for a table-top robot"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Print the version and the enabled features.
    Version,
    /// Segment a folder of frames with a decision table; regions as JSON, ms per frame.
    Segment(segment::SegmentArgs),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Segment(args) => segment::run(args),
        Command::Version => {
            println!(
                "ripley {} (features: {})",
                env!("CARGO_PKG_VERSION"),
                if cfg!(feature = "v4l") { "v4l" } else { "none" }
            );
            Ok(())
        }
    }
}
