//! Writing a stereo recording as one MCAP file that ROS 2 and Foxglove tools read.
//!
//! Topics (all CDR with `ros2msg` schemas, except the events):
//!
//! ```text
//! /ripley/left/image_raw     sensor_msgs/msg/Image, rgb8, frame ripley_left_optical
//! /ripley/left/camera_info   sensor_msgs/msg/CameraInfo, one per image, same stamp
//! /ripley/right/image_raw    … ripley_right_optical
//! /ripley/right/camera_info
//! /ripley/events             JSON, jsonschema: the pipeline's events (when recorded)
//! ```
//!
//! Images are raw `rgb8`: lossless, no per-frame image encoding on the capture
//! threads (a PNG encode is most of a frame period at 720×480), and every ROS and
//! Foxglove reader shows them without a codec; the chunks' zstd compression takes
//! the place of PNG's. Header stamps and log times are capture times on the wall
//! clock: the session's start (Unix time) plus the frame's session time.
//!
//! A metadata record named [`METADATA_NAME`] carries the rig and the sources, so
//! ripley's replay checks the frame size and geometry as it does for folders.

use super::ros::{self, CameraInfo, Header, Image, Stamp};
use crate::camera::record::{
    RecordError, RecordingSummary, StereoRecording, TrackSink, TrackTally,
};
use crate::frame::{CameraId, Frame};
use crate::geometry::{Rig, RigConfig};
use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

/// The metadata record ripley writes at the start of its MCAP files.
pub const METADATA_NAME: &str = "ripley.recording";
/// The metadata record with the totals, written when a recording ends normally.
pub const SUMMARY_METADATA_NAME: &str = "ripley.summary";
/// MCAP's profile name for ROS 2 bags.
const ROS2_PROFILE: &str = "ros2";
/// The raw encoding ripley writes.
const RGB8: &str = "rgb8";

/// The image topic ripley writes for `camera`.
pub fn image_topic(camera: CameraId) -> String {
    format!("/ripley/{camera}/image_raw")
}

/// The calibration topic ripley writes for `camera`.
pub fn camera_info_topic(camera: CameraId) -> String {
    format!("/ripley/{camera}/camera_info")
}

type McapFile = mcap::Writer<BufWriter<File>>;

/// The MCAP writer both eyes' threads share.
struct SharedWriter {
    path: PathBuf,
    writer: Mutex<McapFile>,
}

impl SharedWriter {
    fn error(&self, error: mcap::McapError) -> RecordError {
        RecordError::Mcap {
            path: self.path.clone(),
            reason: error.to_string(),
        }
    }

    fn with<T>(
        &self,
        write: impl FnOnce(&mut McapFile) -> mcap::McapResult<T>,
    ) -> Result<T, RecordError> {
        let mut writer = self.writer.lock().unwrap_or_else(PoisonError::into_inner);
        write(&mut writer).map_err(|e| self.error(e))
    }

    fn message(
        &self,
        channel_id: u16,
        sequence: u32,
        nanos: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: nanos,
            publish_time: nanos,
        };
        self.with(|w| w.write_to_known_channel(&header, data))
    }
}

/// One eye's channels in an MCAP recording.
pub struct McapTrack {
    tally: TrackTally,
    shared: Arc<SharedWriter>,
    rig: Rig,
    session_start_ns: u64,
    image_channel: u16,
    info_channel: u16,
}

impl McapTrack {
    /// Nanoseconds since the epoch of a session time (negative times clamp to the start).
    fn wall_nanos(&self, frame: &Frame) -> u64 {
        let offset = (frame.captured_at.seconds().max(0.0) * 1e9).round() as u64;
        self.session_start_ns.saturating_add(offset)
    }
}

impl TrackSink for McapTrack {
    fn tally(&self) -> &TrackTally {
        &self.tally
    }

    fn write(&mut self, frame: &Frame) -> Result<(), RecordError> {
        self.tally.admit(frame)?;
        let nanos = self.wall_nanos(frame);
        let header = Header {
            stamp: Stamp::from_nanos(nanos),
            frame_id: ros::optical_frame_id(frame.camera).to_owned(),
        };
        let image = Image {
            header: header.clone(),
            height: frame.height,
            width: frame.width,
            encoding: RGB8.into(),
            is_bigendian: 0,
            step: frame.width * 3,
            data: frame.pixels(),
        }
        .encode();
        let info = CameraInfo::of_rig(&self.rig, frame.camera, header).encode();
        // MCAP message sequence numbers are 32-bit and may wrap.
        let sequence = self.tally.frames() as u32;
        self.shared
            .message(self.image_channel, sequence, nanos, &image)?;
        self.shared
            .message(self.info_channel, sequence, nanos, &info)?;
        self.tally.count(frame);
        Ok(())
    }
}

/// An MCAP recording being written.
pub struct McapRecorder {
    shared: Arc<SharedWriter>,
    left: McapTrack,
    right: McapTrack,
}

impl McapRecorder {
    /// Creates `path` (which must not exist: recordings are never overwritten) with
    /// its schemas, channels and the [`METADATA_NAME`] record. `session_start_ns` is
    /// the wall-clock time of session time 0, nanoseconds since the Unix epoch.
    pub fn create(
        path: &Path,
        rig_config: &RigConfig,
        sources: [String; 2],
        source_config: &serde_json::Value,
        session_start_ns: u64,
    ) -> Result<Self, RecordError> {
        let rig = Rig::from_config(rig_config).map_err(|e| RecordError::Mcap {
            path: path.to_path_buf(),
            reason: format!("the rig cannot be recorded: {e}"),
        })?;
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|source| RecordError::Io {
                path: parent.to_path_buf(),
                source,
            })?;
        }
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|source| match source.kind() {
                std::io::ErrorKind::AlreadyExists => RecordError::Exists {
                    path: path.to_path_buf(),
                },
                _ => RecordError::Io {
                    path: path.to_path_buf(),
                    source,
                },
            })?;
        let writer = mcap::WriteOptions::new()
            .profile(ROS2_PROFILE)
            .library(format!("ripley {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(BufWriter::new(file))
            .map_err(|e| RecordError::Mcap {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })?;
        let shared = Arc::new(SharedWriter {
            path: path.to_path_buf(),
            writer: Mutex::new(writer),
        });
        let [left_source, right_source] = sources;
        let metadata = BTreeMap::from([
            (
                "created_by".to_owned(),
                format!("ripley {}", env!("CARGO_PKG_VERSION")),
            ),
            (
                "rig".to_owned(),
                serde_json::to_string(rig_config).unwrap_or_default(),
            ),
            ("left_source".to_owned(), left_source),
            ("right_source".to_owned(), right_source),
            ("source_config".to_owned(), source_config.to_string()),
            (
                "session_start_unix_ns".to_owned(),
                session_start_ns.to_string(),
            ),
        ]);
        let (image_schema, info_schema) = shared.with(|w| {
            w.write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.into(),
                metadata,
            })?;
            let image_schema =
                w.add_schema(ros::IMAGE, ros::ROS2MSG, ros::image_schema().as_bytes())?;
            let info_schema = w.add_schema(
                ros::CAMERA_INFO,
                ros::ROS2MSG,
                ros::camera_info_schema().as_bytes(),
            )?;
            Ok((image_schema, info_schema))
        })?;
        let track = |camera: CameraId| -> Result<McapTrack, RecordError> {
            let (image_channel, info_channel) = shared.with(|w| {
                let none = BTreeMap::new();
                Ok((
                    w.add_channel(image_schema, &image_topic(camera), ros::CDR, &none)?,
                    w.add_channel(info_schema, &camera_info_topic(camera), ros::CDR, &none)?,
                ))
            })?;
            Ok(McapTrack {
                tally: TrackTally::new(camera, (rig_config.width, rig_config.height)),
                shared: Arc::clone(&shared),
                rig: rig.clone(),
                session_start_ns,
                image_channel,
                info_channel,
            })
        };
        Ok(Self {
            left: track(CameraId::Left)?,
            right: track(CameraId::Right)?,
            shared,
        })
    }

    /// Writes a frame to its eye's channels.
    pub fn write(&mut self, frame: &Frame) -> Result<(), RecordError> {
        match frame.camera {
            CameraId::Left => self.left.write(frame),
            CameraId::Right => self.right.write(frame),
        }
    }
}

impl StereoRecording for McapRecorder {
    type Track = McapTrack;

    fn tracks(&mut self) -> (&mut McapTrack, &mut McapTrack) {
        (&mut self.left, &mut self.right)
    }

    /// Writes the totals as metadata, then MCAP's summary and footer.
    fn finish(self, skipped_bad_frames: u64) -> Result<RecordingSummary, RecordError> {
        let summary =
            RecordingSummary::of_tracks(self.left.tally(), self.right.tally(), skipped_bad_frames);
        let metadata = BTreeMap::from([
            ("left_frames".to_owned(), summary.left_frames.to_string()),
            ("right_frames".to_owned(), summary.right_frames.to_string()),
            (
                "skipped_bad_frames".to_owned(),
                summary.skipped_bad_frames.to_string(),
            ),
            ("duration_s".to_owned(), summary.duration_s.to_string()),
        ]);
        self.shared.with(|w| {
            w.write_metadata(&mcap::records::Metadata {
                name: SUMMARY_METADATA_NAME.into(),
                metadata,
            })?;
            w.finish().map(|_| ())
        })?;
        Ok(summary)
    }
}
