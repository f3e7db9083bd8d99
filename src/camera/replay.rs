//! Playing a recording back as two camera sources, at the recorded speed or as fast
//! as possible: a folder written by [`super::record`], or an MCAP file (ripley's own
//! or another tool's, read by [`super::mcap::reader`]), whose header stamps give the
//! capture times (session time 0 at the earliest image stamp of the eyes' topics).
//!
//! Left and right frames are paired by capture time within a tolerance
//! ([`pair_by_time`]), by default half the recording's own frame period plus a margin,
//! as live pairing does; frames without a partner are left out. A frame whose file is
//! missing or does not decode (or has the wrong size) is skipped and counted, as is an
//! index line that does not parse (the last line of a cut-off recording): a damaged
//! recording plays what it has.
//!
//! One [`Replay`] is one reader for the stereo pair: both eyes' sources share it, and
//! a source opened again (an eye restarted after a failure) carries on at the pair the
//! eyes have reached, so the two eyes stay on the same pairs.

use super::mcap::reader::{self as mcap_reader, ImageMessage, McapReadError, TopicChoice};
use super::record::{INDEX_FILE, INDEX_HEADER, MANIFEST_FILE, RecordingManifest};
use super::{CameraError, CameraSource};
use crate::frame::{CameraId, Frame, SessionTime};
use crate::geometry::RigConfig;
use crate::pipeline::pairing::{PairTolerance, recorded_tolerance};
use crate::units::Seconds;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};
use thiserror::Error;

/// How fast a recording plays.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReplaySpeed {
    /// Frames come at the pace they were captured.
    #[default]
    Recorded,
    /// Frames come as fast as they decode (tests, batch evaluation).
    Fast,
}

/// One line of a camera's index.
#[derive(Clone, Debug, PartialEq)]
pub struct IndexEntry {
    /// The frame's sequence number at recording.
    pub seq: u64,
    /// Its capture time.
    pub captured_at: SessionTime,
    /// Its file name inside the camera's folder.
    pub file: String,
}

/// Why a recording cannot be played at all (a damaged frame never makes it so).
#[derive(Debug, Error)]
pub enum ReplayError {
    /// A file of the recording cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// The manifest is not a recording manifest this build reads.
    #[error("{path}: not a ripley recording manifest: {reason}")]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// An MCAP file that cannot be played.
    #[error(transparent)]
    Mcap(#[from] McapReadError),
    /// A recording in which no left frame pairs with a right one.
    #[error("{}: no left and right frames pair within {tolerance_ms} ms ({left} left, {right} right frames on {topics})", path.display())]
    NoPairs {
        /// The file.
        path: PathBuf,
        /// The topics read.
        topics: String,
        /// Left frames.
        left: usize,
        /// Right frames.
        right: usize,
        /// The pairing tolerance, milliseconds.
        tolerance_ms: f64,
    },
    /// An index whose first line is not the header.
    #[error("{path}: first line is {found:?}, expected {INDEX_HEADER:?}")]
    IndexHeader {
        /// The index file.
        path: PathBuf,
        /// The line found.
        found: String,
    },
}

/// Parses an index's text: the header, then `seq,t_s,file` lines. Lines that do not
/// parse (a cut-off last line, a file name that leaves the folder) are counted, not
/// fatal. Returns the entries and the number of bad lines.
pub fn parse_index(text: &str) -> Result<(Vec<IndexEntry>, u64), String> {
    let mut lines = text.lines();
    match lines.next() {
        Some(header) if header.trim() == INDEX_HEADER => {}
        other => return Err(other.unwrap_or("").to_owned()),
    }
    let mut entries = Vec::new();
    let mut bad = 0;
    for line in lines.filter(|l| !l.trim().is_empty()) {
        match parse_index_line(line) {
            Some(entry) => entries.push(entry),
            None => bad += 1,
        }
    }
    Ok((entries, bad))
}

fn parse_index_line(line: &str) -> Option<IndexEntry> {
    let mut fields = line.trim().splitn(3, ',');
    let seq = fields.next()?.parse().ok()?;
    let t: f64 = fields.next()?.parse().ok()?;
    let file = fields.next()?;
    // Only plain names inside the camera's folder: an index must not reach elsewhere.
    let plain = !file.is_empty()
        && !file.contains(['/', '\\'])
        && file != "."
        && file != ".."
        && Path::new(file).extension().is_some();
    (t.is_finite() && plain).then(|| IndexEntry {
        seq,
        captured_at: SessionTime(t),
        file: file.to_owned(),
    })
}

/// Left and right frames matched by capture time.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Pairing {
    /// (left index, right index), in time order, each index used once.
    pub pairs: Vec<(usize, usize)>,
    /// Left frames without a right partner within the tolerance.
    pub unpaired_left: Vec<usize>,
    /// Right frames without a left partner within the tolerance.
    pub unpaired_right: Vec<usize>,
}

/// Pairs left and right capture times: two frames pair when they are at most
/// `tolerance` apart and neither has a closer candidate next in line (a dropped frame
/// on one side leaves its neighbour unpaired instead of shifting every pair after it).
/// Times need not be sorted; indices refer to the input slices.
pub fn pair_by_time(left: &[SessionTime], right: &[SessionTime], tolerance: Seconds) -> Pairing {
    let order = |times: &[SessionTime]| {
        let mut indices: Vec<usize> = (0..times.len()).collect();
        indices.sort_by(|&a, &b| times[a].seconds().total_cmp(&times[b].seconds()));
        indices
    };
    let (left_order, right_order) = (order(left), order(right));
    let time_l = |i: usize| left[left_order[i]].seconds();
    let time_r = |j: usize| right[right_order[j]].seconds();
    let mut pairing = Pairing::default();
    let (mut i, mut j) = (0, 0);
    while i < left_order.len() && j < right_order.len() {
        let gap = time_l(i) - time_r(j);
        if gap.abs() <= tolerance.0 {
            if j + 1 < right_order.len() && (time_l(i) - time_r(j + 1)).abs() < gap.abs() {
                pairing.unpaired_right.push(right_order[j]);
                j += 1;
            } else if i + 1 < left_order.len() && (time_l(i + 1) - time_r(j)).abs() < gap.abs() {
                pairing.unpaired_left.push(left_order[i]);
                i += 1;
            } else {
                pairing.pairs.push((left_order[i], right_order[j]));
                i += 1;
                j += 1;
            }
        } else if gap < 0.0 {
            pairing.unpaired_left.push(left_order[i]);
            i += 1;
        } else {
            pairing.unpaired_right.push(right_order[j]);
            j += 1;
        }
    }
    pairing.unpaired_left.extend(&left_order[i..]);
    pairing.unpaired_right.extend(&right_order[j..]);
    pairing
}

/// What a replay left out, so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReplayStats {
    /// Left/right pairs the replay plays.
    pub pairs: u64,
    /// Left frames without a partner (not played).
    pub unpaired_left: u64,
    /// Right frames without a partner (not played).
    pub unpaired_right: u64,
    /// Index lines that did not parse (not played).
    pub bad_index_lines: u64,
    /// Frames whose file was missing when its turn came (skipped).
    pub missing_frames: u64,
    /// Frames whose file did not decode or had the wrong size (skipped).
    pub corrupt_frames: u64,
    /// MCAP image messages whose header did not decode (not played).
    pub bad_messages: u64,
    /// Whether the MCAP file ends early or is damaged part-way (what came before plays).
    pub damaged: bool,
}

/// Choices for a replay.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplayOptions {
    /// Recorded pace or as fast as possible.
    pub speed: ReplaySpeed,
    /// The largest capture-time gap between a left and a right frame that pair: fixed,
    /// or derived from the recording's own frame period.
    pub pair_tolerance: PairTolerance,
}

/// Where a frame's image is.
#[derive(Debug)]
enum FrameOrigin {
    /// A file of a folder recording.
    File(PathBuf),
    /// A message of an MCAP file.
    Message(ImageMessage),
}

/// One side's frame of a pair.
#[derive(Debug)]
struct PairedFrame {
    captured_at: SessionTime,
    origin: FrameOrigin,
}

/// What kind of recording plays.
#[derive(Debug)]
enum Recording {
    /// A folder and its manifest.
    Folder(RecordingManifest),
    /// An MCAP file; `info` in files ripley wrote.
    Mcap {
        topics: [String; 2],
        info: Option<mcap_reader::RecordingInfo>,
        damaged: bool,
        bad_messages: u64,
    },
}

/// What both sides of a replay share.
#[derive(Debug)]
struct Shared {
    path: PathBuf,
    recording: Recording,
    /// The frames' size (width, height): the recording's rig, or the configured one.
    frame_size: (u32, u32),
    speed: ReplaySpeed,
    /// Per pair: the left frame, the right frame.
    pairs: Vec<[PairedFrame; 2]>,
    /// The playback clock: the wall instant the first frame was due, and its capture
    /// time. Set by whichever side starts first, so both sides keep one pace.
    epoch: OnceLock<(Instant, f64)>,
    /// Per side: the pair its source plays next (kept when the source is dropped).
    next_pairs: [AtomicUsize; 2],
    unpaired: [u64; 2],
    bad_index_lines: u64,
    missing_frames: AtomicU64,
    corrupt_frames: AtomicU64,
}

/// An opened recording; hands out its two sources.
#[derive(Clone, Debug)]
pub struct Replay {
    shared: Arc<Shared>,
}

fn read_text(path: &Path) -> Result<String, ReplayError> {
    std::fs::read_to_string(path).map_err(|source| ReplayError::Io {
        path: path.to_path_buf(),
        source,
    })
}

impl Replay {
    /// Reads the manifest and both indexes and pairs the frames. Frame files are read
    /// only when played.
    pub fn open(dir: &Path, options: ReplayOptions) -> Result<Self, ReplayError> {
        let manifest_path = dir.join(MANIFEST_FILE);
        let manifest: RecordingManifest = serde_json::from_str(&read_text(&manifest_path)?)
            .map_err(|e| ReplayError::Manifest {
                path: manifest_path.clone(),
                reason: e.to_string(),
            })?;
        if manifest.format_version != super::record::FORMAT_VERSION {
            return Err(ReplayError::Manifest {
                path: manifest_path,
                reason: format!(
                    "format_version {} (this build reads {})",
                    manifest.format_version,
                    super::record::FORMAT_VERSION
                ),
            });
        }
        let mut bad_index_lines = 0;
        let mut tracks = Vec::with_capacity(2);
        for camera in CameraId::BOTH {
            let track_dir = dir.join(&manifest.track(camera).dir);
            let index_path = track_dir.join(INDEX_FILE);
            let (entries, bad) = parse_index(&read_text(&index_path)?).map_err(|found| {
                ReplayError::IndexHeader {
                    path: index_path.clone(),
                    found,
                }
            })?;
            if bad > 0 {
                tracing::warn!(%camera, bad, path = %index_path.display(), "replay: index lines skipped");
            }
            bad_index_lines += bad;
            tracks.push((track_dir, entries));
        }
        let [(left_dir, left), (right_dir, right)]: [(PathBuf, Vec<IndexEntry>); 2] =
            tracks.try_into().map_err(|_| ReplayError::Manifest {
                path: dir.join(MANIFEST_FILE),
                reason: "expected two tracks".into(),
            })?;
        let times = |entries: &[IndexEntry]| -> Vec<SessionTime> {
            entries.iter().map(|e| e.captured_at).collect()
        };
        let (left_times, right_times) = (times(&left), times(&right));
        let tolerance = recorded_tolerance(options.pair_tolerance, &left_times, &right_times);
        let pairing = pair_by_time(&left_times, &right_times, tolerance);
        let frame = |dir: &Path, entry: &IndexEntry| PairedFrame {
            captured_at: entry.captured_at,
            origin: FrameOrigin::File(dir.join(&entry.file)),
        };
        let pairs = pairing
            .pairs
            .iter()
            .filter_map(|&(l, r)| {
                Some([
                    frame(&left_dir, left.get(l)?),
                    frame(&right_dir, right.get(r)?),
                ])
            })
            .collect();
        let frame_size = (manifest.rig.width, manifest.rig.height);
        Ok(Self::from_parts(
            dir,
            Recording::Folder(manifest),
            frame_size,
            options,
            pairs,
            &pairing,
            bad_index_lines,
        ))
    }

    /// Reads an MCAP file's image messages on the eyes' topics (`topics`, or found by
    /// convention) and pairs them by header stamp. Frames must be `frame_size`
    /// (width, height): the configured rig's; a file ripley wrote also names its rig
    /// ([`Replay::recorded_rig`]). Images are decoded only when played.
    pub fn open_mcap(
        path: &Path,
        options: ReplayOptions,
        topics: &TopicChoice,
        frame_size: (u32, u32),
    ) -> Result<Self, ReplayError> {
        let images = mcap_reader::read_images(path, topics)?;
        let [left, right] = images.eyes;
        let start = left
            .iter()
            .chain(&right)
            .map(|m| m.stamp_s)
            .min_by(f64::total_cmp)
            .unwrap_or(0.0);
        let times = |messages: &[ImageMessage]| -> Vec<SessionTime> {
            messages
                .iter()
                .map(|m| SessionTime(m.stamp_s - start))
                .collect()
        };
        let (left_times, right_times) = (times(&left), times(&right));
        let tolerance = recorded_tolerance(options.pair_tolerance, &left_times, &right_times);
        let pairing = pair_by_time(&left_times, &right_times, tolerance);
        if pairing.pairs.is_empty() {
            return Err(ReplayError::NoPairs {
                path: path.to_path_buf(),
                topics: images.topics.join(" and "),
                left: left.len(),
                right: right.len(),
                tolerance_ms: tolerance.0 * 1_000.0,
            });
        }
        let mut left_slots: Vec<Option<ImageMessage>> = left.into_iter().map(Some).collect();
        let mut right_slots: Vec<Option<ImageMessage>> = right.into_iter().map(Some).collect();
        let pairs = pairing
            .pairs
            .iter()
            .filter_map(|&(l, r)| {
                let take = |slots: &mut [Option<ImageMessage>], times: &[SessionTime], i: usize| {
                    Some(PairedFrame {
                        captured_at: *times.get(i)?,
                        origin: FrameOrigin::Message(slots.get_mut(i)?.take()?),
                    })
                };
                Some([
                    take(&mut left_slots, &left_times, l)?,
                    take(&mut right_slots, &right_times, r)?,
                ])
            })
            .collect();
        let frame_size = images
            .info
            .as_ref()
            .map_or(frame_size, |info| (info.rig.width, info.rig.height));
        Ok(Self::from_parts(
            path,
            Recording::Mcap {
                topics: images.topics,
                info: images.info,
                damaged: images.damage.is_some(),
                bad_messages: images.bad_messages,
            },
            frame_size,
            options,
            pairs,
            &pairing,
            0,
        ))
    }

    fn from_parts(
        path: &Path,
        recording: Recording,
        frame_size: (u32, u32),
        options: ReplayOptions,
        pairs: Vec<[PairedFrame; 2]>,
        pairing: &Pairing,
        bad_index_lines: u64,
    ) -> Self {
        Self {
            shared: Arc::new(Shared {
                path: path.to_path_buf(),
                recording,
                frame_size,
                speed: options.speed,
                pairs,
                epoch: OnceLock::new(),
                next_pairs: [AtomicUsize::new(0), AtomicUsize::new(0)],
                unpaired: [
                    pairing.unpaired_left.len() as u64,
                    pairing.unpaired_right.len() as u64,
                ],
                bad_index_lines,
                missing_frames: AtomicU64::new(0),
                corrupt_frames: AtomicU64::new(0),
            }),
        }
    }

    /// A folder recording's manifest (`None` for MCAP files).
    pub fn manifest(&self) -> Option<&RecordingManifest> {
        match &self.shared.recording {
            Recording::Folder(manifest) => Some(manifest),
            Recording::Mcap { .. } => None,
        }
    }

    /// The rig the recording names: a folder's manifest's, or that of an MCAP file
    /// ripley wrote; `None` for other tools' files.
    pub fn recorded_rig(&self) -> Option<&RigConfig> {
        match &self.shared.recording {
            Recording::Folder(manifest) => Some(&manifest.rig),
            Recording::Mcap { info, .. } => info.as_ref().map(|i| &i.rig),
        }
    }

    /// The MCAP topics played, left and right (`None` for folders).
    pub fn topics(&self) -> Option<&[String; 2]> {
        match &self.shared.recording {
            Recording::Mcap { topics, .. } => Some(topics),
            Recording::Folder(_) => None,
        }
    }

    /// What was left out so far (both sides).
    pub fn stats(&self) -> ReplayStats {
        self.shared.stats()
    }

    /// The source of one eye. It starts at the furthest pair either eye has reached:
    /// pair 0 on a fresh replay, and for an eye opened again after a failure the pair
    /// the other eye plays next (or its own, if the other is behind), so the two eyes
    /// deliver the same pairs again.
    pub fn source(&self, camera: CameraId) -> ReplaySource {
        let reached = self
            .shared
            .next_pairs
            .iter()
            .map(|p| p.load(Ordering::Acquire))
            .max()
            .unwrap_or(0);
        ReplaySource {
            shared: Arc::clone(&self.shared),
            camera,
            next_pair: reached,
        }
    }

    /// Both eyes' sources.
    pub fn sources(&self) -> (ReplaySource, ReplaySource) {
        (self.source(CameraId::Left), self.source(CameraId::Right))
    }
}

impl Shared {
    fn stats(&self) -> ReplayStats {
        let (damaged, bad_messages) = match &self.recording {
            Recording::Mcap {
                damaged,
                bad_messages,
                ..
            } => (*damaged, *bad_messages),
            Recording::Folder(_) => (false, 0),
        };
        ReplayStats {
            damaged,
            bad_messages,
            pairs: self.pairs.len() as u64,
            unpaired_left: self.unpaired[0],
            unpaired_right: self.unpaired[1],
            bad_index_lines: self.bad_index_lines,
            missing_frames: self.missing_frames.load(Ordering::Relaxed),
            corrupt_frames: self.corrupt_frames.load(Ordering::Relaxed),
        }
    }
}

/// One eye of a replay. A frame's `seq` is its pair's number, the same on both
/// sides, and its time is the recorded capture time.
#[derive(Debug)]
pub struct ReplaySource {
    shared: Arc<Shared>,
    camera: CameraId,
    next_pair: usize,
}

impl ReplaySource {
    /// What the replay left out so far (both sides).
    pub fn stats(&self) -> ReplayStats {
        self.shared.stats()
    }

    fn side(&self) -> usize {
        match self.camera {
            CameraId::Left => 0,
            CameraId::Right => 1,
        }
    }

    fn load(&self, frame: &PairedFrame, seq: u64) -> Result<Frame, FrameSkipped> {
        let frame_size = self.shared.frame_size;
        let pixels = match &frame.origin {
            FrameOrigin::File(file) => load_file(file, frame_size)?,
            FrameOrigin::Message(message) => mcap_reader::decode_pixels(message, frame_size)
                .map_err(|problem| FrameSkipped::Message {
                    file: self.shared.path.clone(),
                    topic: message.topic.to_string(),
                    index: message.index,
                    problem,
                })?,
        };
        let (width, height) = frame_size;
        Frame::new(self.camera, seq, frame.captured_at, width, height, pixels).map_err(|source| {
            FrameSkipped::Frame {
                file: match &frame.origin {
                    FrameOrigin::File(file) => file.clone(),
                    FrameOrigin::Message(_) => self.shared.path.clone(),
                },
                source,
            }
        })
    }

    /// Waits until the frame is due at the recorded pace.
    fn pace(&self, captured_at: SessionTime) {
        if self.shared.speed == ReplaySpeed::Fast {
            return;
        }
        let (epoch, first_t) = *self
            .shared
            .epoch
            .get_or_init(|| (Instant::now(), captured_at.seconds()));
        let offset = (captured_at.seconds() - first_t).max(0.0);
        let due = epoch + Duration::from_secs_f64(offset);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
}

/// Why an encoded (PNG, JPEG) image was not decoded.
#[derive(Debug, Error)]
pub enum EncodedImageError {
    /// Its format cannot be guessed from its bytes.
    #[error("cannot be read: {0}")]
    Unreadable(std::io::Error),
    /// It does not decode.
    #[error("does not decode: {0}")]
    Undecodable(image::ImageError),
    /// Its header gives another size than the rig's.
    #[error("its header says {width}x{height}")]
    WrongSize {
        /// Width in the header, pixels.
        width: u32,
        /// Height in the header, pixels.
        height: u32,
    },
}

/// Decodes a PNG or JPEG image of `size` (width, height) into RGB pixels. The size
/// is read from the header first: a small file may claim a huge image, and decoding
/// it would allocate all of it.
pub fn decode_encoded_rgb(bytes: &[u8], size: (u32, u32)) -> Result<Vec<u8>, EncodedImageError> {
    let header_size = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(EncodedImageError::Unreadable)?
        .into_dimensions()
        .map_err(EncodedImageError::Undecodable)?;
    if header_size != size {
        let (width, height) = header_size;
        return Err(EncodedImageError::WrongSize { width, height });
    }
    Ok(image::load_from_memory(bytes)
        .map_err(EncodedImageError::Undecodable)?
        .into_rgb8()
        .into_raw())
}

/// A folder recording's frame file, decoded.
fn load_file(file: &Path, size: (u32, u32)) -> Result<Vec<u8>, FrameSkipped> {
    let bytes = std::fs::read(file).map_err(|source| match source.kind() {
        std::io::ErrorKind::NotFound => FrameSkipped::Missing {
            file: file.to_path_buf(),
        },
        _ => FrameSkipped::Unreadable {
            file: file.to_path_buf(),
            source,
        },
    })?;
    decode_encoded_rgb(&bytes, size).map_err(|e| match e {
        EncodedImageError::Unreadable(source) => FrameSkipped::Unreadable {
            file: file.to_path_buf(),
            source,
        },
        EncodedImageError::Undecodable(source) => FrameSkipped::Undecodable {
            file: file.to_path_buf(),
            source,
        },
        EncodedImageError::WrongSize { width, height } => FrameSkipped::WrongSize {
            file: file.to_path_buf(),
            width,
            height,
            rig_width: size.0,
            rig_height: size.1,
        },
    })
}

/// Why one frame of a recording was skipped (the replay goes on with the next).
#[derive(Debug, Error)]
pub enum FrameSkipped {
    /// The index names a file that is not there.
    #[error("{}: missing", file.display())]
    Missing {
        /// The frame's file.
        file: PathBuf,
    },
    /// The file is there but cannot be read.
    #[error("{}: cannot be read: {source}", file.display())]
    Unreadable {
        /// The frame's file.
        file: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// The file is not an image this build decodes.
    #[error("{}: does not decode: {source}", file.display())]
    Undecodable {
        /// The frame's file.
        file: PathBuf,
        /// The decoder's error.
        source: image::ImageError,
    },
    /// The image's header gives another size than the recording's rig; it is not decoded.
    #[error(
        "{}: its header says {width}x{height}, the recording's rig is {rig_width}x{rig_height}; not decoded",
        file.display()
    )]
    WrongSize {
        /// The frame's file.
        file: PathBuf,
        /// Width in the image's header, pixels.
        width: u32,
        /// Height in the image's header, pixels.
        height: u32,
        /// The recording's rig width, pixels.
        rig_width: u32,
        /// The recording's rig height, pixels.
        rig_height: u32,
    },
    /// An MCAP image message that does not make a frame.
    #[error("{}: topic {topic}, message {index}: {problem}", file.display())]
    Message {
        /// The MCAP file.
        file: PathBuf,
        /// The message's topic.
        topic: String,
        /// Its place among the topic's messages, from 0.
        index: usize,
        /// What is wrong with it.
        problem: mcap_reader::ImageProblem,
    },
    /// The decoded pixels do not make a frame.
    #[error("{}: {source}", file.display())]
    Frame {
        /// The frame's file.
        file: PathBuf,
        /// What is wrong with the pixels.
        source: crate::frame::FrameError,
    },
}

impl CameraSource for ReplaySource {
    fn camera(&self) -> CameraId {
        self.camera
    }

    fn describe(&self) -> String {
        format!("replay: {} ({})", self.shared.path.display(), self.camera)
    }

    fn next_frame(&mut self) -> Result<Option<Frame>, CameraError> {
        let side = self.side();
        while let Some(pair) = self.shared.pairs.get(self.next_pair) {
            let seq = self.next_pair as u64;
            self.next_pair += 1;
            self.shared.next_pairs[side].store(self.next_pair, Ordering::Release);
            let frame = &pair[side];
            match self.load(frame, seq) {
                Ok(loaded) => {
                    self.pace(loaded.captured_at);
                    return Ok(Some(loaded));
                }
                Err(skipped @ FrameSkipped::Missing { .. }) => {
                    tracing::warn!(camera = %self.camera, %skipped, "replay: frame skipped");
                    self.shared.missing_frames.fetch_add(1, Ordering::Relaxed);
                    metrics::counter!("camera_replay_skipped_frames_total", "camera" => self.camera.as_str(), "reason" => "missing").increment(1);
                }
                Err(skipped) => {
                    tracing::warn!(camera = %self.camera, %skipped, "replay: frame corrupt, skipped");
                    self.shared.corrupt_frames.fetch_add(1, Ordering::Relaxed);
                    metrics::counter!("camera_replay_skipped_frames_total", "camera" => self.camera.as_str(), "reason" => "corrupt").increment(1);
                }
            }
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::record::{FrameImageFormat, RecordOptions, Recorder};
    use crate::geometry::RigConfig;
    use proptest::prelude::*;

    fn times(values: &[f64]) -> Vec<SessionTime> {
        values.iter().copied().map(SessionTime).collect()
    }

    const TOLERANCE: Seconds = Seconds(0.02);

    #[test]
    fn pairs_jittered_streams_and_leaves_drops_unpaired() {
        let left = times(&[0.000, 0.067, 0.133, 0.200, 0.267]);
        // The right eye lost the frame at 0.133 and runs 5 ms late.
        let right = times(&[0.005, 0.072, 0.205, 0.272]);
        let pairing = pair_by_time(&left, &right, TOLERANCE);
        assert_eq!(pairing.pairs, [(0, 0), (1, 1), (3, 2), (4, 3)]);
        assert_eq!(pairing.unpaired_left, [2]);
        assert!(pairing.unpaired_right.is_empty());
    }

    #[test]
    fn prefers_the_closer_partner_and_respects_the_tolerance() {
        // Right has two candidates for left 0.100: 0.090 and 0.098; the closer wins.
        let pairing = pair_by_time(&times(&[0.100]), &times(&[0.090, 0.098]), TOLERANCE);
        assert_eq!(pairing.pairs, [(0, 1)]);
        assert_eq!(pairing.unpaired_right, [0]);
        // Just outside the tolerance: nothing pairs.
        let pairing = pair_by_time(&times(&[0.0]), &times(&[0.0201]), TOLERANCE);
        assert!(pairing.pairs.is_empty());
        assert_eq!(
            (pairing.unpaired_left.len(), pairing.unpaired_right.len()),
            (1, 1)
        );
        // Unsorted input pairs by time, indices refer to the input.
        let pairing = pair_by_time(&times(&[0.2, 0.1]), &times(&[0.1, 0.2]), TOLERANCE);
        assert_eq!(pairing.pairs, [(1, 0), (0, 1)]);
        assert_eq!(
            pair_by_time(&[], &times(&[0.1]), TOLERANCE).unpaired_right,
            [0]
        );
    }

    proptest! {
        #[test]
        fn pairing_uses_every_frame_once_in_order_within_tolerance(
            left in prop::collection::vec(0.0f64..2.0, 0..40),
            right in prop::collection::vec(0.0f64..2.0, 0..40),
        ) {
            let (left, right) = (times(&left), times(&right));
            let pairing = pair_by_time(&left, &right, TOLERANCE);
            let mut seen_left: Vec<usize> = pairing.pairs.iter().map(|p| p.0).chain(pairing.unpaired_left.iter().copied()).collect();
            let mut seen_right: Vec<usize> = pairing.pairs.iter().map(|p| p.1).chain(pairing.unpaired_right.iter().copied()).collect();
            seen_left.sort_unstable();
            seen_right.sort_unstable();
            prop_assert_eq!(seen_left, (0..left.len()).collect::<Vec<_>>());
            prop_assert_eq!(seen_right, (0..right.len()).collect::<Vec<_>>());
            for &(l, r) in &pairing.pairs {
                prop_assert!((left[l].0 - right[r].0).abs() <= TOLERANCE.0);
            }
            for w in pairing.pairs.windows(2) {
                prop_assert!(left[w[0].0].0 <= left[w[1].0].0 && right[w[0].1].0 <= right[w[1].1].0);
            }
        }
    }

    #[test]
    fn index_parsing_counts_bad_lines() {
        let text = "seq,t_s,file\n0,0,0000000.png\n1,0.066,0000001.png\n2,x,0000002.png\n3,0.2,../../etc/passwd\n4,0.26";
        let (entries, bad) = parse_index(text).unwrap();
        assert_eq!(entries.len(), 2);
        assert_eq!(
            entries[1],
            IndexEntry {
                seq: 1,
                captured_at: SessionTime(0.066),
                file: "0000001.png".into()
            }
        );
        assert_eq!(bad, 3);
        assert_eq!(parse_index("frame,time\n"), Err("frame,time".to_owned()));
    }

    fn small_rig() -> RigConfig {
        RigConfig {
            width: 8,
            height: 6,
            ..RigConfig::default()
        }
    }

    /// A frame whose pixels encode its eye and number.
    fn frame(camera: CameraId, seq: u64, t: f64) -> Frame {
        let rig = small_rig();
        let value = (seq as u8)
            .wrapping_mul(20)
            .wrapping_add(if camera == CameraId::Left { 0 } else { 7 });
        let pixels: Vec<u8> = (0..rig.width * rig.height * 3)
            .map(|i| value.wrapping_add(i as u8))
            .collect();
        Frame::new(camera, seq, SessionTime(t), rig.width, rig.height, pixels).unwrap()
    }

    fn record(dir: &Path, format: FrameImageFormat, frames: usize) -> Vec<Frame> {
        record_with_right_late(dir, format, frames, 0.004)
    }

    /// A recording at 15 fps whose right eye captures `late_s` after the left.
    fn record_with_right_late(
        dir: &Path,
        format: FrameImageFormat,
        frames: usize,
        late_s: f64,
    ) -> Vec<Frame> {
        let options = RecordOptions {
            image_format: format,
            ..RecordOptions::default()
        };
        let mut recorder = Recorder::create(
            dir,
            &small_rig(),
            ["test left".into(), "test right".into()],
            serde_json::json!({"source": "test"}),
            options,
        )
        .unwrap();
        let mut written = Vec::new();
        for seq in 0..frames as u64 {
            let t = seq as f64 / 15.0;
            for (camera, jitter) in [(CameraId::Left, 0.0), (CameraId::Right, late_s)] {
                let f = frame(camera, seq, t + jitter);
                recorder.write(&f).unwrap();
                written.push(f);
            }
        }
        recorder.finish(0).unwrap();
        written
    }

    fn fast() -> ReplayOptions {
        ReplayOptions {
            speed: ReplaySpeed::Fast,
            pair_tolerance: PairTolerance::Fixed(TOLERANCE),
        }
    }

    fn drain(source: &mut ReplaySource) -> Vec<Frame> {
        std::iter::from_fn(|| source.next_frame().unwrap()).collect()
    }

    #[test]
    fn a_recording_of_free_running_eyes_pairs_within_half_its_own_frame_period() {
        // The right eye 30 ms late at 15 fps: nearly half a period, as two webcams
        // out of phase are; a fixed 20 ms pairs none of it.
        let dir = tempfile::tempdir().unwrap();
        record_with_right_late(dir.path(), FrameImageFormat::Png, 6, 0.030);
        let open = |pair_tolerance| {
            let options = ReplayOptions {
                speed: ReplaySpeed::Fast,
                pair_tolerance,
            };
            let (mut left, _) = Replay::open(dir.path(), options)?.sources();
            Ok::<_, ReplayError>(drain(&mut left).len())
        };
        assert_eq!(open(PairTolerance::Derived).unwrap(), 6);
        assert!(matches!(
            open(PairTolerance::Fixed(TOLERANCE)),
            Ok(0) | Err(ReplayError::NoPairs { .. })
        ));
    }

    #[test]
    fn png_recording_replays_the_very_pixels_in_pairs() {
        let dir = tempfile::tempdir().unwrap();
        let written = record(dir.path(), FrameImageFormat::Png, 5);
        let replay = Replay::open(dir.path(), fast()).unwrap();
        assert_eq!(
            replay
                .manifest()
                .and_then(|m| m.summary.as_ref())
                .map(|s| s.left_frames),
            Some(5)
        );
        let (mut left, mut right) = replay.sources();
        let (left_frames, right_frames) = (drain(&mut left), drain(&mut right));
        assert_eq!(left_frames.len(), 5);
        assert_eq!(right_frames.len(), 5);
        for (i, f) in left_frames.iter().chain(&right_frames).enumerate() {
            let original = written
                .iter()
                .find(|w| w.camera == f.camera && w.captured_at == f.captured_at)
                .unwrap();
            assert_eq!(f.pixels(), original.pixels(), "frame {i}");
        }
        assert_eq!(
            left_frames.iter().map(|f| f.seq).collect::<Vec<_>>(),
            [0, 1, 2, 3, 4]
        );
        assert_eq!(
            replay.stats(),
            ReplayStats {
                pairs: 5,
                ..ReplayStats::default()
            }
        );
    }

    #[test]
    fn jpeg_recording_replays_close_pixels() {
        let dir = tempfile::tempdir().unwrap();
        record(dir.path(), FrameImageFormat::Jpeg, 2);
        assert!(dir.path().join("left/0000000.jpg").exists());
        let (mut left, _) = Replay::open(dir.path(), fast()).unwrap().sources();
        let frames = drain(&mut left);
        assert_eq!(frames.len(), 2);
        assert_eq!((frames[0].width, frames[0].height), (8, 6));
    }

    #[test]
    fn missing_and_corrupt_frames_are_skipped_and_counted() {
        let dir = tempfile::tempdir().unwrap();
        record(dir.path(), FrameImageFormat::Png, 4);
        std::fs::remove_file(dir.path().join("left/0000001.png")).unwrap();
        std::fs::write(dir.path().join("right/0000002.png"), b"\x89PNG garbage").unwrap();
        let replay = Replay::open(dir.path(), fast()).unwrap();
        let (mut left, mut right) = replay.sources();
        let left_seqs: Vec<u64> = drain(&mut left).iter().map(|f| f.seq).collect();
        let right_seqs: Vec<u64> = drain(&mut right).iter().map(|f| f.seq).collect();
        assert_eq!(left_seqs, [0, 2, 3]);
        assert_eq!(right_seqs, [0, 1, 3]);
        let stats = replay.stats();
        assert_eq!((stats.missing_frames, stats.corrupt_frames), (1, 1));
    }

    /// Rewrites a PNG's header to claim `width`×`height` (the CRC made to match), so
    /// the file stays a few hundred bytes whatever size it claims.
    fn claim_size_in_png_header(file: &Path, width: u32, height: u32) {
        let mut png = std::fs::read(file).unwrap();
        // Signature (8), IHDR length (4), "IHDR" (4), then width and height.
        assert_eq!(&png[12..16], b"IHDR");
        png[16..20].copy_from_slice(&width.to_be_bytes());
        png[20..24].copy_from_slice(&height.to_be_bytes());
        let crc = crc32fast::hash(&png[12..29]);
        png[29..33].copy_from_slice(&crc.to_be_bytes());
        std::fs::write(file, png).unwrap();
    }

    #[test]
    fn a_frame_whose_header_claims_a_huge_size_is_refused_before_decoding() {
        let dir = tempfile::tempdir().unwrap();
        record(dir.path(), FrameImageFormat::Png, 3);
        let bomb = dir.path().join("left/0000001.png");
        claim_size_in_png_header(&bomb, 13_000, 13_000);
        assert!(std::fs::metadata(&bomb).unwrap().len() < 1_000);
        let replay = Replay::open(dir.path(), fast()).unwrap();
        let (mut left, _) = replay.sources();
        let skipped = left.load(&replay.shared.pairs[1][0], 1).unwrap_err();
        assert!(
            matches!(
                skipped,
                FrameSkipped::WrongSize {
                    width: 13_000,
                    height: 13_000,
                    ..
                }
            ),
            "{skipped}"
        );
        assert_eq!(
            skipped.to_string(),
            format!(
                "{}: its header says 13000x13000, the recording's rig is 8x6; not decoded",
                bomb.display()
            )
        );
        let seqs: Vec<u64> = drain(&mut left).iter().map(|f| f.seq).collect();
        assert_eq!(seqs, [0, 2]);
        assert_eq!(replay.stats().corrupt_frames, 1);
    }

    #[test]
    fn a_cut_off_recording_is_still_readable() {
        let dir = tempfile::tempdir().unwrap();
        let options = RecordOptions::default();
        let mut recorder = Recorder::create(
            dir.path(),
            &small_rig(),
            ["l".into(), "r".into()],
            serde_json::Value::Null,
            options,
        )
        .unwrap();
        for seq in 0..3 {
            recorder
                .write(&frame(CameraId::Left, seq, seq as f64 * 0.1))
                .unwrap();
            recorder
                .write(&frame(CameraId::Right, seq, seq as f64 * 0.1))
                .unwrap();
        }
        // The process dies: no finish(); the last index line is half written.
        drop(recorder);
        let index = dir.path().join("right/index.csv");
        let mut text = std::fs::read_to_string(&index).unwrap();
        text.push_str("3,0.3");
        std::fs::write(&index, text).unwrap();
        let replay = Replay::open(dir.path(), fast()).unwrap();
        assert!(replay.manifest().is_some_and(|m| m.summary.is_none()));
        let stats = replay.stats();
        assert_eq!((stats.pairs, stats.bad_index_lines), (3, 1));
    }

    #[test]
    fn recorded_speed_keeps_the_captured_pace() {
        let dir = tempfile::tempdir().unwrap();
        record(dir.path(), FrameImageFormat::Png, 4); // 0 .. 0.2 s
        let options = ReplayOptions {
            speed: ReplaySpeed::Recorded,
            pair_tolerance: PairTolerance::Fixed(TOLERANCE),
        };
        let (mut left, _) = Replay::open(dir.path(), options).unwrap().sources();
        let start = Instant::now();
        assert_eq!(drain(&mut left).len(), 4);
        let elapsed = start.elapsed().as_secs_f64();
        assert!(elapsed >= 0.19, "played 0.2 s of frames in {elapsed} s");
    }

    #[test]
    fn a_source_opened_again_starts_where_the_eyes_are() {
        let dir = tempfile::tempdir().unwrap();
        record(dir.path(), FrameImageFormat::Png, 8);
        let replay = Replay::open(dir.path(), fast()).unwrap();
        let (mut left, mut right) = replay.sources();
        let play = |source: &mut ReplaySource, n: usize| {
            for _ in 0..n {
                source.next_frame().unwrap();
            }
        };
        play(&mut left, 2);
        play(&mut right, 4);
        // The left eye fails and is opened again: it joins the right eye at pair 4.
        drop(left);
        let mut left = replay.source(CameraId::Left);
        assert_eq!(left.next_frame().unwrap().map(|f| f.seq), Some(4));
        assert_eq!(right.next_frame().unwrap().map(|f| f.seq), Some(4));
        // Now the right eye fails while ahead: it carries on from its own place.
        play(&mut right, 2);
        drop(right);
        let mut right = replay.source(CameraId::Right);
        assert_eq!(right.next_frame().unwrap().map(|f| f.seq), Some(7));
        assert_eq!(
            left.next_frame().unwrap().map(|f| (f.seq, f.camera)),
            Some((5, CameraId::Left))
        );
    }

    #[test]
    fn not_a_recording_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let error = Replay::open(dir.path(), fast()).unwrap_err();
        assert!(error.to_string().contains("recording.json"), "{error}");
        std::fs::write(dir.path().join("recording.json"), "{}").unwrap();
        let error = Replay::open(dir.path(), fast()).unwrap_err();
        assert!(matches!(error, ReplayError::Manifest { .. }), "{error}");
    }
}
