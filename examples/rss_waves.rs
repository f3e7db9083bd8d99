//! RSS of a real `ripley serve` (the demo scenario) under waves of concurrent API
//! requests, for several settings of glibc's malloc arenas in the same run (the
//! binary takes `RIPLEY_MALLOC_ARENAS`, src/main.rs). Figures in docs/BENCHMARKS.md.
//!
//! ```text
//! cargo build --bin ripley --example rss_waves
//! target/debug/examples/rss_waves [--waves 8] [--concurrency 500] [--ripley PATH]
//! ```
//!
//! A wave is `concurrency` clients at once, each asking a question (`POST /v1/ask`),
//! listing events (`GET /v1/events`) and reading the scene (`GET /v1/scene`). RSS is
//! the server's VmRSS (/proc/PID/status) before the first wave, after each wave, and
//! after a quiet settle at the end.

mod support;

use std::time::Duration;
use support::{Flags, Server};

/// The allocator settings compared, each as the environment of the server it runs
/// in: glibc's malloc as it comes (eight arenas a core), and limited to one (the
/// binary's own setting, src/main.rs), two and four arenas.
const VARIANTS: [(&str, &[(&str, &str)]); 4] = [
    ("glibc-default", &[("RIPLEY_MALLOC_ARENAS", "0")]),
    ("arenas-1", &[]),
    ("arenas-2", &[("RIPLEY_MALLOC_ARENAS", "2")]),
    ("arenas-4", &[("RIPLEY_MALLOC_ARENAS", "4")]),
];

/// Answers by class: (2xx, 4xx, 5xx, transport errors).
#[derive(Default, Debug, Clone, Copy)]
struct Tally {
    ok: usize,
    client_error: usize,
    server_error: usize,
    failed: usize,
}

async fn wave(base: &str, concurrency: usize) -> Tally {
    let client = reqwest::Client::new();
    let tasks: Vec<_> = (0..concurrency)
        .map(|i| {
            let (client, base) = (client.clone(), base.to_owned());
            tokio::spawn(async move {
                let question = ["where is the green ball?", "what did I touch?"][i % 2];
                [
                    client
                        .post(format!("{base}/v1/ask"))
                        .json(&serde_json::json!({ "question": question }))
                        .send()
                        .await,
                    client
                        .get(format!("{base}/v1/events?limit=100"))
                        .send()
                        .await,
                    client.get(format!("{base}/v1/scene")).send().await,
                ]
                .map(|r| r.map(|r| r.status().as_u16()))
            })
        })
        .collect();
    let mut tally = Tally::default();
    for task in tasks {
        let Ok(answers) = task.await else {
            tally.failed += 3;
            continue;
        };
        for answer in answers {
            match answer {
                Ok(200..=299) => tally.ok += 1,
                Ok(400..=499) => tally.client_error += 1,
                Ok(500..=599) => tally.server_error += 1,
                _ => tally.failed += 1,
            }
        }
    }
    tally
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let flags = Flags::parse()?;
    let known = ["--waves", "--concurrency"];
    let waves = flags.count("--waves", 8, &known)?;
    let concurrency = flags.count("--concurrency", 500, &known)?;
    println!(
        "{} waves of {} concurrent clients (ask + events + scene each), RSS in MiB",
        waves, concurrency
    );
    let mut ends = Vec::new();
    for (variant, env) in VARIANTS {
        let dir = tempfile::tempdir()?;
        let server = Server::start(&flags.ripley, dir.path(), env, None).await?;
        // The demo's first events and the readers' first queries.
        tokio::time::sleep(Duration::from_secs(3)).await;
        let before = server.rss_mib()?;
        let mut line = format!("{variant:>16}  before {before:6.1}  waves");
        let mut total = Tally::default();
        for _ in 0..waves {
            let tally = wave(&server.base(), concurrency).await;
            total.ok += tally.ok;
            total.client_error += tally.client_error;
            total.server_error += tally.server_error;
            total.failed += tally.failed;
            line += &format!(" {:6.1}", server.rss_mib()?);
        }
        tokio::time::sleep(Duration::from_secs(5)).await;
        let end = server.rss_mib()?;
        line += &format!(
            "  end {end:6.1}  (x{:.2} of before; answers 2xx {} 4xx {} 5xx {} failed {})",
            end / before,
            total.ok,
            total.client_error,
            total.server_error,
            total.failed
        );
        println!("{line}");
        ends.push((variant, before, end));
    }
    if let Some(&(first, first_before, first_end)) = ends.first() {
        for &(variant, before, end) in &ends[1..] {
            println!(
                "{variant} / {first}: end x{:.2}; growth {:.1} vs {:.1} MiB",
                end / first_end,
                end - before,
                first_end - first_before
            );
        }
    }
    Ok(())
}
