//! A small server for working on the dashboard without the whole pipeline: the
//! synthetic world renders a scenario in both eyes, the real segmenter (with colour
//! models trained on the renderer's own ground-truth masks) and the real hand-endpoint
//! search find the regions and tips, and the situation model is the scenario's 3-D
//! ground truth. Only `dashboard::routes()` are served: no event API and no `/v1/ask`
//! (the page says so); `ripley serve` has those.
//!
//! `cargo run --example dashboard_fixture -- --bind 127.0.0.1:8089`

use anyhow::Context;
use chrono::Utc;
use clap::Parser;
use ripley::camera::synthetic::{
    RenderedView, Scenario, SceneState, SyntheticConfig, SyntheticWorld,
};
use ripley::frame::{CameraId, SessionTime};
use ripley::geometry::{Rig, RigConfig};
use ripley::pipeline::live::{CameraView, LiveFeed, live_channel};
use ripley::pipeline::stats::StatsRegistry;
use ripley::pipeline::supervisor::SupervisorStatus;
use ripley::situation::attributes::name_colour;
use ripley::situation::moment::{
    HandId, HandState, Moment, ObjectId, ObjectState, Presence, Shape, SizeClass,
};
use ripley::vision::colour_model::{ColourModel, DEFAULT_BINS};
use ripley::vision::decision_table::DecisionTable;
use ripley::vision::endpoint::{EndpointConfig, find_tip};
use ripley::vision::segmenter::{Segmenter, SegmenterConfig};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Frames of the scenario the colour models are trained on, spread over its length.
const TRAINING_FRAMES: u64 = 8;
/// The truth masks' classes (see the renderer).
const CLASS_HAND: u8 = ripley::camera::synthetic::render::CLASS_HAND;
const CLASS_FIRST_OBJECT: u8 = ripley::camera::synthetic::render::CLASS_FIRST_OBJECT;
/// An object with fewer truth pixels than this in both eyes is hidden (occluded).
const VISIBLE_PIXELS: usize = 40;

#[derive(Parser, Debug)]
struct Args {
    /// Address to serve on.
    #[arg(long, default_value = "127.0.0.1:8089")]
    bind: SocketAddr,
    /// The scenario to play.
    #[arg(long, default_value = "config/scenarios/demo.toml")]
    scenario: PathBuf,
    /// Stop at this scenario time instead of looping, seconds (a still scene to look at).
    #[arg(long)]
    hold_at: Option<f64>,
}

struct Eyes {
    hand: DecisionTable,
    objects: DecisionTable,
}

fn train(world: &mut SyntheticWorld, camera: CameraId) -> anyhow::Result<Eyes> {
    let mut hand = ColourModel::new(DEFAULT_BINS)?;
    let mut objects = ColourModel::new(DEFAULT_BINS)?;
    let total = world.scenario().frame_count();
    for k in 0..TRAINING_FRAMES {
        let index = k * total.saturating_sub(1) / TRAINING_FRAMES.max(1);
        let view = world.render(index)?;
        let eye = view.eye(camera);
        let (w, h, rgb) = (eye.frame.width, eye.frame.height, eye.frame.pixels());
        let is_hand: Vec<bool> = eye.classes.iter().map(|&c| c == CLASS_HAND).collect();
        let is_object: Vec<bool> = eye
            .classes
            .iter()
            .map(|&c| c >= CLASS_FIRST_OBJECT)
            .collect();
        hand.train_masked(w, h, rgb, &is_hand)?;
        objects.train_masked(w, h, rgb, &is_object)?;
    }
    Ok(Eyes {
        hand: hand.decision_table(),
        objects: objects.decision_table(),
    })
}

fn camera_view(
    segmenter: &mut Segmenter,
    endpoint: &EndpointConfig,
    eyes: &Eyes,
    eye: &RenderedView,
) -> anyhow::Result<CameraView> {
    let frame = &eye.frame;
    let hands = segmenter.segment(&eyes.hand, frame)?;
    let objects = segmenter.segment(&eyes.objects, frame)?;
    let hand_tips = hands
        .regions
        .iter()
        .filter_map(|r| find_tip(&hands, r, frame.width, frame.height, endpoint, None).ok())
        .map(|t| t.tip)
        .collect();
    Ok(CameraView {
        frame: frame.clone(),
        hand_regions: hands.regions.clone(),
        object_regions: objects.regions.clone(),
        hand_tips,
    })
}

fn moment(scenario: &Scenario, state: &SceneState, views: [&RenderedView; 2]) -> Moment {
    let t = SessionTime(state.t.0);
    let objects: Vec<ObjectState> = scenario
        .objects
        .iter()
        .zip(&state.objects)
        .enumerate()
        .map(|(i, (object, placed))| {
            let class = CLASS_FIRST_OBJECT + i as u8;
            let visible = views.iter().any(|v| v.count(class) >= VISIBLE_PIXELS);
            let guess = name_colour(object.color);
            ObjectState {
                id: ObjectId(i as u32 + 1),
                position: placed.centre,
                velocity: [0.0; 3],
                radius: object.radius(),
                mean_colour: object.color,
                colour: guess.name,
                colour_confidence: guess.confidence,
                size: SizeClass::Medium,
                shape: match object.shape.as_str() {
                    "ball" => Shape::Ball,
                    "box" => Shape::Box,
                    "cylinder" => Shape::Cylinder,
                    _ => Shape::Unknown,
                },
                presence: if visible {
                    Presence::Seen
                } else {
                    Presence::Occluded
                },
                moving: placed.held,
                first_seen: SessionTime(0.0),
                last_seen: t,
            }
        })
        .collect();
    let hands = state
        .hand
        .iter()
        .map(|pose| {
            let touching = objects
                .iter()
                .filter(|o| pose.tip.distance(o.position).0 < o.radius.0 + ripley_touch_margin())
                .map(|o| o.id)
                .collect();
            let d = pose.direction();
            HandState {
                id: HandId(1),
                tip: pose.tip,
                direction: [d.x, d.y, d.z],
                inclination: (-d.z).asin(),
                velocity: [0.0; 3],
                moving: true,
                touching,
                pointing_at: None,
                first_seen: SessionTime(0.0),
                last_seen: t,
            }
        })
        .collect();
    Moment { t, objects, hands }
}

/// The touch margin of docs/EVENTS.md's default thresholds, for the ground-truth touch.
fn ripley_touch_margin() -> f64 {
    ripley::camera::synthetic::truth::TruthThresholds::default().touch_margin
}

fn play(feed: LiveFeed, stats: StatsRegistry, args: Args) -> anyhow::Result<()> {
    let scenario = Arc::new(Scenario::load(&args.scenario)?);
    let rig = Rig::from_config(&RigConfig::default())?;
    let mut world = SyntheticWorld::new(Arc::clone(&scenario), rig, &SyntheticConfig::default());
    let eyes = [
        train(&mut world, CameraId::Left)?,
        train(&mut world, CameraId::Right)?,
    ];
    let mut segmenter = Segmenter::new(SegmenterConfig::default())?;
    let endpoint = EndpointConfig::default();
    let frames = scenario.frame_count();
    let period = Duration::from_secs_f64(1.0 / scenario.fps);
    let stage = stats.stage("fixture-render-segment");
    let last = args
        .hold_at
        .map(|t| ((t * scenario.fps).round() as u64).min(frames.saturating_sub(1)));
    let mut index = 0;
    loop {
        let started = Instant::now();
        let view = world.render(index)?;
        for (camera, eye_tables) in CameraId::BOTH.into_iter().zip(&eyes) {
            let eye = view.eye(camera);
            feed.publish_view(
                camera,
                camera_view(&mut segmenter, &endpoint, eye_tables, eye)?,
            );
        }
        feed.publish_moment(moment(&scenario, &view.state, [&view.left, &view.right]));
        stage.record(started.elapsed());
        if Some(index) == last {
            return Ok(());
        }
        index = (index + 1) % frames.max(1);
        std::thread::sleep(period.saturating_sub(started.elapsed()));
    }
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let stats = StatsRegistry::default();
    let (_status_tx, status_rx) = tokio::sync::watch::channel(SupervisorStatus::default());
    let (feed, view) = live_channel(stats.clone(), status_rx, Utc::now(), "fixture.db".into());
    let listener = tokio::net::TcpListener::bind(args.bind)
        .await
        .with_context(|| format!("binding {}", args.bind))?;
    eprintln!("dashboard fixture on http://{}", listener.local_addr()?);
    let app = ripley::dashboard::routes().with_state(view);
    let server = tokio::spawn(async move { axum::serve(listener, app).await });
    // Loops for ever, or returns once a held scene is reached (which stays served).
    tokio::task::spawn_blocking(move || play(feed, stats, args))
        .await
        .context("the player thread")??;
    server
        .await
        .context("the server task")?
        .context("serving")?;
    Ok(())
}
