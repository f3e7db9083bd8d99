//! `ripley serve`: the pipeline and the API (and the dashboard at `/`) until SIGINT or
//! SIGTERM; then the cameras stop taking frames, every stage finishes what reached it,
//! the store is committed, and the server closes, in that order: every event the API
//! streamed is in the store when the process exits (with 0).

use super::common::{init_logging, load_config, runtime};
use anyhow::Context;
use ripley::camera::config::SourceKind;
use ripley::pipeline::assemble::FlowMode;
use ripley::pipeline::controls::{BankControl, ModelSceneControl};
use ripley::runtime::{self, RunOptions};
use ripley::server::{self, AppState, Controls};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// How long open connections (WebSocket subscribers) get to finish after a signal.
const DRAIN: Duration = Duration::from_secs(3);

#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// Config file (default: the built-in defaults, as config/default.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Play this scenario on the synthetic cameras (overrides the config's cameras).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Listen here (overrides server.bind). Off loopback a bearer token is required.
    #[arg(long)]
    bind: Option<SocketAddr>,
    /// Keep the store under this folder (overrides storage.data_dir).
    #[arg(long)]
    data_dir: Option<PathBuf>,
    /// Read the colour models from this folder (overrides models.dir); trained models
    /// are saved there.
    #[arg(long)]
    models_dir: Option<PathBuf>,
}

async fn signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}

pub fn run(args: ServeArgs) -> anyhow::Result<()> {
    let mut config = load_config(args.config.as_deref())?;
    if let Some(s) = args.scenario {
        config.cameras.source = SourceKind::Synthetic;
        config.cameras.synthetic.scenario = Some(s);
    }
    if let Some(b) = args.bind {
        config.server.bind = b;
    }
    if let Some(d) = args.data_dir {
        config.storage.data_dir = d;
    }
    if let Some(d) = args.models_dir {
        config.models.dir = Some(d);
    }
    // The flags are checked as the file's keys were: `--scenario` changes the source, and
    // with it the frames the memory budget must hold.
    let origin = args
        .config
        .clone()
        .unwrap_or_else(|| PathBuf::from("the built-in defaults and the command line"));
    config.validate(&origin)?;
    init_logging(&config);
    runtime()?.block_on(async move {
        // Start-up checks fail fast, before any actor runs and before the store is
        // written to: the port and its exposure, then the models, the data directory
        // and the cameras (in runtime::start).
        let bind = config.server.bind;
        let listener = tokio::net::TcpListener::bind(bind).await.with_context(|| {
            format!("cannot listen on {bind} (server.bind): is the port in use?")
        })?;
        // Refused here rather than by the server, so a refused start writes nothing.
        server::auth::check_exposure(
            listener.local_addr()?,
            config.server.resolved_token().as_deref(),
        )?;
        let models = runtime::locate_config_models(&config)?;
        let pipeline = runtime::start_with_models(
            &config,
            RunOptions {
                flow: FlowMode::Live,
                store: None,
                session_start: chrono::Utc::now(),
            },
            &models,
        )
        .await
        .context("cannot start the pipeline")?;
        let controls = Controls {
            models: Some(Arc::new(BankControl {
                bank: Arc::clone(&pipeline.models),
            })),
            scene: Some(Arc::new(ModelSceneControl {
                model: Arc::clone(&pipeline.situation),
                live: pipeline.view.clone(),
            })),
            models_dir: models.dir().map(PathBuf::from),
            calibration_dir: Some(config.storage.data_dir.clone()),
        };
        let state = AppState::open(config.server.clone(), pipeline.view.clone(), controls)?;
        let addr = listener.local_addr()?;
        println!("ripley serving on http://{addr}/ (dashboard), API under /v1; Ctrl-C stops");
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let mut server = tokio::spawn(server::serve(listener, state, async move {
            let _ = stop_rx.await;
        }));
        tokio::select! {
            _ = signal() => {}
            // The server refused to start (e.g. off loopback without a token) or failed.
            ended = &mut server => {
                let committed = pipeline.shutdown().await;
                return match ended {
                    Ok(Ok(())) => committed.context("cannot commit the store"),
                    Ok(Err(e)) => Err(e.into()),
                    Err(e) => Err(anyhow::anyhow!("the server task failed: {e}")),
                };
            }
        }
        tracing::info!("stopping: no new frames; the stages finish, the store is committed");
        let committed = pipeline.shutdown().await;
        tracing::info!("pipeline stopped; closing the server");
        let _ = stop_tx.send(());
        match tokio::time::timeout(DRAIN, server).await {
            Ok(Ok(Err(e))) => tracing::error!(error = %e, "server stopped with an error"),
            Ok(_) => {}
            Err(_) => {
                tracing::warn!("open connections did not close within {DRAIN:?}; closing them")
            }
        }
        committed.context("cannot commit the store at shutdown")?;
        tracing::info!("stopped; the store is committed");
        Ok(())
    })
}
