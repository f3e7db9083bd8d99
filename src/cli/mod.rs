//! Command-line commands, one file each. Every command keeps its documented form
//! (scripts and CI call them).

mod ask;
mod calibrate;
mod common;
mod eval;
mod evaluate;
mod faces;
mod progress;
mod record;
mod render;
mod scenarios;
mod serve;
mod simulate;
mod train;
mod train_live;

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
    /// Ask a stored memory a question in English (as POST /v1/ask does).
    Ask(ask::AskArgs),
    /// Run the service: cameras, pipeline, API and dashboard (default: the demo scenario).
    Serve(serve::ServeArgs),
    /// Run the whole pipeline headless on a scenario; events as JSON lines, scored against [[expect]].
    Simulate(simulate::SimulateArgs),
    /// Train a colour model from image + mask pairs, or live from a running service (--live); tuned by an ROC sweep.
    Train(Box<train::TrainArgs>),
    /// Score a colour model (or the YCrCb baseline) through the segmenter.
    Eval(eval::EvalArgs),
    /// Segment a folder of frames with a decision table; regions as JSON, ms per frame.
    Segment(segment::SegmentArgs),
    /// Record both cameras into a folder or an MCAP file that a replay source plays back.
    Record(record::RecordArgs),
    /// Draw a scenario's stereo frames and ground-truth masks into a folder.
    Render(render::RenderArgs),
    /// Generated episodes: `scenarios generate --seed S --count N --out DIR`.
    Scenarios(scenarios::ScenariosArgs),
    /// Calibrate a stereo pair from chessboard views (intrinsics, distortion, R, T), or with --table the head's pose on the table.
    Calibrate(calibrate::CalibrateArgs),
    /// The faces found in each image of a folder; last line `faces images=N with_face=M ms_per_frame=X`.
    Faces(faces::FacesArgs),
    /// Run the whole pipeline on generated episodes, scored against their ground truth; last line the summary.
    Evaluate(evaluate::EvaluateArgs),
}

/// The optional cargo features this binary was built with, for `ripley version`.
fn enabled_features() -> String {
    let features: Vec<&str> = [
        ("v4l", cfg!(feature = "v4l")),
        ("opencv", cfg!(feature = "opencv")),
    ]
    .into_iter()
    .filter_map(|(name, on)| on.then_some(name))
    .collect();
    if features.is_empty() {
        "none".into()
    } else {
        features.join(", ")
    }
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Segment(args) => segment::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Serve(args) => serve::run(args),
        Command::Ask(args) => ask::run(args),
        Command::Render(args) => render::run(args),
        Command::Scenarios(args) => scenarios::run(args),
        Command::Evaluate(args) => evaluate::run(args),
        Command::Calibrate(args) => calibrate::run(args),
        Command::Version => {
            println!(
                "ripley {} (features: {})",
                env!("CARGO_PKG_VERSION"),
                enabled_features()
            );
            Ok(())
        }
        Command::Train(args) => train::run(*args),
        Command::Eval(args) => eval::run(args),
        Command::Record(args) => record::run(args),
        Command::Faces(args) => faces::run(args),
    }
}
