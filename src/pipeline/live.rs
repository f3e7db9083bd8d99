//! What a running pipeline shows the outside (the API, the WebSocket streams, the
//! dashboard, `ripley simulate`): the event stream, the latest moment, the latest
//! camera views, the figures, the supervision status. The pipeline's last stage
//! feeds it through [`LiveFeed`]; readers hold a [`LiveView`].

use super::flow::StreamEnds;
use super::pairing::{PairingFigures, PairingSnapshot};
use super::stats::StatsRegistry;
use super::supervisor::SupervisorStatus;
use crate::camera::{ControlReading, SourceStatus};
use crate::frame::{CameraId, Frame};
use crate::head::HeadFeed;
use crate::memory::event::Event;
use crate::situation::moment::Moment;
use crate::units::Seconds;
use crate::vision::region::Region;
use chrono::{DateTime, Utc};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};
use tokio::sync::{broadcast, watch};

/// Events kept for subscribers that fall behind; a slower one gets `lagged`.
pub const EVENT_BROADCAST_CAPACITY: usize = 4096;

/// One camera's latest view, for the dashboard's overlays.
#[derive(Clone, Debug)]
pub struct CameraView {
    /// The frame as the camera delivered it.
    pub frame: Frame,
    /// The hand regions the segmenter found in it.
    pub hand_regions: Vec<Region>,
    /// The object regions the segmenter found in it.
    pub object_regions: Vec<Region>,
    /// Hand tips found in this eye, pixels.
    pub hand_tips: Vec<crate::units::PixelPoint>,
}

/// What capture and stereo pairing went through, filled by the cameras and the stereo
/// stage, read by `/v1/health`.
#[derive(Debug, Default)]
pub struct CaptureFigures {
    pairing: std::sync::Mutex<PairingFigures>,
    eyes: [EyeFigures; 2],
    /// Which eyes' streams are over (told by the cameras, acted on by the pairer).
    pub ends: StreamEnds,
}

/// One eye's capture figures.
#[derive(Debug, Default)]
struct EyeFigures {
    bad_frames: AtomicU64,
    driver_drops: AtomicU64,
    frame_interval: std::sync::Mutex<Option<Seconds>>,
    controls: std::sync::Mutex<Vec<ControlReading>>,
}

/// `ripley_camera_bad_frames_total{camera}`: frames a camera delivered that were
/// corrupt, short or undecodable, skipped without reopening the device.
pub const BAD_FRAMES_METRIC: &str = "ripley_camera_bad_frames_total";

/// `ripley_camera_driver_drops_total{camera}`: frames the driver lost (gaps in its
/// buffer sequence numbers), over every opening of the device.
pub const DRIVER_DROPS_METRIC: &str = "ripley_camera_driver_drops_total";

/// One eye's capture figures, for the API.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct EyeSnapshot {
    /// `left` or `right`.
    pub camera: String,
    /// Frames skipped as corrupt, short or undecodable (the device stayed open).
    pub bad_frames: u64,
    /// Frames the driver lost (gaps in its sequence numbers), over every opening.
    pub driver_drops: u64,
    /// The frame interval the device delivers at, as negotiated with the driver
    /// (absent: not known yet), milliseconds.
    pub frame_interval_ms: Option<f64>,
    /// The V4L2 controls set at the device's last opening, as read back.
    pub controls: Vec<ControlReading>,
}

impl CaptureFigures {
    fn eye(&self, camera: CameraId) -> &EyeFigures {
        match camera {
            CameraId::Left => &self.eyes[0],
            CameraId::Right => &self.eyes[1],
        }
    }

    /// Counts a bad frame of `camera` (figures and metric).
    pub fn add_bad_frame(&self, camera: CameraId) {
        self.eye(camera).bad_frames.fetch_add(1, Ordering::Relaxed);
        metrics::counter!(BAD_FRAMES_METRIC, "camera" => camera.as_str()).increment(1);
    }

    /// Takes what an open source of `camera` reports; `reported_drops` is what this
    /// opening reported before (the source counts from its opening).
    pub fn note_source(&self, camera: CameraId, status: &SourceStatus, reported_drops: &mut u64) {
        let eye = self.eye(camera);
        let new_drops = status.driver_drops.saturating_sub(*reported_drops);
        if new_drops > 0 {
            *reported_drops = status.driver_drops;
            eye.driver_drops.fetch_add(new_drops, Ordering::Relaxed);
            metrics::counter!(DRIVER_DROPS_METRIC, "camera" => camera.as_str())
                .increment(new_drops);
        }
        *eye.frame_interval.lock().unwrap_or_else(|p| p.into_inner()) = status.frame_interval;
        let mut controls = eye.controls.lock().unwrap_or_else(|p| p.into_inner());
        if *controls != status.controls {
            controls.clone_from(&status.controls);
        }
    }

    /// The frame interval `camera`'s device delivers at, if known.
    pub fn frame_interval(&self, camera: CameraId) -> Option<Seconds> {
        *self
            .eye(camera)
            .frame_interval
            .lock()
            .unwrap_or_else(|p| p.into_inner())
    }

    /// Each eye's figures now, left first.
    pub fn eyes(&self) -> Vec<EyeSnapshot> {
        CameraId::BOTH
            .into_iter()
            .map(|camera| EyeSnapshot {
                camera: camera.to_string(),
                bad_frames: self.eye(camera).bad_frames.load(Ordering::Relaxed),
                driver_drops: self.eye(camera).driver_drops.load(Ordering::Relaxed),
                frame_interval_ms: self.frame_interval(camera).map(|i| i.0 * 1_000.0),
                controls: self
                    .eye(camera)
                    .controls
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .clone(),
            })
            .collect()
    }

    /// Changes the pairing's figures.
    pub fn update_pairing(&self, change: impl FnOnce(&mut PairingFigures)) {
        change(&mut self.pairing.lock().unwrap_or_else(|p| p.into_inner()));
    }

    /// The pairing's figures now.
    pub fn pairing(&self) -> PairingSnapshot {
        self.pairing
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .snapshot()
    }
}

/// The read side, cheap to clone.
#[derive(Clone)]
pub struct LiveView {
    /// Every stored event, in id order, as it is stored.
    pub events: broadcast::Sender<Arc<Event>>,
    /// The situation model now (after the event detectors filled its relations).
    pub moment: watch::Receiver<Arc<Moment>>,
    /// The left camera's latest view.
    pub left: Arc<RwLock<Option<Arc<CameraView>>>>,
    /// The right camera's latest view.
    pub right: Arc<RwLock<Option<Arc<CameraView>>>>,
    /// Every stage's figures.
    pub stats: StatsRegistry,
    /// The supervisor's report.
    pub status: watch::Receiver<SupervisorStatus>,
    /// The wall-clock instant of session time 0.
    pub session_start: DateTime<Utc>,
    /// The store file, for readers on their own connections.
    pub store_path: PathBuf,
    /// Capture and pairing figures.
    pub capture: Arc<CaptureFigures>,
    /// The head's pose stream (`PUT /v1/head`, the stream's `head` message); `None`
    /// for a view with no pipeline behind it.
    pub head: Option<Arc<HeadFeed>>,
    /// The objects' voxel models (`/v1/objects/{id}/shape`); `None` for a view with no
    /// pipeline behind it.
    pub shapes: Option<Arc<crate::situation::shape::ShapeBook>>,
}

/// The write side, held by the pipeline's last stages.
#[derive(Clone)]
pub struct LiveFeed {
    /// Where stored events go out, in id order.
    pub events: broadcast::Sender<Arc<Event>>,
    /// Where the latest moment goes out.
    pub moment: Arc<watch::Sender<Arc<Moment>>>,
    /// The left camera's latest view.
    pub left: Arc<RwLock<Option<Arc<CameraView>>>>,
    /// The right camera's latest view.
    pub right: Arc<RwLock<Option<Arc<CameraView>>>>,
    /// Capture and pairing figures.
    pub capture: Arc<CaptureFigures>,
}

impl LiveFeed {
    /// Sends stored events to the subscribers.
    pub fn publish_events(&self, events: &[Event]) {
        for e in events {
            // No subscriber is not an error.
            let _ = self.events.send(Arc::new(e.clone()));
        }
    }

    /// Makes `moment` the model now.
    pub fn publish_moment(&self, moment: Moment) {
        self.moment.send_replace(Arc::new(moment));
    }

    /// Makes `view` the latest of `camera`.
    pub fn publish_view(&self, camera: CameraId, view: CameraView) {
        let slot = match camera {
            CameraId::Left => &self.left,
            CameraId::Right => &self.right,
        };
        *slot.write().unwrap_or_else(|p| p.into_inner()) = Some(Arc::new(view));
    }
}

/// A connected feed and view.
pub fn live_channel(
    stats: StatsRegistry,
    status: watch::Receiver<SupervisorStatus>,
    session_start: DateTime<Utc>,
    store_path: PathBuf,
) -> (LiveFeed, LiveView) {
    let (events, _) = broadcast::channel(EVENT_BROADCAST_CAPACITY);
    let (moment_tx, moment_rx) = watch::channel(Arc::new(Moment::default()));
    let left = Arc::new(RwLock::new(None));
    let right = Arc::new(RwLock::new(None));
    let capture = Arc::new(CaptureFigures::default());
    let feed = LiveFeed {
        events: events.clone(),
        moment: Arc::new(moment_tx),
        left: Arc::clone(&left),
        right: Arc::clone(&right),
        capture: Arc::clone(&capture),
    };
    let view = LiveView {
        events,
        moment: moment_rx,
        left,
        right,
        stats,
        status,
        session_start,
        store_path,
        capture,
        head: None,
        shapes: None,
    };
    (feed, view)
}

impl LiveView {
    /// The latest view of `camera`, if a frame went through.
    pub fn camera(&self, camera: CameraId) -> Option<Arc<CameraView>> {
        let slot = match camera {
            CameraId::Left => &self.left,
            CameraId::Right => &self.right,
        };
        slot.read().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// Where the stereo rig's geometry came from (`ideal rig from [rig]` or the
    /// calibration file): the head's rest rig, which every stage ranges with.
    pub fn rig_origin(&self) -> Option<String> {
        self.head
            .as_ref()
            .map(|feed| feed.mount().rest().origin().to_string())
    }
}
