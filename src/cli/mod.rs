//! Command-line commands, one file each. Every command keeps the form its issue fixed
//! (scripts and CI call them).

mod render;

use clap::{Parser, Subcommand};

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
    /// Draw a scenario's stereo frames and ground-truth masks into a folder.
    Render(render::RenderArgs),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Render(args) => render::run(args),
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
