//! The camera actor: runs a blocking [`CameraSource`] on a thread of its own and
//! offers each frame to its downstream stages (latest wins). A bad frame (corrupt,
//! short, undecodable) is skipped and counted; a device error or a panic fails the
//! actor, so the supervisor reopens the source after a back-off. A long run of bad
//! frames ([`BAD_FRAMES_BEFORE_REOPEN`]) counts as a device error.

use super::flow::{CreditToken, Credits, Tagged};
use super::live::CaptureFigures;
use super::stage_shell::{Inlet, panic_message};
use super::stats::StageStats;
use crate::camera::{
    BAD_FRAMES_BEFORE_REOPEN, BadFrameRun, CameraError, CameraSource, ErrorAction,
};
use crate::frame::{CameraId, Frame};
use ractor::{Actor, ActorProcessingErr, ActorRef};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Opens a camera's source (again, after a failure).
pub type SourceFactory =
    Arc<dyn Fn(CameraId) -> Result<Box<dyn CameraSource>, CameraError> + Send + Sync>;

/// How long a camera thread waits for a credit before checking whether it should stop.
const CREDIT_POLL: Duration = Duration::from_millis(200);

/// What the source's thread tells its actor.
pub enum CameraMsg {
    /// The source's stream is over (scenario or recording done).
    Ended,
    /// The source failed or panicked.
    Failed(CameraFailure),
}

/// Why a camera's source stopped delivering.
#[derive(Debug, thiserror::Error)]
pub enum CameraFailure {
    /// The source reported an error (device gone, bad recording, ...).
    #[error(transparent)]
    Source(#[from] CameraError),
    /// The source's code panicked.
    #[error("camera {camera} source panicked: {message}")]
    Panicked {
        /// Which eye.
        camera: CameraId,
        /// The panic's message.
        message: String,
    },
}

/// The actor of one camera: it runs the source's thread and fails when the source does.
pub struct CameraActor {
    /// Which eye.
    pub camera: CameraId,
    /// Opens the source (on every start).
    pub open: SourceFactory,
    /// Where each frame is offered (the segmenter).
    pub outputs: Vec<Inlet<Frame>>,
    /// Lossless runs: one permit per frame in flight.
    pub credits: Option<Arc<Credits>>,
    /// This camera's figures.
    pub stats: Arc<StageStats>,
    /// Where bad frames and the source's state are reported.
    pub figures: Arc<CaptureFigures>,
}

/// The running source's thread, and the flag that tells it to stop.
pub struct CameraState {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// How long a stopping camera waits for its thread to leave the source (a blocking
/// read returns within a frame interval; a hung device is left behind).
const THREAD_JOIN: Duration = Duration::from_secs(2);

impl Actor for CameraActor {
    type Msg = CameraMsg;
    type State = CameraState;
    type Arguments = ();

    async fn pre_start(
        &self,
        myself: ActorRef<CameraMsg>,
        _: (),
    ) -> Result<CameraState, ActorProcessingErr> {
        let stop = Arc::new(AtomicBool::new(false));
        let run = CameraThread {
            camera: self.camera,
            open: Arc::clone(&self.open),
            outputs: self.outputs.clone(),
            credits: self.credits.clone(),
            stats: Arc::clone(&self.stats),
            figures: Arc::clone(&self.figures),
            stop: Arc::clone(&stop),
        };
        let thread = std::thread::Builder::new()
            .name(format!("camera-{}", self.camera))
            .spawn(move || {
                let camera = run.camera;
                let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run.run()));
                let msg = match outcome {
                    Ok(Ok(())) => CameraMsg::Ended,
                    Ok(Err(e)) => CameraMsg::Failed(e.into()),
                    Err(p) => CameraMsg::Failed(CameraFailure::Panicked {
                        camera,
                        message: panic_message(&p),
                    }),
                };
                let _ = myself.send_message(msg);
            })?;
        Ok(CameraState {
            stop,
            thread: Some(thread),
        })
    }

    async fn post_stop(
        &self,
        _myself: ActorRef<CameraMsg>,
        state: &mut CameraState,
    ) -> Result<(), ActorProcessingErr> {
        state.stop.store(true, Ordering::Release);
        // No frame leaves this camera once it is stopped: the next stage may be
        // drained right after.
        if let Some(thread) = state.thread.take() {
            let joined = tokio::task::spawn_blocking(move || thread.join());
            if tokio::time::timeout(THREAD_JOIN, joined).await.is_err() {
                tracing::warn!(camera = %self.camera, "camera thread did not stop in time");
            }
        }
        Ok(())
    }

    async fn handle(
        &self,
        myself: ActorRef<CameraMsg>,
        msg: CameraMsg,
        _state: &mut CameraState,
    ) -> Result<(), ActorProcessingErr> {
        match msg {
            CameraMsg::Ended => {
                myself.stop(Some("end of stream".into()));
                Ok(())
            }
            CameraMsg::Failed(failure) => {
                self.stats.add_error();
                Err(Box::new(failure))
            }
        }
    }
}

struct CameraThread {
    camera: CameraId,
    open: SourceFactory,
    outputs: Vec<Inlet<Frame>>,
    credits: Option<Arc<Credits>>,
    stats: Arc<StageStats>,
    figures: Arc<CaptureFigures>,
    stop: Arc<AtomicBool>,
}

impl CameraThread {
    fn run(self) -> Result<(), CameraError> {
        let mut source = (self.open)(self.camera)?;
        tracing::info!(camera = %self.camera, source = %source.describe(), "camera open");
        let mut bad_run = BadFrameRun::default();
        let mut reported_drops = 0;
        self.figures
            .note_source(self.camera, &source.status(), &mut reported_drops);
        loop {
            let credit = match &self.credits {
                None => None,
                Some(c) => loop {
                    if self.stop.load(Ordering::Acquire) {
                        return Ok(());
                    }
                    if c.acquire(CREDIT_POLL) {
                        break Some(CreditToken::new(Arc::clone(c)));
                    }
                },
            };
            if self.stop.load(Ordering::Acquire) {
                return Ok(());
            }
            let started = Instant::now();
            let frame = match source.next_frame() {
                Ok(Some(frame)) => frame,
                Ok(None) => {
                    // Told with this eye's credit in hand: its every frame is through.
                    self.figures.ends.end(self.camera);
                    return Ok(());
                }
                Err(error) => {
                    self.skip_bad_frame(error, &mut bad_run, source.as_ref())?;
                    continue;
                }
            };
            bad_run.good();
            self.figures
                .note_source(self.camera, &source.status(), &mut reported_drops);
            self.stats.record(started.elapsed());
            let tagged = Tagged::new(frame, Instant::now(), credit);
            for out in &self.outputs {
                out.offer(tagged.fork(tagged.value.clone()));
            }
        }
    }

    /// Counts and skips a bad frame; any other error, or a bad frame that ends
    /// [`BAD_FRAMES_BEFORE_REOPEN`] in a row, is returned (the device is reopened).
    fn skip_bad_frame(
        &self,
        error: CameraError,
        run: &mut BadFrameRun,
        source: &dyn CameraSource,
    ) -> Result<(), CameraError> {
        if error.action() != ErrorAction::SkipFrame {
            return Err(error);
        }
        self.figures.add_bad_frame(self.camera);
        match run.bad() {
            ErrorAction::SkipFrame => {
                tracing::warn!(camera = %self.camera, %error, "camera: skipped a bad frame");
                Ok(())
            }
            _ => Err(CameraError::Disconnected {
                camera: self.camera,
                source_name: source.describe(),
                reason: format!(
                    "{BAD_FRAMES_BEFORE_REOPEN} bad frames in a row, the last: {error}"
                ),
            }),
        }
    }
}
