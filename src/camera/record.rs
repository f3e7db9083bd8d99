//! Recording what any pair of sources delivers, in a folder that [`super::replay`]
//! plays back:
//!
//! ```text
//! DIR/recording.json     manifest: format, rig, the sources and their config
//! DIR/left/index.csv     seq,t_s,file   (one line per frame, flushed as written)
//! DIR/left/000000.png    frames, PNG or JPEG
//! DIR/right/...
//! ```
//!
//! A cut-off recording stays readable: the manifest is written before the first frame
//! (and replaced atomically with totals at the end), each frame's file is complete
//! before its index line is written, and the index is flushed line by line.

use super::{CameraError, CameraSource};
use crate::frame::{CameraId, Frame};
use crate::geometry::RigConfig;
use crate::units::Seconds;
use image::ImageEncoder;
use serde::{Deserialize, Serialize};
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use thiserror::Error;

/// The manifest's file name inside a recording folder.
pub const MANIFEST_FILE: &str = "recording.json";
/// Each camera's timestamps file inside its folder.
pub const INDEX_FILE: &str = "index.csv";
/// The index's header line.
pub const INDEX_HEADER: &str = "seq,t_s,file";
/// The recording layout this code writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// JPEG quality when none is asked for: visually lossless for colour segmentation.
pub const DEFAULT_JPEG_QUALITY: u8 = 92;
/// Digits of a frame's file number: a day at 30 fps fits.
const FRAME_NUMBER_DIGITS: usize = 7;

/// How frames are stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrameImageFormat {
    /// Lossless: replay gives the very pixels recorded.
    Png,
    /// Lossy, about a tenth of the size.
    Jpeg,
}

impl FrameImageFormat {
    /// The file extension.
    pub fn extension(self) -> &'static str {
        match self {
            FrameImageFormat::Png => "png",
            FrameImageFormat::Jpeg => "jpg",
        }
    }
}

/// Choices for a recording.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecordOptions {
    /// PNG or JPEG frames.
    pub image_format: FrameImageFormat,
    /// JPEG quality 1–100 (ignored for PNG).
    pub jpeg_quality: u8,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self {
            image_format: FrameImageFormat::Png,
            jpeg_quality: DEFAULT_JPEG_QUALITY,
        }
    }
}

/// One camera's part of a recording.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraTrack {
    /// The source that delivered the frames ([`CameraSource::describe`]).
    pub source: String,
    /// The frames' folder, relative to the recording folder.
    pub dir: String,
}

/// Totals written when a recording ends normally; absent in a cut-off recording.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RecordingSummary {
    /// Frames written for the left eye.
    pub left_frames: u64,
    /// Frames written for the right eye.
    pub right_frames: u64,
    /// Frames a source delivered as bad (undecodable) and that were not written.
    pub skipped_bad_frames: u64,
    /// Capture time from the first to the last frame written, seconds.
    pub duration_s: f64,
}

/// `recording.json`: what a replay needs to know about the folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordingManifest {
    /// The layout version ([`FORMAT_VERSION`]).
    pub format_version: u32,
    /// The program that wrote it ("ripley 0.1.0").
    pub created_by: String,
    /// How frames are stored.
    pub image_format: FrameImageFormat,
    /// JPEG quality, when frames are JPEG.
    pub jpeg_quality: Option<u8>,
    /// The rig the frames were taken with: their size and geometry.
    pub rig: RigConfig,
    /// The left eye's track.
    pub left: CameraTrack,
    /// The right eye's track.
    pub right: CameraTrack,
    /// The `[cameras]` configuration that produced the recording, as written.
    pub source_config: serde_json::Value,
    /// Totals, once the recording ended normally.
    pub summary: Option<RecordingSummary>,
}

impl RecordingManifest {
    /// The track of `camera`.
    pub fn track(&self, camera: CameraId) -> &CameraTrack {
        match camera {
            CameraId::Left => &self.left,
            CameraId::Right => &self.right,
        }
    }
}

/// Why a recording could not be written.
#[derive(Debug, Error)]
pub enum RecordError {
    /// A file or folder could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// A frame could not be encoded.
    #[error("{path}: cannot encode frame: {reason}")]
    Encode {
        /// The frame's file.
        path: PathBuf,
        /// The encoder's message.
        reason: String,
    },
    /// The output folder holds something already; recordings are never overwritten.
    #[error("{path} is not empty: choose a new folder (recordings are never overwritten)")]
    NotEmpty {
        /// The folder.
        path: PathBuf,
    },
    /// A frame of another size than the rig's.
    #[error("{camera} frame {seq} is {width}x{height}, the rig says {rig_width}x{rig_height}")]
    WrongSize {
        /// The eye.
        camera: CameraId,
        /// The frame's sequence number.
        seq: u64,
        /// The frame's width.
        width: u32,
        /// The frame's height.
        height: u32,
        /// The rig's width.
        rig_width: u32,
        /// The rig's height.
        rig_height: u32,
    },
    /// A frame of one eye handed to the other eye's writer.
    #[error("a {found} frame was given to the {expected} track")]
    WrongCamera {
        /// The track's eye.
        expected: CameraId,
        /// The frame's eye.
        found: CameraId,
    },
    /// The MCAP file already exists; recordings are never overwritten.
    #[error("{path} exists: choose a new file (recordings are never overwritten)")]
    Exists {
        /// The file.
        path: PathBuf,
    },
    /// The MCAP writer failed.
    #[error("{path}: cannot write MCAP: {reason}")]
    Mcap {
        /// The MCAP file.
        path: PathBuf,
        /// The writer's message.
        reason: String,
    },
    /// A source failed for good while recording (the files so far stay readable).
    #[error("recording stopped: {0}")]
    Camera(#[from] CameraError),
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> RecordError + '_ {
    move |source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What every track checks and counts, whatever it writes to: frames must be of its
/// eye and of the rig's size.
#[derive(Clone, Debug)]
pub struct TrackTally {
    camera: CameraId,
    rig_size: (u32, u32),
    frames: u64,
    first_t: Option<f64>,
    last_t: Option<f64>,
}

impl TrackTally {
    /// A track of `camera` for frames of `rig_size` (width, height).
    pub fn new(camera: CameraId, rig_size: (u32, u32)) -> Self {
        Self {
            camera,
            rig_size,
            frames: 0,
            first_t: None,
            last_t: None,
        }
    }

    /// The track's eye.
    pub fn camera(&self) -> CameraId {
        self.camera
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Capture time from the first frame written to the last, seconds.
    pub fn duration_s(&self) -> f64 {
        match (self.first_t, self.last_t) {
            (Some(first), Some(last)) => last - first,
            _ => 0.0,
        }
    }

    /// Refuses a frame of the other eye or of another size than the rig's.
    pub fn admit(&self, frame: &Frame) -> Result<(), RecordError> {
        if frame.camera != self.camera {
            return Err(RecordError::WrongCamera {
                expected: self.camera,
                found: frame.camera,
            });
        }
        let (rig_width, rig_height) = self.rig_size;
        if (frame.width, frame.height) != self.rig_size {
            return Err(RecordError::WrongSize {
                camera: frame.camera,
                seq: frame.seq,
                width: frame.width,
                height: frame.height,
                rig_width,
                rig_height,
            });
        }
        Ok(())
    }

    /// Counts a frame written.
    pub fn count(&mut self, frame: &Frame) {
        let t = frame.captured_at.seconds();
        self.frames += 1;
        self.first_t.get_or_insert(t);
        self.last_t = Some(t);
    }
}

/// One eye's part of a recording being written: a folder track or MCAP channels.
pub trait TrackSink: Send {
    /// What it wrote so far.
    fn tally(&self) -> &TrackTally;
    /// Writes one frame of the track's eye.
    fn write(&mut self, frame: &Frame) -> Result<(), RecordError>;
}

/// A recording being written, in whichever format: two tracks, then totals.
pub trait StereoRecording {
    /// An eye's writer.
    type Track: TrackSink;
    /// The left and the right track.
    fn tracks(&mut self) -> (&mut Self::Track, &mut Self::Track);
    /// Ends the recording with its totals.
    fn finish(self, skipped_bad_frames: u64) -> Result<RecordingSummary, RecordError>;
}

impl RecordingSummary {
    /// The totals of two tracks.
    pub fn of_tracks(left: &TrackTally, right: &TrackTally, skipped_bad_frames: u64) -> Self {
        Self {
            left_frames: left.frames,
            right_frames: right.frames,
            skipped_bad_frames,
            duration_s: left.duration_s().max(right.duration_s()),
        }
    }
}

/// Writes one camera's frames and index.
pub struct TrackWriter {
    tally: TrackTally,
    dir: PathBuf,
    index_path: PathBuf,
    index: BufWriter<File>,
    options: RecordOptions,
}

impl TrackWriter {
    fn create(
        camera: CameraId,
        dir: PathBuf,
        options: RecordOptions,
        rig_size: (u32, u32),
    ) -> Result<Self, RecordError> {
        fs::create_dir_all(&dir).map_err(io_error(&dir))?;
        let index_path = dir.join(INDEX_FILE);
        let file = File::create(&index_path).map_err(io_error(&index_path))?;
        let mut index = BufWriter::new(file);
        writeln!(index, "{INDEX_HEADER}")
            .and_then(|()| index.flush())
            .map_err(io_error(&index_path))?;
        Ok(Self {
            tally: TrackTally::new(camera, rig_size),
            dir,
            index_path,
            index,
            options,
        })
    }
}

impl TrackSink for TrackWriter {
    fn tally(&self) -> &TrackTally {
        &self.tally
    }

    /// Writes the frame's image, then its index line (flushed), so the index never
    /// names a file that is not complete.
    fn write(&mut self, frame: &Frame) -> Result<(), RecordError> {
        self.tally.admit(frame)?;
        let name = format!(
            "{:0digits$}.{}",
            self.tally.frames,
            self.options.image_format.extension(),
            digits = FRAME_NUMBER_DIGITS
        );
        let path = self.dir.join(&name);
        encode_frame(&path, frame, self.options)?;
        let t = frame.captured_at.seconds();
        writeln!(self.index, "{},{},{}", frame.seq, t, name)
            .and_then(|()| self.index.flush())
            .map_err(io_error(&self.index_path))?;
        self.tally.count(frame);
        Ok(())
    }
}

fn encode_frame(path: &Path, frame: &Frame, options: RecordOptions) -> Result<(), RecordError> {
    let file = File::create(path).map_err(io_error(path))?;
    let mut out = BufWriter::new(file);
    let encoded = match options.image_format {
        FrameImageFormat::Png => image::codecs::png::PngEncoder::new_with_quality(
            &mut out,
            // Fast deflate: a 720x480 frame must be written within a frame period.
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::Adaptive,
        )
        .write_image(
            frame.pixels(),
            frame.width,
            frame.height,
            image::ExtendedColorType::Rgb8,
        ),
        FrameImageFormat::Jpeg => {
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, options.jpeg_quality)
                .encode(
                    frame.pixels(),
                    frame.width,
                    frame.height,
                    image::ExtendedColorType::Rgb8,
                )
        }
    };
    encoded.map_err(|e| RecordError::Encode {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    out.flush().map_err(io_error(path))
}

/// A recording folder being written.
pub struct Recorder {
    dir: PathBuf,
    manifest: RecordingManifest,
    left: TrackWriter,
    right: TrackWriter,
}

impl Recorder {
    /// Creates the folder (which must be new or empty), its manifest and both tracks.
    /// `sources` describes the left and right sources; `source_config` is the
    /// `[cameras]` configuration that opened them.
    pub fn create(
        dir: &Path,
        rig: &RigConfig,
        sources: [String; 2],
        source_config: serde_json::Value,
        options: RecordOptions,
    ) -> Result<Self, RecordError> {
        if dir.exists() {
            let mut entries = fs::read_dir(dir).map_err(io_error(dir))?;
            if entries.next().is_some() {
                return Err(RecordError::NotEmpty {
                    path: dir.to_path_buf(),
                });
            }
        }
        fs::create_dir_all(dir).map_err(io_error(dir))?;
        let [left_source, right_source] = sources;
        let manifest = RecordingManifest {
            format_version: FORMAT_VERSION,
            created_by: format!("ripley {}", env!("CARGO_PKG_VERSION")),
            image_format: options.image_format,
            jpeg_quality: (options.image_format == FrameImageFormat::Jpeg)
                .then_some(options.jpeg_quality),
            rig: rig.clone(),
            left: CameraTrack {
                source: left_source,
                dir: CameraId::Left.as_str().to_owned(),
            },
            right: CameraTrack {
                source: right_source,
                dir: CameraId::Right.as_str().to_owned(),
            },
            source_config,
            summary: None,
        };
        write_manifest(dir, &manifest)?;
        let size = (rig.width, rig.height);
        let track = |camera: CameraId| {
            TrackWriter::create(camera, dir.join(camera.as_str()), options, size)
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            left: track(CameraId::Left)?,
            right: track(CameraId::Right)?,
            manifest,
        })
    }

    /// The writer of `camera`'s track.
    pub fn track(&mut self, camera: CameraId) -> &mut TrackWriter {
        match camera {
            CameraId::Left => &mut self.left,
            CameraId::Right => &mut self.right,
        }
    }

    /// Writes a frame to its camera's track.
    pub fn write(&mut self, frame: &Frame) -> Result<(), RecordError> {
        self.track(frame.camera).write(frame)
    }

    /// Ends the recording: the manifest gets its totals.
    pub fn finish(mut self, skipped_bad_frames: u64) -> Result<RecordingSummary, RecordError> {
        let summary =
            RecordingSummary::of_tracks(&self.left.tally, &self.right.tally, skipped_bad_frames);
        self.manifest.summary = Some(summary.clone());
        write_manifest(&self.dir, &self.manifest)?;
        Ok(summary)
    }
}

impl StereoRecording for Recorder {
    type Track = TrackWriter;

    fn tracks(&mut self) -> (&mut TrackWriter, &mut TrackWriter) {
        (&mut self.left, &mut self.right)
    }

    fn finish(self, skipped_bad_frames: u64) -> Result<RecordingSummary, RecordError> {
        Recorder::finish(self, skipped_bad_frames)
    }
}

/// Writes the manifest through a temporary file and a rename, so a reader never sees
/// half of one.
fn write_manifest(dir: &Path, manifest: &RecordingManifest) -> Result<(), RecordError> {
    let path = dir.join(MANIFEST_FILE);
    let temporary = dir.join(format!("{MANIFEST_FILE}.tmp"));
    let json = serde_json::to_vec_pretty(manifest).map_err(|e| RecordError::Io {
        path: path.clone(),
        source: std::io::Error::other(e),
    })?;
    fs::write(&temporary, json).map_err(io_error(&temporary))?;
    fs::rename(&temporary, &path).map_err(io_error(&path))
}

/// How far a recording has come, for a progress display.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecordProgress {
    /// The eye that just wrote a frame.
    pub camera: CameraId,
    /// Frames that eye has written.
    pub frames: u64,
    /// Capture time that eye has covered, seconds.
    pub recorded_s: f64,
}

/// Records both sources into `recorder` until each has covered `length` of capture
/// time or ended, one thread per eye (encoding a frame takes a good part of a frame
/// period). Bad frames are skipped and counted; any other error stops both eyes, and
/// the files written so far stay a readable recording.
pub fn record_stereo<R: StereoRecording>(
    left: &mut dyn CameraSource,
    right: &mut dyn CameraSource,
    mut recorder: R,
    length: Seconds,
    progress: &(dyn Fn(RecordProgress) + Sync),
) -> Result<RecordingSummary, RecordError> {
    let (left_track, right_track) = recorder.tracks();
    let stop = AtomicBool::new(false);
    let (left_result, right_result) = std::thread::scope(|scope| {
        let left_run = scope.spawn(|| record_track(left, left_track, length, &stop, progress));
        let right_result = record_track(right, right_track, length, &stop, progress);
        let left_result = left_run.join().unwrap_or_else(|_| {
            Err(RecordError::Camera(CameraError::Disconnected {
                camera: CameraId::Left,
                source_name: "recorder".into(),
                reason: "the left recording thread panicked".into(),
            }))
        });
        (left_result, right_result)
    });
    match (left_result, right_result) {
        (Ok(left_bad), Ok(right_bad)) => recorder.finish(left_bad + right_bad),
        (Err(e), _) | (_, Err(e)) => Err(e),
    }
}

/// One eye's loop; returns the bad frames it skipped.
fn record_track(
    source: &mut dyn CameraSource,
    track: &mut impl TrackSink,
    length: Seconds,
    stop: &AtomicBool,
    progress: &(dyn Fn(RecordProgress) + Sync),
) -> Result<u64, RecordError> {
    let mut bad_frames = 0;
    let mut first_t = None;
    while !stop.load(Ordering::Relaxed) {
        let frame = match source.next_frame() {
            Ok(Some(frame)) => frame,
            Ok(None) => break,
            Err(CameraError::BadFrame { camera, fault }) => {
                tracing::warn!(%camera, %fault, "record: skipped a bad frame");
                bad_frames += 1;
                continue;
            }
            Err(e) => {
                stop.store(true, Ordering::Relaxed);
                return Err(e.into());
            }
        };
        let t = frame.captured_at.seconds();
        let start = *first_t.get_or_insert(t);
        if t - start >= length.0 {
            break;
        }
        if let Err(e) = track.write(&frame) {
            stop.store(true, Ordering::Relaxed);
            return Err(e);
        }
        progress(RecordProgress {
            camera: track.tally().camera,
            frames: track.tally().frames,
            recorded_s: t - start,
        });
    }
    Ok(bad_frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::replay::{Replay, ReplayOptions, ReplaySpeed};
    use crate::frame::SessionTime;
    use std::sync::Mutex;

    fn rig() -> RigConfig {
        RigConfig {
            width: 4,
            height: 2,
            ..RigConfig::default()
        }
    }

    fn frame(camera: CameraId, seq: u64, t: f64) -> Frame {
        Frame::new(camera, seq, SessionTime(t), 4, 2, vec![seq as u8; 24]).unwrap()
    }

    fn recorder(dir: &Path) -> Recorder {
        Recorder::create(
            dir,
            &rig(),
            ["a".into(), "b".into()],
            serde_json::Value::Null,
            RecordOptions::default(),
        )
        .unwrap()
    }

    #[test]
    fn index_lines_are_on_disk_as_soon_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let mut rec = recorder(dir.path());
        rec.write(&frame(CameraId::Left, 7, 0.5)).unwrap();
        let index = std::fs::read_to_string(dir.path().join("left/index.csv")).unwrap();
        assert_eq!(index, "seq,t_s,file\n7,0.5,0000000.png\n");
        let manifest: RecordingManifest =
            serde_json::from_slice(&std::fs::read(dir.path().join(MANIFEST_FILE)).unwrap())
                .unwrap();
        assert_eq!(manifest.rig, rig());
        assert_eq!(manifest.summary, None);
    }

    #[test]
    fn refuses_a_folder_in_use_and_frames_that_do_not_fit() {
        let dir = tempfile::tempdir().unwrap();
        let mut rec = recorder(dir.path());
        let wrong = Frame::new(CameraId::Left, 0, SessionTime(0.0), 2, 2, vec![0; 12]).unwrap();
        assert_eq!(
            rec.write(&wrong).unwrap_err().to_string(),
            "left frame 0 is 2x2, the rig says 4x2"
        );
        let misplaced = frame(CameraId::Right, 0, 0.0);
        assert!(matches!(
            rec.track(CameraId::Left).write(&misplaced),
            Err(RecordError::WrongCamera { .. })
        ));
        let again = Recorder::create(
            dir.path(),
            &rig(),
            ["a".into(), "b".into()],
            serde_json::Value::Null,
            RecordOptions::default(),
        );
        assert!(matches!(again, Err(RecordError::NotEmpty { .. })));
    }

    #[test]
    fn record_stereo_stops_after_the_asked_length_and_writes_totals() {
        let source_dir = tempfile::tempdir().unwrap();
        let mut rec = recorder(source_dir.path());
        for seq in 0..30 {
            for camera in CameraId::BOTH {
                rec.write(&frame(camera, seq, seq as f64 * 0.1)).unwrap();
            }
        }
        rec.finish(0).unwrap();
        let replay = Replay::open(
            source_dir.path(),
            ReplayOptions {
                speed: ReplaySpeed::Fast,
                pair_tolerance: crate::pipeline::pairing::PairTolerance::Fixed(Seconds(0.02)),
            },
        )
        .unwrap();
        let (mut left, mut right) = replay.sources();
        let out = tempfile::tempdir().unwrap();
        let out_dir = out.path().join("copy");
        let seen = Mutex::new(0u64);
        let summary = record_stereo(
            &mut left,
            &mut right,
            recorder(&out_dir),
            Seconds(1.0),
            &|_| {
                *seen.lock().unwrap() += 1;
            },
        )
        .unwrap();
        // Frames at 0.0 .. 0.9 s: ten per eye.
        assert_eq!((summary.left_frames, summary.right_frames), (10, 10));
        assert!((summary.duration_s - 0.9).abs() < 1e-9);
        assert_eq!(*seen.lock().unwrap(), 20);
        let copy = Replay::open(
            &out_dir,
            ReplayOptions {
                speed: ReplaySpeed::Fast,
                pair_tolerance: crate::pipeline::pairing::PairTolerance::Fixed(Seconds(0.02)),
            },
        )
        .unwrap();
        assert_eq!(copy.stats().pairs, 10);
        assert_eq!(
            copy.manifest().and_then(|m| m.summary.clone()),
            Some(summary)
        );
    }
}
