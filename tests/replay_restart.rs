//! A replay eye that fails and is restarted by the supervisor rejoins the other eye in
//! step: the real pipeline, live, on a recording played at its recorded pace through
//! `runtime::source_factory`; the left eye's source fails once part-way through.

use ripley::camera::record::{RecordOptions, Recorder};
use ripley::camera::{CameraError, CameraSource};
use ripley::config::Config;
use ripley::frame::{CameraId, Frame, SessionTime};
use ripley::memory::store::StoreConfig;
use ripley::pipeline::assemble::FlowMode;
use ripley::pipeline::camera_actor::SourceFactory;
use ripley::runtime::{self, RunOptions};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const PAIRS: u64 = 75;
const FPS: f64 = 30.0;
/// The left eye fails when asked for its frame after this many.
const FAIL_AFTER: usize = 30;
/// Both eyes deliver a pair's frames within this of each other when in step (a few
/// frame periods: the machine is shared; out of step is a second or more).
const IN_STEP: Duration = Duration::from_millis(150);

fn write_recording(dir: &Path, config: &Config) {
    let rig = &config.rig;
    let mut recorder = Recorder::create(
        dir,
        rig,
        ["left".into(), "right".into()],
        serde_json::Value::Null,
        RecordOptions::default(),
    )
    .expect("recorder");
    for seq in 0..PAIRS {
        for camera in CameraId::BOTH {
            // A navy table: nothing for the colour models to find.
            let pixels = [20u8, 30, 90].repeat((rig.width * rig.height) as usize);
            let t = SessionTime(seq as f64 / FPS);
            recorder
                .write(&Frame::new(camera, seq, t, rig.width, rig.height, pixels).expect("frame"))
                .expect("write");
        }
    }
    recorder.finish(0).expect("finish");
}

/// What the sources delivered: camera, pair number, when.
type Deliveries = Arc<Mutex<Vec<(CameraId, u64, Instant)>>>;

/// A source that notes what it delivers, and (left, once) fails part-way.
struct Watched {
    inner: Box<dyn CameraSource>,
    log: Deliveries,
    delivered: usize,
    fail: Option<Arc<AtomicBool>>,
}

impl CameraSource for Watched {
    fn camera(&self) -> CameraId {
        self.inner.camera()
    }

    fn describe(&self) -> String {
        self.inner.describe()
    }

    fn next_frame(&mut self) -> Result<Option<Frame>, CameraError> {
        if self.delivered == FAIL_AFTER
            && let Some(fail) = &self.fail
            && !fail.swap(true, Ordering::AcqRel)
        {
            return Err(CameraError::Disconnected {
                camera: self.camera(),
                source_name: "test".into(),
                reason: "unplugged for the test".into(),
            });
        }
        let frame = self.inner.next_frame()?;
        if let Some(f) = &frame {
            self.delivered += 1;
            self.log.lock().unwrap_or_else(|p| p.into_inner()).push((
                f.camera,
                f.seq,
                Instant::now(),
            ));
        }
        Ok(frame)
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_restarted_replay_eye_rejoins_the_other_in_step() {
    let work = tempfile::tempdir().expect("work dir");
    let text = format!(
        "[cameras]\nsource = \"replay\"\n[cameras.replay]\ndir = \"recording\"\n\
         speed = \"recorded\"\n[rig]\nwidth = 96\nheight = 64\n[supervision]\n\
         initial_backoff_ms = 100\n[models]\ndir = {:?}\n",
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config/models")
            .display()
            .to_string()
    );
    let config_path = work.path().join("ripley.toml");
    let config = Config::parse(&config_path, &text, Vec::new()).expect("config");
    // `dir = "recording"` is taken from the config file's folder.
    assert_eq!(config.cameras.replay.dir, work.path().join("recording"));
    write_recording(&config.cameras.replay.dir, &config);

    let clock = ripley::camera::clock::SessionClock::start_now();
    let open = runtime::source_factory(&config, FlowMode::Live, clock).expect("factory");
    let log: Deliveries = Arc::default();
    let opened = Arc::new(AtomicUsize::new(0));
    let failed_once = Arc::new(AtomicBool::new(false));
    let watched: SourceFactory = {
        let (log, opened, failed_once) = (log.clone(), opened.clone(), failed_once.clone());
        Arc::new(move |camera| {
            if camera == CameraId::Left {
                opened.fetch_add(1, Ordering::AcqRel);
            }
            Ok(Box::new(Watched {
                inner: open(camera)?,
                log: log.clone(),
                delivered: 0,
                fail: (camera == CameraId::Left).then(|| failed_once.clone()),
            }) as Box<dyn CameraSource>)
        })
    };
    let store = StoreConfig {
        data_dir: work.path().to_path_buf(),
        file_name: "restart.sqlite3".into(),
        ..config.storage.clone()
    };
    let pipeline = runtime::start_with_source(
        &config,
        RunOptions {
            flow: FlowMode::Live,
            store: Some(store),
            session_start: chrono::Utc::now(),
        },
        watched,
    )
    .await
    .expect("pipeline starts");
    let recorded = Duration::from_secs_f64(PAIRS as f64 / FPS);
    let _ = tokio::time::timeout(recorded * 4, pipeline.finished()).await;
    let stages = pipeline.view.stats.snapshot();
    pipeline.shutdown().await.expect("the store commits");

    assert!(
        failed_once.load(Ordering::Acquire),
        "the left eye never failed"
    );
    assert_eq!(
        opened.load(Ordering::Acquire),
        2,
        "the left eye was not reopened once"
    );
    let log = log.lock().unwrap_or_else(|p| p.into_inner()).clone();
    let seqs = |camera| -> Vec<(u64, Instant)> {
        log.iter()
            .filter(|(c, _, _)| *c == camera)
            .map(|&(_, seq, at)| (seq, at))
            .collect()
    };
    let (left, right) = (seqs(CameraId::Left), seqs(CameraId::Right));
    // The left eye's first life, then its second: it must not go back.
    let (first, second) = left.split_at(FAIL_AFTER);
    let resumed = second.first().expect("the restarted eye delivered frames");
    assert!(
        first.windows(2).all(|w| w[1].0 == w[0].0 + 1),
        "first life out of order: {first:?}"
    );
    let right_before = right
        .iter()
        .filter(|(_, at)| *at < resumed.1)
        .map(|(seq, _)| *seq)
        .max()
        .unwrap_or(0);
    assert!(
        resumed.0 >= right_before,
        "the restarted left eye began at pair {} while the right eye was at {right_before}",
        resumed.0
    );
    // In step: every pair both eyes delivered after the restart came within IN_STEP.
    let mut shared = 0;
    for (seq, at) in second {
        if let Some((_, right_at)) = right.iter().find(|(s, _)| s == seq) {
            let gap = if *at > *right_at {
                *at - *right_at
            } else {
                *right_at - *at
            };
            assert!(gap <= IN_STEP, "pair {seq}: the eyes are {gap:?} apart");
            shared += 1;
        }
    }
    assert!(
        shared >= 20,
        "only {shared} pairs of both eyes after the restart"
    );
    assert_eq!(
        right.last().map(|r| r.0),
        Some(PAIRS - 1),
        "the right eye stopped early"
    );
    // And the pipeline made stereo pairs of them (latest wins may skip a few).
    let paired = stages
        .iter()
        .find(|s| s.stage == ripley::pipeline::assemble::names::PIPELINE)
        .map_or(0, |s| s.processed);
    let least = (FAIL_AFTER + shared / 2) as u64;
    assert!(
        paired >= least,
        "the pipeline went through {paired} pairs, fewer than {least}"
    );
}
