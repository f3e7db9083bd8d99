//! A camera frame: RGB8 pixels with the metadata every stage needs.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::sync::Arc;

/// Which eye of the stereo head.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum CameraId {
    Left,
    Right,
}

impl CameraId {
    pub const BOTH: [CameraId; 2] = [CameraId::Left, CameraId::Right];

    pub fn as_str(self) -> &'static str {
        match self {
            CameraId::Left => "left",
            CameraId::Right => "right",
        }
    }

    pub fn other(self) -> CameraId {
        match self {
            CameraId::Left => CameraId::Right,
            CameraId::Right => CameraId::Left,
        }
    }
}

impl fmt::Display for CameraId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for CameraId {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "left" => Ok(CameraId::Left),
            "right" => Ok(CameraId::Right),
            other => Err(format!(
                "unknown camera '{other}' (expected 'left' or 'right')"
            )),
        }
    }
}

/// Capture time: seconds since the session (or scenario) started. Wall-clock times
/// are derived from it and the session's start instant at the edges (API, store).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, PartialOrd, Serialize, Deserialize, utoipa::ToSchema,
)]
#[serde(transparent)]
pub struct SessionTime(pub f64);

impl SessionTime {
    pub fn seconds(self) -> f64 {
        self.0
    }

    /// This host's wall clock now, on the clock of a session that began at `start`.
    pub fn now(start: DateTime<Utc>) -> Self {
        SessionTime(seconds_between(start, Utc::now()))
    }
}

/// Seconds from `from` to `to` (negative when `to` is earlier), to the microsecond.
pub fn seconds_between(from: DateTime<Utc>, to: DateTime<Utc>) -> f64 {
    let delta = to - from;
    delta
        .num_microseconds()
        .map_or(delta.num_milliseconds() as f64 / 1e3, |us| us as f64 / 1e6)
}

/// Errors in building a frame from raw parts.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum FrameError {
    #[error("frame is empty ({width}x{height})")]
    Empty { width: u32, height: u32 },
    #[error("frame of {width}x{height} RGB8 needs {expected} bytes, found {found}")]
    WrongLength {
        width: u32,
        height: u32,
        expected: usize,
        found: usize,
    },
}

/// One RGB8 image from one camera. The pixel buffer is shared (`Arc`), so handing a
/// frame to both segmenters of a camera and to the dashboard copies no pixels.
#[derive(Clone)]
pub struct Frame {
    pub camera: CameraId,
    /// Per-camera sequence number, counting from 0 at the source's start.
    pub seq: u64,
    pub captured_at: SessionTime,
    pub width: u32,
    pub height: u32,
    /// Row-major RGB8, `width * height * 3` bytes.
    pixels: Arc<[u8]>,
}

impl Frame {
    pub fn new(
        camera: CameraId,
        seq: u64,
        captured_at: SessionTime,
        width: u32,
        height: u32,
        pixels: impl Into<Arc<[u8]>>,
    ) -> Result<Self, FrameError> {
        let pixels = pixels.into();
        if width == 0 || height == 0 {
            return Err(FrameError::Empty { width, height });
        }
        let expected = width as usize * height as usize * 3;
        if pixels.len() != expected {
            return Err(FrameError::WrongLength {
                width,
                height,
                expected,
                found: pixels.len(),
            });
        }
        Ok(Self {
            camera,
            seq,
            captured_at,
            width,
            height,
            pixels,
        })
    }

    pub fn pixels(&self) -> &[u8] {
        &self.pixels
    }

    pub fn shared_pixels(&self) -> Arc<[u8]> {
        Arc::clone(&self.pixels)
    }
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Frame")
            .field("camera", &self.camera)
            .field("seq", &self.seq)
            .field("captured_at", &self.captured_at)
            .field("width", &self.width)
            .field("height", &self.height)
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrong_length_names_sizes() {
        let e = Frame::new(CameraId::Left, 0, SessionTime(0.0), 4, 2, vec![0u8; 10]).unwrap_err();
        assert_eq!(e.to_string(), "frame of 4x2 RGB8 needs 24 bytes, found 10");
        assert!(matches!(
            Frame::new(CameraId::Left, 0, SessionTime(0.0), 0, 2, vec![]),
            Err(FrameError::Empty { .. })
        ));
        assert!(Frame::new(CameraId::Right, 3, SessionTime(1.5), 4, 2, vec![0u8; 24]).is_ok());
    }
}
