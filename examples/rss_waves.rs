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

use anyhow::{Context, bail};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The allocator settings compared, each as the environment of the server it runs
/// in: glibc's malloc as it comes (eight arenas a core), and limited to one, two (the
/// binary's own setting, src/main.rs) and four arenas.
const VARIANTS: [(&str, &[(&str, &str)]); 4] = [
    ("glibc-default", &[("RIPLEY_MALLOC_ARENAS", "0")]),
    ("arenas-1", &[("RIPLEY_MALLOC_ARENAS", "1")]),
    ("arenas-2", &[]),
    ("arenas-4", &[("RIPLEY_MALLOC_ARENAS", "4")]),
];

struct Options {
    waves: usize,
    concurrency: usize,
    ripley: PathBuf,
}

fn options() -> anyhow::Result<Options> {
    let mut options = Options {
        waves: 8,
        concurrency: 500,
        ripley: std::env::current_exe()?
            .parent()
            .and_then(Path::parent)
            .context("the example runs from target/<profile>/examples")?
            .join("ripley"),
    };
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let value = args
            .next()
            .with_context(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--waves" => options.waves = value.parse()?,
            "--concurrency" => options.concurrency = value.parse()?,
            "--ripley" => options.ripley = value.into(),
            other => bail!("unknown option {other}"),
        }
    }
    Ok(options)
}

/// The server's resident set, MiB.
fn rss_mib(pid: u32) -> anyhow::Result<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    let kib: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .context("no VmRSS line")?
        .parse()?;
    Ok(kib / 1024.0)
}

struct Server {
    child: Child,
    base: String,
    _dir: tempfile::TempDir,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

async fn start(ripley: &Path, env: &[(&str, &str)]) -> anyhow::Result<Server> {
    let dir = tempfile::tempdir()?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let child = Command::new(ripley)
        .current_dir(&root)
        .args([
            "serve",
            "--scenario",
            "config/scenarios/demo.toml",
            "--bind",
        ])
        .arg(format!("127.0.0.1:{port}"))
        .arg("--data-dir")
        .arg(dir.path())
        .envs(env.iter().copied())
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .with_context(|| format!("{} serve", ripley.display()))?;
    let server = Server {
        child,
        base: format!("http://127.0.0.1:{port}"),
        _dir: dir,
    };
    let client = reqwest::Client::new();
    let began = Instant::now();
    while !client
        .get(format!("{}/v1/health", server.base))
        .send()
        .await
        .is_ok_and(|r| r.status().is_success())
    {
        if began.elapsed() > Duration::from_secs(30) {
            bail!("ripley serve did not come up in 30 s");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    Ok(server)
}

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
    let options = options()?;
    println!(
        "{} waves of {} concurrent clients (ask + events + scene each), RSS in MiB",
        options.waves, options.concurrency
    );
    let mut ends = Vec::new();
    for (variant, env) in VARIANTS {
        let server = start(&options.ripley, env).await?;
        let pid = server.child.id();
        // The demo's first events and the readers' first queries.
        tokio::time::sleep(Duration::from_secs(3)).await;
        let before = rss_mib(pid)?;
        let mut line = format!("{variant:>16}  before {before:6.1}  waves");
        let mut total = Tally::default();
        for _ in 0..options.waves {
            let tally = wave(&server.base, options.concurrency).await;
            total.ok += tally.ok;
            total.client_error += tally.client_error;
            total.server_error += tally.server_error;
            total.failed += tally.failed;
            line += &format!(" {:6.1}", rss_mib(pid)?);
        }
        tokio::time::sleep(Duration::from_secs(5)).await;
        let end = rss_mib(pid)?;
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
