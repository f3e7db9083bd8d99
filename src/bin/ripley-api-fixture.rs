//! A test-only API server over a store filled with generated events (the demo session
//! of `ripley::server::demo`), without the pipeline: what `scripts/schemathesis.sh`
//! and the benches talk to until `ripley serve` runs the whole thing.
//!
//! `ripley-api-fixture [--bind ADDR] [--events N] [--data-dir DIR]` prints
//! `listening on http://ADDR` once it serves, and serves until interrupted.

use chrono::Utc;
use ripley::memory::store::{Store, StoreConfig};
use ripley::pipeline::live::live_channel;
use ripley::pipeline::stats::StatsRegistry;
use ripley::pipeline::supervisor::SupervisorStatus;
use ripley::server::{AppState, Controls, ServerConfig, demo, serve};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

/// Events generated when `--events` is not given.
const DEFAULT_EVENTS: u64 = 500;
/// First draft id the fixture uses.
const FIRST_DRAFT: u64 = 1;

struct Args {
    bind: SocketAddr,
    events: u64,
    data_dir: PathBuf,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        events: DEFAULT_EVENTS,
        data_dir: std::env::temp_dir().join(format!("ripley-api-fixture-{}", std::process::id())),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--bind" => {
                let v = value()?;
                args.bind = v.parse().map_err(|e| format!("--bind {v}: {e}"))?;
            }
            "--events" => {
                let v = value()?;
                args.events = v.parse().map_err(|e| format!("--events {v}: {e}"))?;
            }
            "--data-dir" => args.data_dir = PathBuf::from(value()?),
            other => {
                return Err(format!(
                    "unknown argument '{other}' (usage: ripley-api-fixture [--bind ADDR] [--events N] [--data-dir DIR])"
                ));
            }
        }
    }
    Ok(args)
}

async fn run(args: Args) -> Result<(), String> {
    let session_start = Utc::now();
    let store_config = StoreConfig {
        data_dir: args.data_dir.clone(),
        file_name: format!("fixture-{}.sqlite3", session_start.timestamp_millis()),
        ..StoreConfig::default()
    };
    let mut store = Store::open(store_config.clone(), session_start).map_err(|e| e.to_string())?;
    let (_status, status_rx) = tokio::sync::watch::channel(SupervisorStatus::default());
    let (feed, view) = live_channel(
        StatsRegistry::default(),
        status_rx,
        session_start,
        store_config.path(),
    );
    let last_t = demo::fill(&mut store, args.events, FIRST_DRAFT).map_err(|e| e.to_string())?;
    feed.publish_moment(demo::moment(last_t));
    let config = ServerConfig {
        bind: args.bind,
        ..ServerConfig::default()
    };
    let state = AppState::open(config, view, Controls::default()).map_err(|e| e.to_string())?;
    let listener = tokio::net::TcpListener::bind(args.bind)
        .await
        .map_err(|e| format!("cannot listen on {}: {e}", args.bind))?;
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    println!("listening on http://{addr}");
    serve(listener, state, async {
        let _ = tokio::signal::ctrl_c().await;
    })
    .await
    .map_err(|e| e.to_string())?;
    drop(store);
    let _ = std::fs::remove_dir_all(&args.data_dir);
    Ok(())
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(run(args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
