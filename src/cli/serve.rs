//! `ripley serve`: the pipeline and the API (and the dashboard at `/`) until SIGINT or
//! SIGTERM; then the cameras stop taking frames, every stage finishes what reached it,
//! the store is committed, and the server closes, in that order: every event the API
//! streamed is in the store when the process exits (with 0).

use super::common::{init_logging, load_config, runtime};
use anyhow::Context;
use ripley::camera::config::SourceKind;
use ripley::config::Config;
#[cfg(not(feature = "zenoh"))]
use ripley::link::ZENOH_FEATURE_MISSING;
use ripley::link::{LinkStatus, Role};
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
    /// all (one process), eyes (cameras to stereo, publishing percepts) or memory
    /// (situation model, memory, API; subscribing): overrides link.role.
    #[arg(long)]
    role: Option<Role>,
    /// The robot's id in the key expressions (overrides link.robot).
    #[arg(long)]
    robot: Option<String>,
    /// A Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (overrides
    /// link.zenoh_listen; may be repeated).
    #[arg(long)]
    zenoh_listen: Vec<String>,
    /// A Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (overrides
    /// link.zenoh_connect; may be repeated).
    #[arg(long)]
    zenoh_connect: Vec<String>,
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
    if let Some(role) = args.role {
        config.link.role = role;
    }
    if let Some(robot) = args.robot {
        config.link.robot = robot;
    }
    if !args.zenoh_listen.is_empty() {
        config.link.zenoh_listen = args.zenoh_listen;
    }
    if !args.zenoh_connect.is_empty() {
        config.link.zenoh_connect = args.zenoh_connect;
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
        match config.link.role {
            #[cfg(feature = "zenoh")]
            Role::Eyes => split::run_eyes(&config).await,
            #[cfg(not(feature = "zenoh"))]
            Role::Eyes => anyhow::bail!(ZENOH_FEATURE_MISSING),
            role => serve_api(&config, role).await,
        }
    })
}

/// The pipeline's running part behind the API: the whole pipeline, or the memory of
/// a split one with its link.
struct Running {
    pipeline: ripley::pipeline::assemble::Pipeline,
    #[cfg(feature = "zenoh")]
    link: Option<ripley::link::zenoh::MemoryLink>,
}

impl Running {
    async fn shutdown(self) -> Result<(), ripley::memory::store::StoreError> {
        #[cfg(feature = "zenoh")]
        if let Some(link) = self.link {
            // No percepts after this: the stages drain what already came.
            link.close().await;
        }
        self.pipeline.shutdown().await
    }
}

/// `--role all` and `--role memory`: the pipeline (or its memory) and the API.
async fn serve_api(config: &Config, role: Role) -> anyhow::Result<()> {
    // Start-up checks fail fast, before any actor runs and before the store is
    // written to: the port and its exposure, then the models, the data directory
    // and the cameras (in runtime::start).
    let bind = config.server.bind;
    let listener = tokio::net::TcpListener::bind(bind)
        .await
        .with_context(|| format!("cannot listen on {bind} (server.bind): is the port in use?"))?;
    // Refused here rather than by the server, so a refused start writes nothing.
    server::auth::check_exposure(
        listener.local_addr()?,
        config.server.resolved_token().as_deref(),
    )?;
    let options = RunOptions {
        flow: FlowMode::Live,
        store: None,
        session_start: chrono::Utc::now(),
    };
    let (pipeline, models_control, models_dir) = if role == Role::Memory {
        let pipeline = runtime::start_memory(config, options)
            .await
            .context("cannot start the memory")?;
        (pipeline, None, None)
    } else {
        let models = runtime::locate_config_models(config)?;
        let pipeline = runtime::start_with_models(config, options, &models)
            .await
            .context("cannot start the pipeline")?;
        let control: Arc<dyn ripley::server::pipeline_port::ModelControl> = Arc::new(BankControl {
            bank: Arc::clone(&pipeline.models),
        });
        (pipeline, Some(control), models.dir().map(PathBuf::from))
    };
    let mut view = pipeline.view.clone();
    let link_status =
        (role == Role::Memory).then(|| Arc::new(LinkStatus::new(Role::Memory, &config.link.robot)));
    view.link = link_status.clone();
    let controls = Controls {
        models: models_control,
        scene: Some(Arc::new(ModelSceneControl {
            model: Arc::clone(&pipeline.situation),
            live: view.clone(),
        })),
        models_dir,
        calibration_dir: Some(config.storage.data_dir.clone()),
    };
    let state = AppState::open(config.server.clone(), view.clone(), controls)?;
    let addr = listener.local_addr()?;
    #[cfg(feature = "zenoh")]
    let link = match link_status {
        Some(status) => {
            Some(split::start_memory_link(config, &pipeline, view, status, &state, addr).await?)
        }
        None => None,
    };
    #[cfg(not(feature = "zenoh"))]
    let _ = link_status;
    let running = Running {
        pipeline,
        #[cfg(feature = "zenoh")]
        link,
    };
    match role {
        Role::Memory => println!(
            "ripley memory of robot {} serving on http://{addr}/ (dashboard), API under /v1; Ctrl-C stops",
            config.link.robot
        ),
        _ => println!("ripley serving on http://{addr}/ (dashboard), API under /v1; Ctrl-C stops"),
    }
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let mut server = tokio::spawn(server::serve(listener, state, async move {
        let _ = stop_rx.await;
    }));
    tokio::select! {
        _ = signal() => {}
        // The server refused to start (e.g. off loopback without a token) or failed.
        ended = &mut server => {
            let committed = running.shutdown().await;
            return match ended {
                Ok(Ok(())) => committed.context("cannot commit the store"),
                Ok(Err(e)) => Err(e.into()),
                Err(e) => Err(anyhow::anyhow!("the server task failed: {e}")),
            };
        }
    }
    tracing::info!("stopping: no new frames; the stages finish, the store is committed");
    let committed = running.shutdown().await;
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
}

/// The two sides of a split pipeline over Zenoh.
#[cfg(feature = "zenoh")]
mod split {
    use super::{Config, signal};
    use anyhow::Context;
    use ripley::link::LinkStatus;
    use ripley::link::zenoh::{AskAnswer, AskHandler, EyesLink, MemoryLink, MemorySide};
    use ripley::pipeline::assemble::Pipeline;
    use ripley::pipeline::live::LiveView;
    use ripley::runtime;
    use ripley::server::{self, AppState};
    use std::net::SocketAddr;
    use std::sync::Arc;
    use std::time::Duration;

    /// How long the eyes' last percepts get to leave at shutdown.
    const LINK_DRAIN: Duration = Duration::from_secs(1);

    /// The largest ask reply taken from the API.
    const ASK_REPLY_LIMIT: usize = 4 << 20;

    /// `--role eyes`: cameras to stereo, each pair's percepts on the link, until a
    /// signal; then the cameras stop, the stages drain, the last percepts go out.
    pub async fn run_eyes(config: &Config) -> anyhow::Result<()> {
        let session_start = chrono::Utc::now();
        let models = runtime::locate_config_models(config)?;
        let (link, sink) = EyesLink::start(&config.link, session_start)
            .await
            .context("cannot open the link to the memory")?;
        let eyes = runtime::start_eyes(config, &models, session_start, sink)
            .await
            .context("cannot start the eyes")?;
        println!(
            "ripley eyes of robot {} publishing on ripley/{}/percepts (listen {:?}, connect {:?}); Ctrl-C stops",
            config.link.robot,
            config.link.robot,
            config.link.zenoh_listen,
            config.link.zenoh_connect
        );
        signal().await;
        tracing::info!("stopping: no new frames; the stages finish, the last percepts go out");
        eyes.shutdown().await;
        link.close(LINK_DRAIN).await;
        tracing::info!("stopped");
        Ok(())
    }

    /// The memory's end of the link, its `ask` answered by the API's own router.
    pub async fn start_memory_link(
        config: &Config,
        pipeline: &Pipeline,
        view: LiveView,
        status: Arc<LinkStatus>,
        state: &AppState,
        addr: SocketAddr,
    ) -> anyhow::Result<MemoryLink> {
        let inlet = pipeline
            .percepts_inlet()
            .context("the memory's pipeline takes no percepts")?;
        let head = view
            .head
            .clone()
            .context("the memory's pipeline has no head mount")?;
        let router = server::router(state.clone(), addr)?;
        let side = MemorySide {
            inlet,
            head,
            situation: Arc::clone(&pipeline.situation),
            session_start: view.session_start,
            view,
            status,
            recorder: pipeline.recorder(),
            ask: ask_through(router, addr, config.server.resolved_token()),
        };
        MemoryLink::start(&config.link, side)
            .await
            .context("cannot open the link to the eyes")
    }

    /// Answers a query with what `POST /v1/ask` of `router` answers: the same handler,
    /// checks and JSON, errors included.
    fn ask_through(router: axum::Router, addr: SocketAddr, token: Option<String>) -> AskHandler {
        use axum::http::{Request, header};
        use tower::ServiceExt;
        Arc::new(move |body: Vec<u8>| {
            let (router, token) = (router.clone(), token.clone());
            Box::pin(async move {
                let mut request = Request::post("/v1/ask")
                    .header(header::HOST, addr.to_string())
                    .header(header::CONTENT_TYPE, "application/json");
                if let Some(token) = token {
                    request = request.header(header::AUTHORIZATION, format!("Bearer {token}"));
                }
                let answer = async {
                    let request = request.body(axum::body::Body::from(body))?;
                    let response = router.oneshot(request).await?;
                    let ok = response.status().is_success();
                    let body = axum::body::to_bytes(response.into_body(), ASK_REPLY_LIMIT).await?;
                    anyhow::Ok(AskAnswer {
                        ok,
                        body: body.to_vec(),
                    })
                };
                answer.await.unwrap_or_else(|e| AskAnswer {
                    ok: false,
                    body:
                        serde_json::json!({"error": {"code": "internal", "message": e.to_string()}})
                            .to_string()
                            .into_bytes(),
                })
            })
        })
    }
}
