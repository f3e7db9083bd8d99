//! `ripley ask (--db FILE | --url URL) "question"`: asks from the command line, with the
//! same grammar and answers as `POST /v1/ask`. With `--db` it reads a store file (its
//! latest moment stands for the present); with `--url` it asks a running server.

use anyhow::{Context, bail};
use ripley::ask::ask;
use ripley::frame::SessionTime;
use ripley::memory::store::Reader;
use ripley::server::TOKEN_ENV;
use ripley::server::error::ErrorBody;
use ripley::server::memory::StoreMemory;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// How long a server gets to answer one question.
const ASK_TIMEOUT: Duration = Duration::from_secs(10);

#[derive(clap::Args, Debug)]
#[command(group(clap::ArgGroup::new("memory").required(true).args(["db", "url"])))]
pub struct AskArgs {
    /// The SQLite store to ask (e.g. data/ripley.sqlite3, or `ripley simulate --db`'s file).
    #[arg(long)]
    db: Option<PathBuf>,
    /// A running server to ask (`http://127.0.0.1:8080`): POSTs to its /v1/ask. A
    /// bearer token is taken from RIPLEY_API_TOKEN when set.
    #[arg(long)]
    url: Option<String>,
    /// Print the whole reply as JSON instead of the sentence.
    #[arg(long)]
    json: bool,
    /// The question, in English ("when did my hand touch the green one").
    question: String,
}

pub fn run(args: AskArgs) -> anyhow::Result<()> {
    let reply: serde_json::Value = match (&args.db, &args.url) {
        (Some(db), None) => ask_store(db, &args.question)?,
        (None, Some(url)) => ask_server(url, &args.question)?,
        _ => bail!("give one of --db FILE or --url URL"),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&reply)?);
    } else {
        let answer = reply["answer"]
            .as_str()
            .context("the reply has no \"answer\" sentence")?;
        println!("{answer}");
    }
    Ok(())
}

fn ask_store(db: &std::path::Path, question: &str) -> anyhow::Result<serde_json::Value> {
    let reader =
        Reader::open(db).with_context(|| format!("cannot open the store {}", db.display()))?;
    let now = reader.moment_at(SessionTime(f64::MAX))?.unwrap_or_default();
    let memory = StoreMemory {
        reader: &reader,
        now: Arc::new(now),
    };
    Ok(serde_json::to_value(ask(question, &memory)?)?)
}

fn ask_server(base: &str, question: &str) -> anyhow::Result<serde_json::Value> {
    let endpoint = format!("{}/v1/ask", base.trim_end_matches('/'));
    let parsed = reqwest::Url::parse(&endpoint)
        .with_context(|| format!("--url {base}: not a URL like http://127.0.0.1:8080"))?;
    if parsed.scheme() != "http" {
        bail!(
            "--url {base}: only http:// is spoken (put a TLS proxy in front for https, and ask it over http from its host)"
        );
    }
    let runtime = super::common::runtime()?;
    runtime.block_on(async move {
        let client = reqwest::Client::builder()
            .timeout(ASK_TIMEOUT)
            .build()
            .context("cannot make an HTTP client")?;
        let mut request = client
            .post(parsed)
            .json(&serde_json::json!({ "question": question }));
        if let Some(token) = std::env::var(TOKEN_ENV)
            .ok()
            .filter(|t| !t.trim().is_empty())
        {
            request = request.bearer_auth(token);
        }
        let response = request
            .send()
            .await
            .with_context(|| format!("cannot reach the ripley server at {base} ({endpoint})"))?;
        let status = response.status();
        let body = response
            .text()
            .await
            .with_context(|| format!("{endpoint}: the reply was cut off"))?;
        if !status.is_success() {
            return Err(match serde_json::from_str::<ErrorBody>(&body) {
                Ok(e) => anyhow::anyhow!(
                    "the server answered {status}: {} ({})",
                    e.error.message,
                    e.error.code
                ),
                Err(_) => anyhow::anyhow!(
                    "the server answered {status} with a body that is not a ripley error: {}",
                    body.chars().take(200).collect::<String>()
                ),
            });
        }
        serde_json::from_str(&body)
            .with_context(|| format!("{endpoint}: the reply is not JSON: {body:.200}"))
    })
}
