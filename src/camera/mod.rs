//! Camera sources: everything that delivers frames, behind one trait.
//!
//! * `synthetic` — the scenario-driven stereo world (the default; tests and demos),
//! * `v4l` — Video4Linux capture (cargo feature `v4l`),
//! * `replay` — a folder or an MCAP file written by `ripley record`, or an MCAP file
//!   of another tool ([`mcap`]).
//!
//! Sources are blocking (a V4L read blocks in the driver); the camera actor runs them
//! on a blocking thread and forwards frames, latest wins.

pub mod clock;
pub mod config;
pub mod convert;
pub mod mcap;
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
    #[error("camera {camera}: bad frame: {fault}")]
    BadFrame {
        camera: CameraId,
        #[source]
        fault: FrameFault,
    },
    /// A `[cameras]` setting that cannot work (no retry helps).
    #[error(transparent)]
    Config(#[from] config::ConfigError),
}

/// What is wrong with one frame the device delivered (the device itself is fine).
#[derive(Debug, Error, PartialEq, Eq)]
pub enum FrameFault {
    /// The driver set the buffer's error flag (a USB packet was lost mid-frame).
    #[error("the driver flagged the buffer as corrupt")]
    DriverFlagged,
    /// The driver filled less of the buffer than one frame takes.
    #[error("the driver filled {used} bytes of the buffer, a frame takes {needed}")]
    ShortBuffer {
        /// Bytes the driver reported used.
        used: usize,
        /// Bytes one frame of the negotiated format takes.
        needed: usize,
    },
    /// The bytes do not convert to an image of the stream's size (short, truncated or
    /// undecodable JPEG, another size).
    #[error(transparent)]
    Convert(#[from] convert::ConvertError),
    /// The pixels do not make a frame of the stream's size.
    #[error(transparent)]
    Frame(#[from] crate::frame::FrameError),
}

/// What a camera's consumer does about an error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorAction {
    /// Skip the frame and ask for the next: the device is fine.
    SkipFrame,
    /// Close the device and open it again after a back-off.
    Reopen,
    /// Stop: no retry can help (a setting the device cannot honour).
    Stop,
}

impl CameraError {
    /// Whether retrying the same source later can succeed.
    pub fn is_transient(&self) -> bool {
        self.action() != ErrorAction::Stop
    }

    /// Whether the error is one frame's (skip it), the device's (reopen) or the
    /// configuration's (stop).
    pub fn action(&self) -> ErrorAction {
        match self {
            CameraError::BadFrame { .. } => ErrorAction::SkipFrame,
            CameraError::Unavailable { .. } | CameraError::Disconnected { .. } => {
                ErrorAction::Reopen
            }
            CameraError::Unsupported { .. } | CameraError::Config(_) => ErrorAction::Stop,
        }
    }
}

/// Bad frames in a row after which the device counts as failed and is reopened: two
/// seconds of nothing but corrupt frames at 15 fps is a device fault, not bad luck.
pub const BAD_FRAMES_BEFORE_REOPEN: u32 = 30;

/// Counts bad frames in a row and says when they stop being the frames' fault.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BadFrameRun {
    in_a_row: u32,
}

impl BadFrameRun {
    /// A good frame ends the run.
    pub fn good(&mut self) {
        self.in_a_row = 0;
    }

    /// One more bad frame: skip it, or (after [`BAD_FRAMES_BEFORE_REOPEN`] in a row)
    /// reopen the device.
    pub fn bad(&mut self) -> ErrorAction {
        self.in_a_row = self.in_a_row.saturating_add(1);
        if self.in_a_row >= BAD_FRAMES_BEFORE_REOPEN {
            ErrorAction::Reopen
        } else {
            ErrorAction::SkipFrame
        }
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

    /// What the source knows of its device now; nothing for sources without one.
    fn status(&self) -> SourceStatus {
        SourceStatus::default()
    }
}

/// What a source knows of its device beyond the frames.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SourceStatus {
    /// The frame interval the device delivers at: the one the driver negotiated, not
    /// the one asked for (`None`: not known).
    pub frame_interval: Option<crate::units::Seconds>,
    /// Frames the driver dropped since the source opened (gaps in its sequence numbers).
    pub driver_drops: u64,
    /// The controls set at opening, as the device read them back.
    pub controls: Vec<ControlReading>,
}

/// A control set on a device, and what the device holds.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct ControlReading {
    /// The control's name in config (`exposure_auto`, ...).
    pub name: String,
    /// The value asked.
    pub asked: i64,
    /// The value read back after setting it (absent: the device would not say).
    pub read_back: Option<i64>,
}
pub mod synthetic;

#[cfg(test)]
mod tests {
    use super::*;

    fn bad() -> CameraError {
        CameraError::BadFrame {
            camera: CameraId::Left,
            fault: FrameFault::DriverFlagged,
        }
    }

    #[test]
    fn frame_faults_are_skipped_device_faults_reopen_settings_stop() {
        assert_eq!(bad().action(), ErrorAction::SkipFrame);
        let gone = CameraError::Disconnected {
            camera: CameraId::Left,
            source_name: "/dev/video0".into(),
            reason: "unplugged".into(),
        };
        assert_eq!(gone.action(), ErrorAction::Reopen);
        let busy = CameraError::Unavailable {
            camera: CameraId::Left,
            source_name: "/dev/video0".into(),
            reason: "busy".into(),
        };
        assert_eq!(busy.action(), ErrorAction::Reopen);
        let refused = CameraError::Unsupported {
            camera: CameraId::Left,
            reason: "no YUYV".into(),
        };
        assert_eq!(refused.action(), ErrorAction::Stop);
        assert!(!refused.is_transient());
        assert!(bad().is_transient() && gone.is_transient());
        assert!(bad().to_string().contains("flagged the buffer as corrupt"));
    }

    #[test]
    fn a_long_run_of_bad_frames_becomes_a_reopen_and_a_good_frame_ends_the_run() {
        let mut run = BadFrameRun::default();
        for _ in 1..BAD_FRAMES_BEFORE_REOPEN {
            assert_eq!(run.bad(), ErrorAction::SkipFrame);
        }
        run.good();
        for _ in 1..BAD_FRAMES_BEFORE_REOPEN {
            assert_eq!(run.bad(), ErrorAction::SkipFrame);
        }
        assert_eq!(run.bad(), ErrorAction::Reopen);
    }
}
