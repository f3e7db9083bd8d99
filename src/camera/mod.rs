//! Camera sources: everything that delivers frames, behind one trait.
//!
//! * `synthetic` — the scenario-driven stereo world (the default; tests and demos),
//! * `v4l` — Video4Linux capture (cargo feature `v4l`),
//! * `replay` — a folder written by `ripley record`.
//!
//! Sources are blocking (a V4L read blocks in the driver); the camera actor runs them
//! on a blocking thread and forwards frames, latest wins.

pub mod clock;
pub mod config;
pub mod convert;
pub mod record;
pub mod replay;
pub mod retry;
#[cfg(feature = "v4l")]
pub mod v4l;

use crate::frame::{CameraId, Frame};
use thiserror::Error;

/// Why a source could not deliver a frame.
#[derive(Debug, Error)]
pub enum CameraError {
    /// The device or recording is not there or cannot be opened (retry with back-off).
    #[error("camera {camera}: {source_name} is unavailable: {reason}")]
    Unavailable {
        camera: CameraId,
        source_name: String,
        reason: String,
    },
    /// The source was delivering and stopped (unplugged, I/O error): retry with back-off.
    #[error("camera {camera}: {source_name} disconnected: {reason}")]
    Disconnected {
        camera: CameraId,
        source_name: String,
        reason: String,
    },
    /// A configuration the source cannot honour (no retry helps).
    #[error("camera {camera}: {reason}")]
    Unsupported { camera: CameraId, reason: String },
    /// One frame could not be decoded or was malformed; the next may be fine.
    #[error("camera {camera}: bad frame: {reason}")]
    BadFrame { camera: CameraId, reason: String },
    /// A `[cameras]` setting that cannot work (no retry helps).
    #[error(transparent)]
    Config(#[from] config::ConfigError),
}

impl CameraError {
    /// Whether retrying the same source later can succeed.
    pub fn is_transient(&self) -> bool {
        !matches!(
            self,
            CameraError::Unsupported { .. } | CameraError::Config(_)
        )
    }
}

/// Anything that delivers frames of one camera.
pub trait CameraSource: Send {
    /// Which eye this source feeds.
    fn camera(&self) -> CameraId;

    /// A short human description ("synthetic: demo.toml", "/dev/video0 640x480 YUYV").
    fn describe(&self) -> String;

    /// The next frame, blocking until it is there. `Ok(None)` means the stream ended
    /// (a scenario or recording is over).
    fn next_frame(&mut self) -> Result<Option<Frame>, CameraError>;
}
pub mod synthetic;
