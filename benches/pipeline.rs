//! The whole actor pipeline's speed: the actors of `ripley serve` and
//! `ripley simulate` (built by `runtime::start_with_source`, so the same stages, flow
//! and store), fed stereo pairs of the synthetic demo rendered beforehand and held in
//! memory, so the renderer's cost is out of the figures.
//!
//! Runs, one after the other, printed as they finish:
//! 1. **Baseline**: segmentation alone of the same frames on one thread (both
//!    classes, both eyes: the work every pair needs at the least).
//! 2. **Throughput**: lossless flow (as `simulate`, every stage on), frames as fast as
//!    the pipeline takes them; stereo pairs a second through to the memory stage
//!    (target ≥ 300).
//! 3. **Latency**, five paced runs: live flow (as `serve`: latest wins), the cameras
//!    paced at 30 fps; capture-to-event latency p50/p99 (target p99 ≤ 5 ms) — the
//!    `pipeline` stage's figure, from a frame leaving its camera to its pair's moment
//!    stored and its events published — and RSS at the start and the end. The runs
//!    differ only in what runs beside the hot path: neither the face stage nor the hull
//!    stage, faces only, the hull only, both, and neither again (the two runs with
//!    neither say how far the figure moves by itself on this machine: the noise). The
//!    summary gives each p99 as a ratio of the first run's, the carving's own cost per
//!    object view and the face detector's per look, each beside the segmenter's per
//!    frame.
//!
//! Every stage's figures (rate, p50/p99 latency, drops) are printed after each run.
//!
//! Environment (all optional):
//! * `RIPLEY_BENCH_FRAMES` — distinct pairs rendered and held in memory (64; 2 MB each),
//!   spread over the demo and played in a loop;
//! * `RIPLEY_BENCH_PAIRS` — pairs in the throughput run (3000);
//! * `RIPLEY_BENCH_SECONDS` — length of the paced run (20; 600 for the 10-minute
//!   memory check);
//! * `RIPLEY_BENCH_FPS` — the paced rate (30).
//!
//! `cargo bench --bench pipeline` (docs/BENCHMARKS.md).

use ripley::camera::synthetic::{Scenario, SyntheticWorld};
use ripley::camera::{CameraError, CameraSource};
use ripley::config::Config;
use ripley::frame::{CameraId, Frame, SessionTime};
use ripley::geometry::Rig;
use ripley::memory::store::StoreConfig;
use ripley::pipeline::assemble::{FlowMode, Pipeline, names};
use ripley::pipeline::camera_actor::SourceFactory;
use ripley::pipeline::stages::face::FACE_DETECTOR;
use ripley::pipeline::stages::hull::{HULL_CARVER, HULL_CARVING};
use ripley::pipeline::stats::StageSnapshot;
use ripley::runtime::{self, RunOptions};
use ripley::vision::colour_model::ColourClass;
use ripley::vision::segmenter::{Segmentation, Segmenter};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

const TARGET_PAIRS_PER_S: f64 = 300.0;
const TARGET_P99_MS: f64 = 5.0;
/// Segmentation baseline: passes over the held frames (after one untimed pass).
const BASELINE_PASSES: usize = 5;
/// How long the paced run waits after its cameras end for the last pairs to drain.
const DRAIN: Duration = Duration::from_millis(200);

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    match std::env::var(name) {
        Ok(v) => v
            .parse()
            .unwrap_or_else(|_| panic!("{name}={v} is not a valid value")),
        Err(_) => default,
    }
}

/// Resident set size of this process, MiB (VmRSS of /proc/self/status).
fn rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kib| kib / 1024.0)
}

/// A camera that plays frames held in memory in a loop: `count` frames, stamped
/// `seq / fps`, paced in real time from `paced_from` if given (set by whichever eye
/// asks for its first frame: a clock started before the pipeline was up would make
/// the first frames overdue and drop them). The pixels are shared (`Arc`), so a
/// frame costs no copy.
struct MemorySource {
    camera: CameraId,
    frames: Arc<Vec<Frame>>,
    next: u64,
    count: u64,
    fps: f64,
    paced_from: Option<Arc<OnceLock<Instant>>>,
}

impl CameraSource for MemorySource {
    fn camera(&self) -> CameraId {
        self.camera
    }

    fn describe(&self) -> String {
        format!("memory: {} pre-rendered frames", self.frames.len())
    }

    fn next_frame(&mut self) -> Result<Option<Frame>, CameraError> {
        if self.next >= self.count || self.frames.is_empty() {
            return Ok(None);
        }
        let captured_at = SessionTime(self.next as f64 / self.fps);
        if let Some(start) = &self.paced_from {
            let due = *start.get_or_init(Instant::now) + Duration::from_secs_f64(captured_at.0);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        let held = &self.frames[(self.next % self.frames.len() as u64) as usize];
        let frame = Frame::new(
            self.camera,
            self.next,
            captured_at,
            held.width,
            held.height,
            held.shared_pixels(),
        )
        .map_err(|e| CameraError::BadFrame {
            camera: self.camera,
            fault: e.into(),
        })?;
        self.next += 1;
        Ok(Some(frame))
    }
}

/// Both eyes' frames, rendered once.
struct Held {
    left: Arc<Vec<Frame>>,
    right: Arc<Vec<Frame>>,
}

impl Held {
    fn source_factory(&self, count: u64, fps: f64, paced: bool) -> SourceFactory {
        let (left, right) = (Arc::clone(&self.left), Arc::clone(&self.right));
        // One start instant for both eyes, so their frames are due together.
        let paced_from = paced.then(|| Arc::new(OnceLock::new()));
        Arc::new(move |camera| {
            let frames = match camera {
                CameraId::Left => Arc::clone(&left),
                CameraId::Right => Arc::clone(&right),
            };
            Ok(Box::new(MemorySource {
                camera,
                frames,
                next: 0,
                count,
                fps,
                paced_from: paced_from.clone(),
            }) as Box<dyn CameraSource>)
        })
    }
}

fn render_demo(config: &Config, pairs: u64) -> Held {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/scenarios/demo.toml");
    let scenario = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let rig = Rig::from_config(&config.rig).unwrap_or_else(|e| panic!("{e}"));
    let total = scenario.frame_count();
    let mut world = SyntheticWorld::new(Arc::new(scenario), rig, &config.cameras.synthetic);
    let (mut left, mut right) = (Vec::new(), Vec::new());
    for k in 0..pairs {
        let view = world
            .render(k * total / pairs.max(1))
            .unwrap_or_else(|e| panic!("{e}"));
        left.push(view.left.frame);
        right.push(view.right.frame);
    }
    Held {
        left: Arc::new(left),
        right: Arc::new(right),
    }
}

fn print_stages(stages: &[StageSnapshot]) {
    println!(
        "  {:<16} {:>9} {:>8} {:>9} {:>9} {:>9}",
        "stage", "processed", "dropped", "rate_hz", "p50_ms", "p99_ms"
    );
    for s in stages {
        println!(
            "  {:<16} {:>9} {:>8} {:>9.1} {:>9.3} {:>9.3}",
            s.stage, s.processed, s.dropped, s.rate_hz, s.latency_p50_ms, s.latency_p99_ms
        );
    }
}

fn find<'a>(stages: &'a [StageSnapshot], name: &str) -> Option<&'a StageSnapshot> {
    stages.iter().find(|s| s.stage == name)
}

/// The hull's figures (the objects' voxel models, off the hot path): per object view
/// carved (the votes and three solid fits) and per pair the carver took.
fn print_hull(stages: &[StageSnapshot]) {
    if let (Some(carving), Some(carver)) = (find(stages, HULL_CARVING), find(stages, HULL_CARVER)) {
        println!(
            "hull (off the hot path): {} object views carved, p50 {:.2} ms, p99 {:.2} ms each; {} pairs taken (p50 {:.3} ms, p99 {:.2} ms), {} skipped while carving",
            carving.processed,
            carving.latency_p50_ms,
            carving.latency_p99_ms,
            carver.processed,
            carver.latency_p50_ms,
            carver.latency_p99_ms,
            find(stages, names::HULL).map_or(0, |h| h.dropped),
        );
    }
}

fn pipeline_stage(stages: &[StageSnapshot]) -> Option<&StageSnapshot> {
    find(stages, names::PIPELINE)
}

/// Segmentation alone: both classes of both eyes of every held pair, one thread.
fn baseline(config: &Config, held: &Held) -> f64 {
    let models = runtime::locate_config_models(config)
        .and_then(|location| runtime::load_models(&location))
        .unwrap_or_else(|e| panic!("{e}"));
    let mut segmenter = Segmenter::new(config.segmenter.clone()).unwrap_or_else(|e| panic!("{e}"));
    let mut out = Segmentation::default();
    let mut pass = |frames: &[Frame]| {
        for frame in frames {
            for class in [ColourClass::Hand, ColourClass::Objects] {
                let table = models
                    .get(frame.camera, class)
                    .unwrap_or_else(|| panic!("no {class:?} model"));
                segmenter
                    .segment_into(&table, frame.width, frame.height, frame.pixels(), &mut out)
                    .unwrap_or_else(|e| panic!("{e}"));
                std::hint::black_box(&out);
            }
        }
    };
    pass(&held.left);
    let started = Instant::now();
    for _ in 0..BASELINE_PASSES {
        pass(&held.left);
        pass(&held.right);
    }
    let pairs = (BASELINE_PASSES * held.left.len()) as f64;
    pairs / started.elapsed().as_secs_f64()
}

/// Starts the pipeline of `config` on `open_source` with a fresh store in `dir`.
async fn start(
    config: &Config,
    flow: FlowMode,
    open_source: SourceFactory,
    dir: &Path,
) -> Pipeline {
    let store = StoreConfig {
        data_dir: dir.to_path_buf(),
        file_name: format!("bench-{flow:?}.sqlite3"),
        ..config.storage.clone()
    };
    runtime::start_with_source(
        config,
        RunOptions {
            flow,
            store: Some(store),
            session_start: chrono::Utc::now(),
        },
        open_source,
    )
    .await
    .unwrap_or_else(|e| panic!("{e}"))
}

/// Counts the events the pipeline publishes (a pipeline that detects nothing is not
/// doing the work it would do for real).
fn count_events(pipeline: &Pipeline) -> Arc<AtomicU64> {
    let count = Arc::new(AtomicU64::new(0));
    let mut rx = pipeline.view.events.subscribe();
    let counter = Arc::clone(&count);
    tokio::spawn(async move {
        loop {
            match rx.recv().await {
                Ok(_) => {
                    counter.fetch_add(1, Ordering::Relaxed);
                }
                Err(tokio::sync::broadcast::error::RecvError::Lagged(n)) => {
                    counter.fetch_add(n, Ordering::Relaxed);
                }
                Err(tokio::sync::broadcast::error::RecvError::Closed) => return,
            }
        }
    });
    count
}

async fn throughput(config: &Config, held: &Held, pairs: u64, fps: f64, dir: &Path) -> f64 {
    let started = Instant::now();
    let pipeline = start(
        config,
        FlowMode::Lossless,
        held.source_factory(pairs, fps, false),
        dir,
    )
    .await;
    let events = count_events(&pipeline);
    pipeline.finished().await;
    let elapsed = started.elapsed().as_secs_f64();
    let stages = pipeline.view.stats.snapshot();
    let done = pipeline_stage(&stages).map_or(0, |s| s.processed);
    let rate = done as f64 / elapsed;
    println!(
        "throughput (lossless, as fast as it goes): {done} of {pairs} pairs in {elapsed:.2} s = {rate:.0} pairs/s (target >= {TARGET_PAIRS_PER_S}), {} events",
        events.load(Ordering::Relaxed)
    );
    print_stages(&stages);
    print_hull(&stages);
    pipeline.shutdown().await.expect("the store commits");
    rate
}

/// What beside the hot path a paced run has on.
#[derive(Clone, Copy)]
struct Beside {
    faces: bool,
    hull: bool,
}

impl Beside {
    fn describe(self) -> &'static str {
        match (self.faces, self.hull) {
            (false, false) => "neither",
            (true, false) => "faces",
            (false, true) => "hull",
            (true, true) => "faces + hull",
        }
    }
}

/// One paced run's figures.
struct Paced {
    beside: Beside,
    p50_ms: f64,
    p99_ms: f64,
    stages: Vec<StageSnapshot>,
}

/// The paced run with `beside` on.
async fn latency(
    config: &Config,
    beside: Beside,
    held: &Held,
    seconds: f64,
    fps: f64,
    dir: &Path,
) -> Paced {
    let mut config = config.clone();
    config.faces.enabled = beside.faces;
    config.shape.enabled = beside.hull;
    let config = &config;
    let pairs = (seconds * fps).round() as u64;
    let rss_start = rss_mib();
    let pipeline = start(
        config,
        FlowMode::Live,
        held.source_factory(pairs, fps, true),
        dir,
    )
    .await;
    let events = count_events(&pipeline);
    println!(
        "paced run, beside the hot path: {}; {pairs} pairs at {fps} fps ({seconds} s); RSS at start {rss_start:.1} MiB",
        beside.describe()
    );
    // A line every tenth of the run: RSS and the latency so far, to see it stay flat.
    let report_every = Duration::from_secs_f64((seconds / 10.0).max(1.0));
    let started = Instant::now();
    loop {
        tokio::select! {
            () = pipeline.finished() => break,
            () = tokio::time::sleep(report_every) => {
                let stages = pipeline.view.stats.snapshot();
                if let Some(p) = pipeline_stage(&stages) {
                    println!(
                        "  t={:>5.0} s  RSS {:.1} MiB  pairs {}  p50 {:.3} ms  p99 {:.3} ms",
                        started.elapsed().as_secs_f64(), rss_mib(), p.processed,
                        p.latency_p50_ms, p.latency_p99_ms
                    );
                }
            }
        }
    }
    tokio::time::sleep(DRAIN).await;
    let stages = pipeline.view.stats.snapshot();
    let rss_end = rss_mib();
    let (p50_ms, p99_ms) = pipeline_stage(&stages).map_or((f64::NAN, f64::NAN), |p| {
        (p.latency_p50_ms, p.latency_p99_ms)
    });
    if let Some(p) = pipeline_stage(&stages) {
        println!(
            "latency (live, paced {fps} fps, beside: {}): capture to event p50 {:.3} ms, p99 {:.3} ms (target p99 <= {TARGET_P99_MS}; over the last {} pairs), {} pairs, {} events; RSS start {rss_start:.1} MiB, end {rss_end:.1} MiB",
            beside.describe(),
            p.latency_p50_ms,
            p.latency_p99_ms,
            p.processed.min(2048),
            p.processed,
            events.load(Ordering::Relaxed)
        );
    }
    print_stages(&stages);
    print_hull(&stages);
    pipeline.shutdown().await.expect("the store commits");
    Paced {
        beside,
        p50_ms,
        p99_ms,
        stages,
    }
}

/// The paced runs side by side: each p99 against the first run's (nothing beside the
/// hot path), and the off-path work's own cost against the segmenter's.
fn print_summary(runs: &[Paced]) {
    let Some(alone) = runs.first() else { return };
    println!(
        "capture to event, paced, by what runs beside the hot path (one run each, in this order):"
    );
    println!(
        "  {:<14} {:>8} {:>8} {:>10}",
        "beside", "p50_ms", "p99_ms", "p99/first"
    );
    for run in runs {
        println!(
            "  {:<14} {:>8.3} {:>8.3} {:>10.2}",
            run.beside.describe(),
            run.p50_ms,
            run.p99_ms,
            run.p99_ms / alone.p99_ms
        );
    }
    // The segmenter's time per frame (both models), in the run with both beside it.
    let Some(both) = runs.iter().find(|r| r.beside.faces && r.beside.hull) else {
        return;
    };
    let segmenter = find(
        &both.stages,
        &names::segmenter(ripley::frame::CameraId::Left),
    )
    .map_or(f64::NAN, |s| s.latency_p50_ms);
    if let Some(carving) = find(&both.stages, HULL_CARVING) {
        println!(
            "hull carving, per object view (votes + 3 solid fits): p50 {:.2} ms, p99 {:.2} ms over {} views = {:.0}x / {:.0}x the segmenter's p50 per frame ({segmenter:.3} ms)",
            carving.latency_p50_ms,
            carving.latency_p99_ms,
            carving.processed,
            carving.latency_p50_ms / segmenter,
            carving.latency_p99_ms / segmenter,
        );
    }
    if let Some(faces) = find(&both.stages, FACE_DETECTOR) {
        println!(
            "face detector, per look (a stereo pair): p50 {:.2} ms, p99 {:.2} ms over {} looks = {:.0}x / {:.0}x the segmenter's p50 per frame",
            faces.latency_p50_ms,
            faces.latency_p99_ms,
            faces.processed,
            faces.latency_p50_ms / segmenter,
            faces.latency_p99_ms / segmenter,
        );
    }
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument is not supported (one bench).
    let frames: u64 = env_or("RIPLEY_BENCH_FRAMES", 64);
    let pairs: u64 = env_or("RIPLEY_BENCH_PAIRS", 3000);
    let seconds: f64 = env_or("RIPLEY_BENCH_SECONDS", 20.0);
    let fps: f64 = env_or("RIPLEY_BENCH_FPS", 30.0);
    let mut config = Config::default();
    config.models.dir = Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/models"));
    let rendering = Instant::now();
    let held = render_demo(&config, frames);
    println!(
        "held {frames} demo pairs in memory ({:.1} s to render); RSS {:.1} MiB",
        rendering.elapsed().as_secs_f64(),
        rss_mib()
    );
    let base = baseline(&config, &held);
    println!("baseline: segmentation alone (2 classes x 2 eyes, 1 thread): {base:.0} pairs/s");
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("temp dir: {e}"));
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap_or_else(|e| panic!("tokio: {e}"));
    runtime.block_on(async {
        let rate = throughput(&config, &held, pairs, fps, dir.path()).await;
        println!(
            "pipeline / segmentation alone = {:.2} (the pipeline has 2 cores, the baseline 1)",
            rate / base
        );
        let mut runs = Vec::new();
        for (faces, hull) in [
            (false, false),
            (true, false),
            (false, true),
            (true, true),
            (false, false),
        ] {
            let beside = Beside { faces, hull };
            runs.push(latency(&config, beside, &held, seconds, fps, dir.path()).await);
        }
        print_summary(&runs);
    });
}
