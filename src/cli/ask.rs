//! `ripley ask --db FILE "question"`: asks a stored memory from the command line (the
//! same grammar and answers as `POST /v1/ask`); the store's latest moment stands for
//! the present.

use anyhow::Context;
use ripley::ask::ask;
use ripley::frame::SessionTime;
use ripley::memory::store::Reader;
use ripley::server::memory::StoreMemory;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(clap::Args, Debug)]
pub struct AskArgs {
    /// The SQLite store to ask (e.g. data/ripley.sqlite3, or `ripley simulate --db`'s file).
    #[arg(long)]
    db: PathBuf,
    /// Print the whole reply as JSON instead of the sentence.
    #[arg(long)]
    json: bool,
    /// The question, in English ("when did my hand touch the green one").
    question: String,
}

pub fn run(args: AskArgs) -> anyhow::Result<()> {
    let reader = Reader::open(&args.db)
        .with_context(|| format!("cannot open the store {}", args.db.display()))?;
    let now = reader.moment_at(SessionTime(f64::MAX))?.unwrap_or_default();
    let memory = StoreMemory {
        reader: &reader,
        now: Arc::new(now),
    };
    let reply = ask(&args.question, &memory)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&reply)?);
    } else {
        println!("{}", reply.answer);
    }
    Ok(())
}
