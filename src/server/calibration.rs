//! The live calibration desk behind `/v1/calibration/live` (issue 15, point 6): while
//! a session collects, a task looks at the cameras' latest stereo pair a few times a
//! second and hands it to the collector ([`crate::calibration::live`]) on a blocking
//! thread (the corner finder costs tens of milliseconds); a commit solves the
//! calibration from the kept views with the code `ripley calibrate` runs, writes the
//! same files into the data directory and swaps the rig the pipeline ranges with
//! (the head feed's rest rig: the stereo stage ranges the next pair through it).
//!
//! The corner finder and the solver are OpenCV's (feature `opencv`); a build without
//! it answers every request with [`DeskError::FeatureMissing`] (501), which names the
//! feature and how to build it.

use crate::calibration::live::Coverage;
use crate::calibration::{Board, CalibrationError};
use crate::pipeline::live::LiveView;
use chrono::{DateTime, Utc};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use thiserror::Error;

/// What a build without the `opencv` feature answers.
pub const FEATURE_MISSING: &str = "live calibration needs the opencv feature, which this \
     build lacks: apt install libopencv-dev clang libclang-dev, then cargo build --features opencv";

/// What the memory of a split pipeline answers: the cameras are on the eyes' host.
pub const NO_CAMERAS_HERE: &str = "live calibration looks at the cameras, and this is the \
     memory of a split pipeline (--role memory): they run with the eyes (--role eyes). \
     Calibrate with --role all on the eyes' host, or with `ripley calibrate` on pairs \
     recorded there";

/// The calibration file a commit writes into the data directory (each eye's ROS
/// `camera_info` beside it); `rig.calibration` may name it for the next start.
pub const LIVE_CALIBRATION_FILE: &str = "live-calibration.toml";

/// How often the collecting task looks at the latest pair, milliseconds.
pub const LOOK_INTERVAL_MS: u64 = 100;

/// Why the desk could not do what was asked.
#[derive(Debug, Error)]
pub enum DeskError {
    /// This build has no OpenCV (501).
    #[error("{FEATURE_MISSING}")]
    FeatureMissing,
    /// The request cannot be carried out in this state (409).
    #[error("{0}")]
    Conflict(String),
    /// No pipeline behind the server, or it cannot take a rig now (503).
    #[error("{0}")]
    Unavailable(String),
    /// The board or the calibration was refused (422).
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
}

/// Where a session is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SessionState {
    /// No session yet.
    Idle,
    /// Looking at the cameras' pairs, keeping views.
    Collecting,
    /// Stopped by request: the views are kept, a commit may still use them.
    Stopped,
    /// A commit is solving the calibration (seconds, on a blocking thread).
    Solving,
    /// Solved and swapped into the pipeline.
    Committed,
}

/// A calibration that was swapped in.
#[derive(Clone, Debug, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Committed {
    /// When, RFC 3339.
    pub at: DateTime<Utc>,
    /// Pairs kept after outliers.
    pub pairs: u32,
    /// The stereo reprojection RMS, pixels.
    pub rms_px: f64,
    /// The left eye's focal lengths, pixels.
    pub fx: f64,
    pub fy: f64,
    /// The distance between the eyes, metres.
    pub baseline_m: f64,
    /// The files written: the calibration, then each eye's `camera_info` (empty when
    /// the server has no data directory).
    pub files: Vec<String>,
}

/// The session now: what `GET /v1/calibration/live` answers.
#[derive(Clone, Debug, PartialEq, Serialize, utoipa::ToSchema)]
pub struct LiveStatus {
    /// Whether this build can calibrate (the `opencv` feature); when not, `unavailable`
    /// says how to build one that can, and every POST answers 501.
    pub available: bool,
    /// Why this build cannot calibrate, when it cannot.
    pub unavailable: Option<String>,
    pub state: SessionState,
    /// The board looked for: inner corners and square side.
    #[schema(value_type = Option<Object>)]
    pub board: Option<Board>,
    /// When the session started.
    pub started_at: Option<DateTime<Utc>>,
    /// Stereo pairs looked at.
    pub pairs_seen: u64,
    /// What the last pair gave: `kept`, `too_similar`, `no board in the left eye`, ….
    pub last_look: Option<String>,
    /// Why the collector stopped by itself, if it did (frames of another size, …).
    pub error: Option<String>,
    /// Coverage of the kept views (x, y, size, skew) and whether it suffices.
    #[schema(value_type = Object)]
    pub coverage: Coverage,
    /// The last calibration committed.
    pub committed: Option<Committed>,
    /// The rig the pipeline ranges with now (as in `/v1/health`).
    pub rig: Option<String>,
}

/// One session's state, shared with its collecting task. (A build without OpenCV
/// never starts one: it refuses before.)
#[cfg_attr(not(feature = "opencv"), allow(dead_code))]
struct Session {
    /// Distinguishes sessions, so a stopped session's task ends.
    id: u64,
    state: SessionState,
    board: Board,
    started_at: DateTime<Utc>,
    pairs_seen: u64,
    last_look: Option<String>,
    error: Option<String>,
    coverage: Coverage,
    #[cfg(feature = "opencv")]
    collector: Arc<Mutex<crate::calibration::live::LiveCollector>>,
}

#[derive(Default)]
#[cfg_attr(not(feature = "opencv"), allow(dead_code))]
struct Desk {
    next_id: u64,
    session: Option<Session>,
    committed: Option<Committed>,
}

/// The live calibration sessions of one server (at most one at a time).
pub struct CalibrationDesk {
    desk: Arc<Mutex<Desk>>,
    /// Where a commit writes its files (the data directory); a build without OpenCV
    /// never commits.
    #[cfg_attr(not(feature = "opencv"), allow(dead_code))]
    files_dir: Option<PathBuf>,
}

impl CalibrationDesk {
    /// A desk whose commits write into `files_dir`.
    pub fn new(files_dir: Option<PathBuf>) -> Self {
        Self {
            desk: Arc::default(),
            files_dir,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Desk> {
        self.desk.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Whether this build can calibrate.
    pub fn available() -> bool {
        cfg!(feature = "opencv")
    }

    /// The session now.
    pub fn status(&self, live: &LiveView) -> Result<LiveStatus, DeskError> {
        // A build without the feature has a status too: a client (the dashboard) asks
        // what it can do before it asks for a session, and only the asking fails.
        // The memory of a split pipeline cannot calibrate in any build: say that first.
        let unavailable = if live.link.is_some() {
            Some(NO_CAMERAS_HERE.to_string())
        } else if !Self::available() {
            Some(DeskError::FeatureMissing.to_string())
        } else {
            None
        };
        let available = unavailable.is_none();
        let desk = self.lock();
        let mut status = LiveStatus {
            available,
            unavailable,
            state: SessionState::Idle,
            board: None,
            started_at: None,
            pairs_seen: 0,
            last_look: None,
            error: None,
            coverage: crate::calibration::live::CoverageBook::new().coverage(),
            committed: desk.committed.clone(),
            rig: live.rig_origin(),
        };
        if let Some(s) = &desk.session {
            status.state = s.state;
            status.board = Some(s.board);
            status.started_at = Some(s.started_at);
            status.pairs_seen = s.pairs_seen;
            status.last_look = s.last_look.clone();
            status.error = s.error.clone();
            status.coverage = s.coverage.clone();
        }
        Ok(status)
    }

    /// Starts a new session for `board` (the one before, if any, is dropped) and the
    /// task that feeds it the cameras' pairs. Needs a tokio runtime.
    #[cfg(feature = "opencv")]
    pub fn start(&self, board: Board, live: &LiveView) -> Result<LiveStatus, DeskError> {
        use crate::calibration::live::LiveCollector;
        if live.link.is_some() {
            return Err(DeskError::Unavailable(NO_CAMERAS_HERE.into()));
        }
        let head = live.head.as_ref().ok_or_else(no_pipeline)?;
        let size = head.rest_rig().intrinsics;
        let id = {
            let mut desk = self.lock();
            desk.next_id += 1;
            let id = desk.next_id;
            desk.session = Some(Session {
                id,
                state: SessionState::Collecting,
                board,
                started_at: Utc::now(),
                pairs_seen: 0,
                last_look: None,
                error: None,
                coverage: crate::calibration::live::CoverageBook::new().coverage(),
                collector: Arc::new(Mutex::new(LiveCollector::new(
                    board,
                    size.width,
                    size.height,
                ))),
            });
            id
        };
        tokio::spawn(collect(Arc::clone(&self.desk), id, live.clone()));
        self.status(live)
    }

    #[cfg(not(feature = "opencv"))]
    pub fn start(&self, _board: Board, _live: &LiveView) -> Result<LiveStatus, DeskError> {
        Err(DeskError::FeatureMissing)
    }

    /// Stops collecting; the views stay for a commit.
    pub fn stop(&self, live: &LiveView) -> Result<LiveStatus, DeskError> {
        if !Self::available() {
            return Err(DeskError::FeatureMissing);
        }
        {
            let mut desk = self.lock();
            match desk.session.as_mut() {
                Some(s) if s.state == SessionState::Collecting => s.state = SessionState::Stopped,
                _ => {
                    return Err(DeskError::Conflict(
                        "no live calibration is collecting: start one first".into(),
                    ));
                }
            }
        }
        self.status(live)
    }

    /// Starts solving the calibration from the kept views; when done, its files are
    /// written and its rig swapped into the running pipeline (the state goes from
    /// `solving` to `committed`, or to `stopped` with the error). Refused until the
    /// coverage suffices. The solve takes seconds, longer than a request may.
    #[cfg(feature = "opencv")]
    pub async fn commit(&self, live: &LiveView) -> Result<LiveStatus, DeskError> {
        let head = Arc::clone(live.head.as_ref().ok_or_else(no_pipeline)?);
        let (collector, id) = {
            let mut desk = self.lock();
            let session = desk.session.as_mut().ok_or_else(|| {
                DeskError::Conflict("no live calibration to commit: start one first".into())
            })?;
            if matches!(
                session.state,
                SessionState::Committed | SessionState::Solving
            ) {
                return Err(DeskError::Conflict(
                    "this session is committed already (or solving): start a new one".into(),
                ));
            }
            if !session.coverage.ready {
                return Err(DeskError::Conflict(format!(
                    "coverage does not suffice yet ({}): move the board nearer and \
                     farther, to the edges of the view, and tilt it",
                    session.coverage.line()
                )));
            }
            session.state = SessionState::Solving;
            (Arc::clone(&session.collector), session.id)
        };
        let (desk, files_dir, view) =
            (Arc::clone(&self.desk), self.files_dir.clone(), live.clone());
        tokio::spawn(async move {
            let outcome = solve_and_swap(collector, files_dir, &head).await;
            let mut desk = desk.lock().unwrap_or_else(|p| p.into_inner());
            let committed = match outcome {
                Ok(committed) => Some(committed),
                Err(e) => {
                    if let Some(s) = desk.session.as_mut().filter(|s| s.id == id) {
                        s.error = Some(e.to_string());
                        s.state = SessionState::Stopped;
                    }
                    None
                }
            };
            if let Some(committed) = committed {
                desk.committed = Some(committed);
                if let Some(s) = desk.session.as_mut().filter(|s| s.id == id) {
                    s.state = SessionState::Committed;
                }
                tracing::info!(rig = ?view.rig_origin(), "live calibration swapped in");
            }
        });
        self.status(live)
    }

    #[cfg(not(feature = "opencv"))]
    pub async fn commit(&self, _live: &LiveView) -> Result<LiveStatus, DeskError> {
        Err(DeskError::FeatureMissing)
    }
}

/// The solve of a commit: the calibration, its files, its rig in the head feed.
#[cfg(feature = "opencv")]
async fn solve_and_swap(
    collector: Arc<Mutex<crate::calibration::live::LiveCollector>>,
    files_dir: Option<PathBuf>,
    head: &crate::head::HeadFeed,
) -> Result<Committed, DeskError> {
    use crate::geometry::RigOrigin;
    let solved = tokio::task::spawn_blocking(move || {
        let collector = collector.lock().unwrap_or_else(|p| p.into_inner());
        let report = collector.calibrate()?;
        let files = match &files_dir {
            Some(dir) => report
                .calibration
                .write_files(&dir.join(LIVE_CALIBRATION_FILE))?,
            None => Vec::new(),
        };
        Ok::<_, CalibrationError>((report.calibration, files))
    })
    .await
    .map_err(|e| DeskError::Unavailable(format!("the solver stopped: {e}")))?;
    let (calibration, files) = solved?;
    let at = Utc::now();
    let files: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    let rig = calibration.rig_replacing(
        &head.rest_rig(),
        RigOrigin::Live {
            at: at.to_rfc3339_opts(chrono::SecondsFormat::Secs, true),
            pairs: calibration.pairs,
            rms_px: calibration.stereo.rms_px,
            file: files
                .first()
                .cloned()
                .unwrap_or_else(|| "not saved: the server has no data directory".into()),
        },
    )?;
    head.swap_rest_rig(rig);
    Ok(Committed {
        at,
        pairs: calibration.pairs,
        rms_px: calibration.stereo.rms_px,
        fx: calibration.left.fx,
        fy: calibration.left.fy,
        baseline_m: calibration.stereo.baseline().0,
        files,
    })
}

#[cfg(feature = "opencv")]
fn no_pipeline() -> DeskError {
    DeskError::Unavailable("this server has no running pipeline to calibrate".into())
}

/// Feeds session `id` the cameras' latest pairs until it stops collecting.
#[cfg(feature = "opencv")]
async fn collect(desk: Arc<Mutex<Desk>>, id: u64, live: LiveView) {
    use crate::calibration::live::Look;
    use crate::frame::CameraId;
    use crate::pipeline::pairing::{ASSUMED_FRAME_PERIOD, PairTolerance};
    let tolerance = PairTolerance::Derived.for_period(ASSUMED_FRAME_PERIOD);
    let mut last_looked: Option<(u64, u64)> = None;
    let mut ticks = tokio::time::interval(std::time::Duration::from_millis(LOOK_INTERVAL_MS));
    loop {
        ticks.tick().await;
        let collector = {
            let desk = desk.lock().unwrap_or_else(|p| p.into_inner());
            match &desk.session {
                Some(s) if s.id == id && s.state == SessionState::Collecting => {
                    Arc::clone(&s.collector)
                }
                _ => return,
            }
        };
        let (Some(left), Some(right)) = (live.camera(CameraId::Left), live.camera(CameraId::Right))
        else {
            continue;
        };
        let seqs = (left.frame.seq, right.frame.seq);
        let skew = (left.frame.captured_at.0 - right.frame.captured_at.0).abs();
        if last_looked == Some(seqs) || skew > tolerance.0 {
            continue;
        }
        last_looked = Some(seqs);
        let looked = tokio::task::spawn_blocking(move || {
            let mut collector = collector.lock().unwrap_or_else(|p| p.into_inner());
            let look = collector.look(&left.frame, &right.frame);
            (look, collector.coverage(), collector.pairs_seen())
        })
        .await;
        let mut desk = desk.lock().unwrap_or_else(|p| p.into_inner());
        let Some(session) = desk.session.as_mut().filter(|s| s.id == id) else {
            return;
        };
        match looked {
            Ok((Ok(look), coverage, pairs_seen)) => {
                session.last_look = Some(match look {
                    Look::Kept(_) => "kept".to_string(),
                    Look::TooSimilar(_) => "too_similar".to_string(),
                    Look::NoBoard(eye) => format!("no board in the {eye} eye"),
                    Look::SearchGaveUp(eye) => format!(
                        "the {eye} eye's corner search took too long (a board partly out of view?)"
                    ),
                });
                session.coverage = coverage;
                session.pairs_seen = pairs_seen;
            }
            Ok((Err(e), ..)) => {
                session.error = Some(e.to_string());
                session.state = SessionState::Stopped;
                return;
            }
            Err(e) => {
                session.error = Some(format!("the corner finder stopped: {e}"));
                session.state = SessionState::Stopped;
                return;
            }
        }
    }
}
