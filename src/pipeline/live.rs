//! What a running pipeline shows the outside (the API, the WebSocket streams, the
//! dashboard, `ripley simulate`): the event stream, the latest moment, the latest
//! camera views, the figures, the supervision status. The pipeline's last stage
//! feeds it through [`LiveFeed`]; readers hold a [`LiveView`].

use super::stats::StatsRegistry;
use super::supervisor::SupervisorStatus;
use crate::frame::{CameraId, Frame};
use crate::memory::event::Event;
use crate::situation::moment::Moment;
use crate::vision::region::Region;
use chrono::{DateTime, Utc};
use std::path::PathBuf;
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
    let feed = LiveFeed {
        events: events.clone(),
        moment: Arc::new(moment_tx),
        left: Arc::clone(&left),
        right: Arc::clone(&right),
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
}
