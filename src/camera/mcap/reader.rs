//! Reading the stereo images of an MCAP file — ripley's own or another tool's — for
//! replay.
//!
//! Images are `sensor_msgs/msg/Image` (`rgb8`, `bgr8`, `mono8`) or
//! `sensor_msgs/msg/CompressedImage` (JPEG, PNG), CDR-encoded. The eyes' topics are
//! the configured ones, else found by convention ([`choose_topic`]): among the image
//! topics, the one whose name has `left` (or `right`) as a word of its path, raw
//! `Image` preferred over `CompressedImage` when both are there; any doubt is an
//! error listing the image topics, to be settled with `left_topic` / `right_topic`.
//!
//! The file is scanned once at opening; the selected topics' messages are kept in
//! memory (as stored: compressed images stay compressed) and decoded when played.
//! A file that ends early or is damaged part-way plays the messages before the
//! damage, and says so; one that is not MCAP at all is an error.

use super::cdr::CdrError;
use super::ros::{self, CompressedImage, Image};
use super::writer::METADATA_NAME;
use crate::geometry::RigConfig;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use thiserror::Error;

/// Topics asked for by configuration; `None` means found by convention.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TopicChoice {
    /// The left eye's image topic.
    pub left: Option<String>,
    /// The right eye's image topic.
    pub right: Option<String>,
}

/// Why an MCAP file cannot be replayed.
#[derive(Debug, Error)]
pub enum McapReadError {
    /// The file cannot be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// Not an MCAP file, or one this build cannot read.
    #[error("{}: not a readable MCAP file: {reason}", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// The reader's message.
        reason: String,
    },
    /// The eyes' topics cannot be settled.
    #[error("{}: {problem}", path.display())]
    Topic {
        /// The file.
        path: PathBuf,
        /// What is wrong (naming the topic).
        problem: String,
    },
}

/// How an image topic's messages are encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageKind {
    /// `sensor_msgs/msg/Image`.
    Raw,
    /// `sensor_msgs/msg/CompressedImage`.
    Compressed,
}

impl ImageKind {
    fn of_schema(name: &str) -> Option<Self> {
        // ROS 1-style names (without `/msg/`) appear in files converted from bags.
        match name {
            ros::IMAGE | "sensor_msgs/Image" => Some(ImageKind::Raw),
            ros::COMPRESSED_IMAGE | "sensor_msgs/CompressedImage" => Some(ImageKind::Compressed),
            _ => None,
        }
    }
}

/// One image message, as stored.
#[derive(Debug)]
pub struct ImageMessage {
    /// Its topic.
    pub topic: Arc<str>,
    /// Its place among its topic's messages, from 0.
    pub index: usize,
    /// Raw or compressed.
    pub kind: ImageKind,
    /// The header stamp, seconds since the epoch.
    pub stamp_s: f64,
    /// The CDR message.
    pub data: Vec<u8>,
}

/// What ripley's own files say about their recording.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordingInfo {
    /// The rig the frames were taken with.
    pub rig: RigConfig,
    /// The program that wrote the file.
    pub created_by: String,
}

/// The images of one MCAP file, by eye.
#[derive(Debug)]
pub struct McapImages {
    /// The file.
    pub path: PathBuf,
    /// The left and the right eye's messages, in file order.
    pub eyes: [Vec<ImageMessage>; 2],
    /// The left and the right topic.
    pub topics: [String; 2],
    /// ripley's metadata, in files ripley wrote.
    pub info: Option<RecordingInfo>,
    /// Where the file is damaged or cut off; the messages before it are kept.
    pub damage: Option<String>,
    /// Messages on the eyes' topics whose header does not decode (left out).
    pub bad_messages: u64,
}

struct ChannelSeen {
    topic: Arc<str>,
    kind: Option<ImageKind>,
    schema: String,
    message_encoding: String,
}

/// Reads `path` and keeps the eyes' image messages.
pub fn read_images(path: &Path, choice: &TopicChoice) -> Result<McapImages, McapReadError> {
    let bytes = std::fs::read(path).map_err(|source| McapReadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let not_mcap = |reason: String| McapReadError::NotMcap {
        path: path.to_path_buf(),
        reason,
    };
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(not_mcap(
            "it does not start with the MCAP magic bytes".into(),
        ));
    }
    let records = mcap::read::ChunkFlattener::new_with_options(
        &bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .map_err(|e| not_mcap(e.to_string()))?;
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: HashMap<u16, ChannelSeen> = HashMap::new();
    let mut messages: BTreeMap<u16, Vec<Vec<u8>>> = BTreeMap::new();
    let mut info = None;
    let mut damage = None;
    for record in records {
        let record = match record {
            Ok(record) => record,
            Err(mcap::McapError::UnsupportedCompression(kind)) => {
                return Err(not_mcap(format!(
                    "its chunks are compressed with {kind:?}; this build reads zstd and uncompressed chunks"
                )));
            }
            Err(e) => {
                damage = Some(e.to_string());
                break;
            }
        };
        match record {
            mcap::records::Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            mcap::records::Record::Channel(channel) => {
                let schema = schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                channels.insert(
                    channel.id,
                    ChannelSeen {
                        topic: channel.topic.as_str().into(),
                        kind: ImageKind::of_schema(&schema),
                        schema,
                        message_encoding: channel.message_encoding,
                    },
                );
            }
            mcap::records::Record::Message { header, data }
                if channels
                    .get(&header.channel_id)
                    .is_some_and(|c| c.kind.is_some()) =>
            {
                messages
                    .entry(header.channel_id)
                    .or_default()
                    .push(data.into_owned());
            }
            mcap::records::Record::Metadata(metadata) if metadata.name == METADATA_NAME => {
                info = recording_info(&metadata.metadata);
            }
            _ => {}
        }
    }
    if let Some(damage) = &damage {
        tracing::warn!(path = %path.display(), %damage, "replay: the MCAP file is cut off or damaged; playing what comes before");
    }
    let topic_error = |problem: String| McapReadError::Topic {
        path: path.to_path_buf(),
        problem,
    };
    let image_topics: Vec<(&str, ImageKind)> = channels
        .values()
        .filter_map(|c| Some((&*c.topic, c.kind?)))
        .collect();
    let mut chosen = Vec::with_capacity(2);
    for (eye, asked) in [("left", &choice.left), ("right", &choice.right)] {
        let topic = match asked {
            Some(topic) => {
                let Some(channel) = channels.values().find(|c| &*c.topic == topic.as_str()) else {
                    return Err(topic_error(format!(
                        "topic {topic} ({eye} eye) is not in the file; its image topics: {}",
                        list(&image_topics)
                    )));
                };
                if channel.kind.is_none() {
                    return Err(topic_error(format!(
                        "topic {topic} ({eye} eye) carries {:?}, not sensor_msgs/msg/Image or CompressedImage",
                        channel.schema
                    )));
                }
                topic.clone()
            }
            None => choose_topic(eye, &image_topics).map_err(topic_error)?,
        };
        if let Some(channel) = channels
            .values()
            .find(|c| *c.topic == *topic && c.message_encoding != ros::CDR)
        {
            return Err(topic_error(format!(
                "topic {topic} ({eye} eye) has message encoding {:?}; ROS 2 images are \"cdr\"",
                channel.message_encoding
            )));
        }
        chosen.push(topic);
    }
    let mut bad_messages = 0;
    let mut eyes: [Vec<ImageMessage>; 2] = [Vec::new(), Vec::new()];
    for (side, topic) in chosen.iter().enumerate() {
        for (id, channel) in channels.iter().filter(|(_, c)| *c.topic == **topic) {
            let Some(kind) = channel.kind else { continue };
            for (index, data) in messages
                .remove(id)
                .unwrap_or_default()
                .into_iter()
                .enumerate()
            {
                match header_stamp(kind, &data) {
                    Ok(stamp_s) => eyes[side].push(ImageMessage {
                        topic: Arc::clone(&channel.topic),
                        index,
                        kind,
                        stamp_s,
                        data,
                    }),
                    Err(problem) => {
                        tracing::warn!(path = %path.display(), topic = %channel.topic, index, %problem, "replay: image message left out");
                        bad_messages += 1;
                    }
                }
            }
        }
    }
    let [left, right]: [String; 2] = chosen
        .try_into()
        .map_err(|_| topic_error("expected two topics".into()))?;
    Ok(McapImages {
        path: path.to_path_buf(),
        eyes,
        topics: [left, right],
        info,
        damage,
        bad_messages,
    })
}

fn list(topics: &[(&str, ImageKind)]) -> String {
    if topics.is_empty() {
        return "none".into();
    }
    let mut names: Vec<&str> = topics.iter().map(|(t, _)| *t).collect();
    names.sort_unstable();
    names.join(", ")
}

/// The image topic of `eye` ("left" or "right") by convention: the topics with `eye`
/// as a word of their name (split at `/`, `_`, `-`, `.`), raw ones preferred; exactly
/// one must remain.
pub fn choose_topic(eye: &str, topics: &[(&str, ImageKind)]) -> Result<String, String> {
    let named: Vec<(&str, ImageKind)> = topics
        .iter()
        .copied()
        .filter(|(topic, _)| {
            topic
                .split(['/', '_', '-', '.'])
                .any(|word| word.eq_ignore_ascii_case(eye))
        })
        .collect();
    let raw: Vec<&str> = named
        .iter()
        .filter(|(_, kind)| *kind == ImageKind::Raw)
        .map(|(t, _)| *t)
        .collect();
    let candidates: Vec<&str> = if raw.is_empty() {
        named.iter().map(|(t, _)| *t).collect()
    } else {
        raw
    };
    match candidates.as_slice() {
        [one] => Ok((*one).to_owned()),
        [] => Err(format!(
            "no image topic names the {eye} eye; its image topics: {} (set cameras.replay.{eye}_topic)",
            list(topics)
        )),
        several => Err(format!(
            "several image topics could be the {eye} eye: {} (set cameras.replay.{eye}_topic)",
            several.join(", ")
        )),
    }
}

fn recording_info(metadata: &BTreeMap<String, String>) -> Option<RecordingInfo> {
    let rig = serde_json::from_str(metadata.get("rig")?).ok()?;
    Some(RecordingInfo {
        rig,
        created_by: metadata.get("created_by").cloned().unwrap_or_default(),
    })
}

fn header_stamp(kind: ImageKind, data: &[u8]) -> Result<f64, CdrError> {
    Ok(match kind {
        ImageKind::Raw => Image::decode(data)?.header.stamp.seconds(),
        ImageKind::Compressed => CompressedImage::decode(data)?.header.stamp.seconds(),
    })
}

/// Why one image message was not played.
#[derive(Debug, Error)]
pub enum ImageProblem {
    /// The CDR message does not decode.
    #[error("{0}")]
    Cdr(#[from] CdrError),
    /// A raw encoding other than rgb8, bgr8, mono8.
    #[error("encoding {0:?} is not rgb8, bgr8 or mono8")]
    Encoding(String),
    /// The image is not the rig's size.
    #[error("the image is {width}x{height}, the rig is {rig_width}x{rig_height}")]
    WrongSize {
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
        /// The rig's width.
        rig_width: u32,
        /// The rig's height.
        rig_height: u32,
    },
    /// Rows shorter than the pixels they should hold, or data shorter than the rows.
    #[error(
        "step {step} and {len} data bytes do not hold {height} rows of {width} {encoding} pixels"
    )]
    Layout {
        /// Bytes per row.
        step: u32,
        /// Data bytes.
        len: usize,
        /// Rows.
        height: u32,
        /// Columns.
        width: u32,
        /// The encoding.
        encoding: String,
    },
    /// A compressed image that does not decode.
    #[error("{0}")]
    Compressed(#[from] crate::camera::replay::EncodedImageError),
}

/// The RGB pixels of an image message, checked against the rig's size before any
/// large allocation.
pub fn decode_pixels(
    message: &ImageMessage,
    rig_size: (u32, u32),
) -> Result<Vec<u8>, ImageProblem> {
    let wrong_size = |width, height| ImageProblem::WrongSize {
        width,
        height,
        rig_width: rig_size.0,
        rig_height: rig_size.1,
    };
    match message.kind {
        ImageKind::Compressed => {
            let image = CompressedImage::decode(&message.data)?;
            crate::camera::replay::decode_encoded_rgb(image.data, rig_size).map_err(|e| match e {
                crate::camera::replay::EncodedImageError::WrongSize { width, height } => {
                    wrong_size(width, height)
                }
                other => ImageProblem::Compressed(other),
            })
        }
        ImageKind::Raw => {
            let image = Image::decode(&message.data)?;
            if (image.width, image.height) != rig_size {
                return Err(wrong_size(image.width, image.height));
            }
            let channels: usize = match image.encoding.as_str() {
                "rgb8" | "bgr8" => 3,
                "mono8" => 1,
                other => return Err(ImageProblem::Encoding(other.to_owned())),
            };
            let (width, height, step) = (
                image.width as usize,
                image.height as usize,
                image.step as usize,
            );
            let row = width * channels;
            if step < row || image.data.len() < step * height.saturating_sub(1) + row {
                return Err(ImageProblem::Layout {
                    step: image.step,
                    len: image.data.len(),
                    height: image.height,
                    width: image.width,
                    encoding: image.encoding,
                });
            }
            let mut rgb = Vec::with_capacity(width * height * 3);
            for y in 0..height {
                let pixels = &image.data[y * step..y * step + row];
                match image.encoding.as_str() {
                    "rgb8" => rgb.extend_from_slice(pixels),
                    "bgr8" => {
                        for bgr in pixels.chunks_exact(3) {
                            rgb.extend_from_slice(&[bgr[2], bgr[1], bgr[0]]);
                        }
                    }
                    _ => {
                        for &grey in pixels {
                            rgb.extend_from_slice(&[grey, grey, grey]);
                        }
                    }
                }
            }
            Ok(rgb)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_are_found_by_the_eye_word_raw_first() {
        let topics = [
            ("/stereo/left/image_raw", ImageKind::Raw),
            ("/stereo/left/image_raw/compressed", ImageKind::Compressed),
            ("/stereo/right/image_raw/compressed", ImageKind::Compressed),
            ("/leftover/image", ImageKind::Raw),
        ];
        assert_eq!(
            choose_topic("left", &topics).unwrap(),
            "/stereo/left/image_raw"
        );
        assert_eq!(
            choose_topic("right", &topics).unwrap(),
            "/stereo/right/image_raw/compressed"
        );
        let doubt = [
            ("/a/left/image", ImageKind::Raw),
            ("/b/left/image", ImageKind::Raw),
        ];
        let error = choose_topic("left", &doubt).unwrap_err();
        assert!(error.contains("/a/left/image, /b/left/image"), "{error}");
        let error = choose_topic("right", &doubt).unwrap_err();
        assert!(
            error.starts_with("no image topic names the right eye"),
            "{error}"
        );
        assert!(choose_topic("left", &[("/cam_left", ImageKind::Raw)]).is_ok());
    }
}
