//! One test per supervision promise: a camera source that errors, or panics, is
//! restarted by the supervisor and frames flow again afterwards; a stage that panics
//! is restarted and keeps its inputs; a stage that keeps failing is given up on.

use ractor::Actor;
use ripley::camera::{CameraError, CameraSource};
use ripley::frame::{CameraId, Frame, SessionTime};
use ripley::pipeline::camera_actor::{CameraActor, SourceFactory};
use ripley::pipeline::flow::Tagged;
use ripley::pipeline::stage_shell::{Inlets, Stage, StageActor, StageError, StageFactory};
use ripley::pipeline::stats::StatsRegistry;
use ripley::pipeline::supervisor::{
    ChildSpec, RestartPolicy, Supervisor, SupervisorMsg, SupervisorStatus,
};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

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
            reason: e.to_string(),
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
    let stats = StatsRegistry::default();
    let seen = Arc::new(AtomicU64::new(0));
    let inlets: Inlets<Frame> = Inlets::new(1);
    let open: SourceFactory = Arc::new(move |_| {
        Ok(Box::new(FlakySource {
            delivered: 0,
            fail_after: camera_fails_after,
            panic_instead: panic_source,
        }) as Box<dyn CameraSource>)
    });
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
