//! One test per supervision promise: a camera source that errors, or panics, is
//! restarted by the supervisor and frames flow again afterwards; a stage that panics
//! is restarted and keeps its inputs; a stage that keeps failing is given up on. Bad
//! frames between good ones are skipped and counted without a reopen; repeated device
//! errors make the back-off grow, and a long run of good frames resets it.

use ractor::Actor;
use ripley::camera::FrameFault;
use ripley::camera::convert::ConvertError;
use ripley::camera::{CameraError, CameraSource, ControlReading, SourceStatus};
use ripley::frame::{CameraId, Frame, SessionTime};
use ripley::pipeline::camera_actor::{CameraActor, SourceFactory};
use ripley::pipeline::flow::Tagged;
use ripley::pipeline::live::CaptureFigures;
use ripley::pipeline::stage_shell::{Inlets, Stage, StageActor, StageError, StageFactory};
use ripley::pipeline::stats::StatsRegistry;
use ripley::pipeline::supervisor::{
    ChildSpec, RestartPolicy, Supervisor, SupervisorMsg, SupervisorStatus,
};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Delivers tiny frames; fails (error or panic) after `fail_after` frames of each opening.
struct FlakySource {
    delivered: u64,
    fail_after: u64,
    panic_instead: bool,
}

impl CameraSource for FlakySource {
    fn camera(&self) -> CameraId {
        CameraId::Left
    }
    fn describe(&self) -> String {
        "flaky test source".into()
    }
    fn next_frame(&mut self) -> Result<Option<Frame>, CameraError> {
        std::thread::sleep(Duration::from_millis(2));
        if self.delivered == self.fail_after {
            if self.panic_instead {
                panic!("driver went away");
            }
            return Err(CameraError::Disconnected {
                camera: CameraId::Left,
                source_name: "flaky".into(),
                reason: "unplugged".into(),
            });
        }
        self.delivered += 1;
        Frame::new(
            CameraId::Left,
            self.delivered,
            SessionTime(self.delivered as f64),
            2,
            2,
            vec![0u8; 12],
        )
        .map(Some)
        .map_err(|e| CameraError::BadFrame {
            camera: CameraId::Left,
            fault: e.into(),
        })
    }
}

/// Counts frames; panics on every frame whose seq is `panic_on` (once per incarnation).
struct CountingSink {
    seen: Arc<AtomicU64>,
    panic_every: Option<u64>,
}

impl Stage for CountingSink {
    type Input = Frame;
    fn process(&mut self, _index: usize, input: Tagged<Frame>) -> Result<(), StageError> {
        let n = self.seen.fetch_add(1, Ordering::SeqCst) + 1;
        if self.panic_every.is_some_and(|k| n.is_multiple_of(k)) {
            panic!("sink bug on frame {}", input.value.seq);
        }
        Ok(())
    }
}

fn quick_policy(max_restarts: u32) -> RestartPolicy {
    RestartPolicy {
        initial_backoff_ms: 5,
        max_backoff_ms: 20,
        max_restarts,
        window_s: 60.0,
        backoff_reset_s: 60.0,
    }
}

async fn run_pipeline(
    camera_fails_after: u64,
    panic_source: bool,
    sink_panics_every: Option<u64>,
    policy: RestartPolicy,
) -> (
    Arc<AtomicU64>,
    tokio::sync::watch::Receiver<SupervisorStatus>,
    ractor::ActorRef<SupervisorMsg>,
) {
    let open: SourceFactory = Arc::new(move |_| {
        Ok(Box::new(FlakySource {
            delivered: 0,
            fail_after: camera_fails_after,
            panic_instead: panic_source,
        }) as Box<dyn CameraSource>)
    });
    supervise_camera(
        open,
        sink_panics_every,
        policy,
        Arc::new(CaptureFigures::default()),
    )
    .await
}

/// A camera actor opening its source through `open`, and a sink counting its frames
/// (panicking on every `sink_panics_every`-th), under one supervisor.
async fn supervise_camera(
    open: SourceFactory,
    sink_panics_every: Option<u64>,
    policy: RestartPolicy,
    figures: Arc<CaptureFigures>,
) -> (
    Arc<AtomicU64>,
    tokio::sync::watch::Receiver<SupervisorStatus>,
    ractor::ActorRef<SupervisorMsg>,
) {
    let stats = StatsRegistry::default();
    let seen = Arc::new(AtomicU64::new(0));
    let inlets: Inlets<Frame> = Inlets::new(1);
    let cam_stats = stats.stage("camera-left");
    let sink_stats = stats.stage("sink");
    let outputs = vec![inlets.inlet(0)];
    let camera_spec = ChildSpec {
        name: "camera-left".into(),
        stats: Arc::clone(&cam_stats),
        ends_run: true,
        spawn: Arc::new(move |sup| {
            let actor = CameraActor {
                camera: CameraId::Left,
                open: Arc::clone(&open),
                outputs: outputs.clone(),
                credits: None,
                stats: Arc::clone(&cam_stats),
                figures: Arc::clone(&figures),
            };
            Box::pin(async move {
                Actor::spawn_linked(None, actor, (), sup)
                    .await
                    .map(|(r, _)| r.get_cell())
            })
        }),
    };
    let seen2 = Arc::clone(&seen);
    let factory: StageFactory<CountingSink> = Arc::new(move || {
        Ok(CountingSink {
            seen: Arc::clone(&seen2),
            panic_every: sink_panics_every,
        })
    });
    let sink_spec = ChildSpec {
        name: "sink".into(),
        stats: Arc::clone(&sink_stats),
        ends_run: false,
        spawn: Arc::new(move |sup| {
            let actor = StageActor {
                name: "sink".into(),
                inlets: inlets.clone(),
                factory: Arc::clone(&factory),
                stats: Arc::clone(&sink_stats),
            };
            Box::pin(async move {
                Actor::spawn_linked(None, actor, (), sup)
                    .await
                    .map(|(r, _)| r.get_cell())
            })
        }),
    };
    let (tx, rx) = tokio::sync::watch::channel(SupervisorStatus::default());
    let (sup, _) = Actor::spawn(
        None,
        Supervisor {
            policy,
            children: vec![sink_spec, camera_spec],
            status: tx,
        },
        (),
    )
    .await
    .expect("supervisor starts");
    (seen, rx, sup)
}

async fn wait_until(mut cond: impl FnMut() -> bool) -> bool {
    for _ in 0..500 {
        if cond() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    false
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn camera_that_errors_is_restarted_and_frames_go_on() {
    let (seen, status, sup) = run_pipeline(5, false, None, quick_policy(100)).await;
    // Each opening delivers 5 frames then fails: 20 frames need at least 3 restarts.
    assert!(
        wait_until(|| seen.load(Ordering::SeqCst) >= 20).await,
        "frames stopped after a camera error"
    );
    assert!(status.borrow().restarts >= 3, "{:?}", *status.borrow());
    sup.send_message(SupervisorMsg::StopAll).unwrap();
    sup.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn camera_that_panics_is_restarted_and_frames_go_on() {
    let (seen, status, sup) = run_pipeline(5, true, None, quick_policy(100)).await;
    assert!(
        wait_until(|| seen.load(Ordering::SeqCst) >= 20).await,
        "frames stopped after a camera panic"
    );
    assert!(status.borrow().restarts >= 3);
    sup.send_message(SupervisorMsg::StopAll).unwrap();
    sup.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stage_that_panics_is_restarted_and_keeps_processing() {
    let (seen, status, sup) = run_pipeline(5, false, Some(7), quick_policy(100)).await;
    assert!(
        wait_until(|| seen.load(Ordering::SeqCst) >= 30).await,
        "sink stopped after its panic"
    );
    assert!(status.borrow().restarts >= 4);
    assert!(status.borrow().failed.is_empty());
    sup.send_message(SupervisorMsg::StopAll).unwrap();
    sup.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stage_that_keeps_failing_is_given_up_on() {
    let _ = tracing_subscriber::fmt().with_test_writer().try_init();
    // The camera never fails here: only the sink uses up its restarts.
    let (_seen, status, sup) = run_pipeline(u64::MAX, false, Some(1), quick_policy(3)).await;
    let mut status2 = status.clone();
    assert!(wait_until(|| !status2.borrow_and_update().failed.is_empty()).await);
    assert_eq!(status.borrow().failed, vec!["sink".to_string()]);
    sup.send_message(SupervisorMsg::StopAll).unwrap();
    sup.stop(None);
}

/// What a scripted source does on one call.
#[derive(Clone, Debug)]
enum Step {
    /// A good frame.
    Good,
    /// A bad frame with this fault.
    Bad(fn() -> FrameFault),
    /// Good frames, one every 10 ms, for this long.
    GoodFor(Duration),
    /// The device goes away.
    Unplugged,
}

/// Plays its steps, then delivers good frames every 10 ms for ever.
struct Scripted {
    steps: VecDeque<Step>,
    seq: u64,
    good_until: Option<Instant>,
    failed_at: Arc<Mutex<Vec<Instant>>>,
    /// Which opening of the camera this is, from 0.
    opening: usize,
}

/// What a scripted camera's device reads back after its `opening`-th opening: the
/// exposure settles 2 below the asked 150 more with each opening; the white balance
/// does not say.
fn controls_read_back(opening: usize) -> Vec<ControlReading> {
    vec![
        ControlReading {
            name: "exposure_absolute".into(),
            asked: 150,
            read_back: Some(150 - 2 * opening as i64),
        },
        ControlReading {
            name: "white_balance_temperature_auto".into(),
            asked: 0,
            read_back: None,
        },
    ]
}

impl Scripted {
    fn frame(&mut self) -> Result<Option<Frame>, CameraError> {
        self.seq += 1;
        std::thread::sleep(Duration::from_millis(10));
        let frame = Frame::new(
            CameraId::Left,
            self.seq,
            SessionTime(self.seq as f64 / 100.0),
            2,
            2,
            vec![0u8; 12],
        )
        .map_err(|e| CameraError::BadFrame {
            camera: CameraId::Left,
            fault: e.into(),
        })?;
        Ok(Some(frame))
    }
}

impl CameraSource for Scripted {
    fn camera(&self) -> CameraId {
        CameraId::Left
    }
    fn describe(&self) -> String {
        "scripted test camera".into()
    }
    fn status(&self) -> SourceStatus {
        SourceStatus {
            frame_interval: None,
            // One frame in five lost by the "driver", counted from this opening.
            driver_drops: self.seq / 5,
            controls: controls_read_back(self.opening),
        }
    }
    fn next_frame(&mut self) -> Result<Option<Frame>, CameraError> {
        if let Some(until) = self.good_until {
            if Instant::now() < until {
                return self.frame();
            }
            self.good_until = None;
        }
        match self.steps.pop_front() {
            None | Some(Step::Good) => self.frame(),
            Some(Step::Bad(fault)) => Err(CameraError::BadFrame {
                camera: CameraId::Left,
                fault: fault(),
            }),
            Some(Step::GoodFor(length)) => {
                self.good_until = Some(Instant::now() + length);
                self.frame()
            }
            Some(Step::Unplugged) => {
                self.failed_at.lock().unwrap().push(Instant::now());
                Err(CameraError::Disconnected {
                    camera: CameraId::Left,
                    source_name: "/dev/video0".into(),
                    reason: "No such device (os error 19)".into(),
                })
            }
        }
    }
}

/// A camera whose n-th opening plays `scripts[n]` (the last script for later ones),
/// recording when it was opened and when it failed.
struct ScriptedCamera {
    scripts: Arc<Vec<Vec<Step>>>,
    opened_at: Arc<Mutex<Vec<Instant>>>,
    failed_at: Arc<Mutex<Vec<Instant>>>,
}

impl ScriptedCamera {
    fn new(scripts: Vec<Vec<Step>>) -> Self {
        Self {
            scripts: Arc::new(scripts),
            opened_at: Arc::default(),
            failed_at: Arc::default(),
        }
    }

    fn factory(&self) -> SourceFactory {
        let (scripts, opens, fails) = (
            Arc::clone(&self.scripts),
            Arc::clone(&self.opened_at),
            Arc::clone(&self.failed_at),
        );
        Arc::new(move |_| {
            let mut opened = opens.lock().unwrap();
            let opening = opened.len();
            let script = scripts
                .get(opening)
                .or(scripts.last())
                .cloned()
                .unwrap_or_default();
            opened.push(Instant::now());
            Ok(Box::new(Scripted {
                steps: script.into(),
                seq: 0,
                good_until: None,
                failed_at: Arc::clone(&fails),
                opening,
            }) as Box<dyn CameraSource>)
        })
    }
}

fn driver_flagged() -> FrameFault {
    FrameFault::DriverFlagged
}

fn short_yuyv() -> FrameFault {
    FrameFault::ShortBuffer {
        used: 460_800,
        needed: 691_200,
    }
}

fn truncated_jpeg() -> FrameFault {
    FrameFault::Convert(ConvertError::TruncatedJpeg { length: 30_000 })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_frames_between_good_ones_are_skipped_without_a_reopen() {
    let mut script = Vec::new();
    for fault in [driver_flagged, short_yuyv, truncated_jpeg] {
        for _ in 0..4 {
            script.extend([Step::Good, Step::Bad(fault), Step::Good]);
        }
    }
    let camera = ScriptedCamera::new(vec![script]);
    let figures = Arc::new(CaptureFigures::default());
    let (seen, status, sup) = supervise_camera(
        camera.factory(),
        None,
        RestartPolicy::default(),
        Arc::clone(&figures),
    )
    .await;
    // 24 good frames in the script, then good ones for ever.
    assert!(
        wait_until(|| seen.load(Ordering::SeqCst) >= 30).await,
        "the eye stopped delivering: {} frames",
        seen.load(Ordering::SeqCst)
    );
    assert_eq!(
        camera.opened_at.lock().unwrap().len(),
        1,
        "the camera was reopened"
    );
    assert_eq!(status.borrow().restarts, 0);
    let eyes = figures.eyes();
    assert_eq!(eyes[0].camera, "left");
    assert_eq!(eyes[0].bad_frames, 12);
    assert_eq!(eyes[1].bad_frames, 0);
    sup.send_message(SupervisorMsg::StopAll).unwrap();
    sup.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn what_the_device_reads_back_and_drops_is_reported_over_its_reopenings() {
    // 20 good frames, unplugged, then good frames for ever on the second opening.
    let mut first = vec![Step::Good; 20];
    first.push(Step::Unplugged);
    let camera = ScriptedCamera::new(vec![first, vec![Step::Good]]);
    let figures = Arc::new(CaptureFigures::default());
    let (seen, _status, sup) = supervise_camera(
        camera.factory(),
        None,
        RestartPolicy::default(),
        Arc::clone(&figures),
    )
    .await;
    let reopened_and_flowing =
        || camera.opened_at.lock().unwrap().len() >= 2 && seen.load(Ordering::SeqCst) >= 40;
    assert!(
        wait_until(reopened_and_flowing).await,
        "{} openings, {} frames",
        camera.opened_at.lock().unwrap().len(),
        seen.load(Ordering::SeqCst)
    );
    let eyes = figures.eyes();
    sup.send_message(SupervisorMsg::StopAll).unwrap();
    sup.stop(None);
    // The second opening's readings, not the first's.
    assert_eq!(eyes[0].controls, controls_read_back(1));
    assert!(eyes[1].controls.is_empty());
    // The first opening's 4 drops are kept when the second starts counting from 0.
    assert!(eyes[0].driver_drops >= 4 + 4, "{eyes:?}");
    // As `/v1/health` gives them.
    let health = serde_json::to_value(&eyes[0]).unwrap();
    assert_eq!(
        health["controls"],
        serde_json::json!([
            {"name": "exposure_absolute", "asked": 150, "read_back": 148},
            {"name": "white_balance_temperature_auto", "asked": 0, "read_back": null}
        ]),
        "{health}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn repeated_device_errors_grow_the_back_off_and_good_frames_reset_it() {
    let policy = RestartPolicy {
        initial_backoff_ms: 100,
        max_backoff_ms: 800,
        max_restarts: 100,
        window_s: 60.0,
        backoff_reset_s: 1.0,
    };
    let unplugged_at_once = vec![Step::Unplugged];
    let scripts = vec![
        unplugged_at_once.clone(),
        unplugged_at_once.clone(),
        unplugged_at_once.clone(),
        unplugged_at_once.clone(),
        // Good frames for longer than backoff_reset_s, then unplugged again.
        vec![Step::GoodFor(Duration::from_millis(1_300)), Step::Unplugged],
        unplugged_at_once,
        vec![Step::Good],
    ];
    let camera = ScriptedCamera::new(scripts);
    let (_seen, _status, sup) = supervise_camera(
        camera.factory(),
        None,
        policy,
        Arc::new(CaptureFigures::default()),
    )
    .await;
    let openings = || camera.opened_at.lock().unwrap().len();
    let began = Instant::now();
    while openings() < 7 && began.elapsed() < Duration::from_secs(30) {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    sup.send_message(SupervisorMsg::StopAll).unwrap();
    sup.stop(None);
    assert!(openings() >= 7, "only {} openings", openings());
    let opened = camera.opened_at.lock().unwrap().clone();
    let failed = camera.failed_at.lock().unwrap().clone();
    assert_eq!(failed.len(), 6, "{failed:?}");
    // The wait between each failure and the next opening.
    let waits: Vec<u128> = failed
        .iter()
        .zip(&opened[1..])
        .map(|(f, o)| o.duration_since(*f).as_millis())
        .collect();
    // Nominal: 100, 200, 400, 800 (the cap), then after 1.3 s of good frames 100, 200.
    let nominal = [100, 200, 400, 800, 100, 200];
    for (wait, nominal) in waits.iter().zip(nominal) {
        assert!(*wait >= nominal, "waits {waits:?} against {nominal}");
    }
    // Each wait is at least its nominal figure (checked above); scheduling delays under
    // load only lengthen them (the first restart has been seen 450 ms late).
    assert!(
        waits[2] > waits[1] && waits[3] > waits[2],
        "the back-off did not grow: {waits:?}"
    );
    // Without the reset the fifth wait would be the cap, at least 800 ms; after it the
    // back-off grows again from the first wait (the sixth is at least 200 ms).
    assert!(waits[4] < 800, "the back-off did not reset: {waits:?}");
}
