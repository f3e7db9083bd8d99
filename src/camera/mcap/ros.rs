//! The ROS 2 messages of a stereo recording — `sensor_msgs/msg/Image`,
//! `sensor_msgs/msg/CompressedImage` and `sensor_msgs/msg/CameraInfo` — their CDR
//! layout and their `ros2msg` schema texts, as `ros2 bag` puts them in MCAP files.

use super::cdr::{CdrError, CdrReader, CdrWriter};
use crate::frame::CameraId;
use crate::geometry::Rig;

/// The schema encoding of ROS 2 message definitions.
pub const ROS2MSG: &str = "ros2msg";
/// The message encoding of ROS 2 messages.
pub const CDR: &str = "cdr";
/// Raw images.
pub const IMAGE: &str = "sensor_msgs/msg/Image";
/// PNG/JPEG images.
pub const COMPRESSED_IMAGE: &str = "sensor_msgs/msg/CompressedImage";
/// Calibration.
pub const CAMERA_INFO: &str = "sensor_msgs/msg/CameraInfo";

/// The separator `ros2 bag` puts between a definition and each type it uses.
const SEPARATOR: &str =
    "================================================================================";
const HEADER_DEFINITION: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const TIME_DEFINITION: &str = "int32 sec\nuint32 nanosec\n";
const IMAGE_DEFINITION: &str = "std_msgs/Header header\nuint32 height\nuint32 width\n\
    string encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n";
const COMPRESSED_IMAGE_DEFINITION: &str = "std_msgs/Header header\nstring format\nuint8[] data\n";
const CAMERA_INFO_DEFINITION: &str = "std_msgs/Header header\nuint32 height\nuint32 width\n\
    string distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\n\
    uint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n";
const ROI_DEFINITION: &str =
    "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n";

/// A definition followed by the definitions of the types it uses, the way ROS 2
/// tools concatenate them.
fn with_dependencies(definition: &str, dependencies: &[(&str, &str)]) -> String {
    let mut text = definition.to_owned();
    for (name, dependency) in dependencies {
        text.push_str(&format!("{SEPARATOR}\nMSG: {name}\n{dependency}"));
    }
    text
}

fn header_dependencies() -> [(&'static str, &'static str); 2] {
    [
        ("std_msgs/Header", HEADER_DEFINITION),
        ("builtin_interfaces/Time", TIME_DEFINITION),
    ]
}

/// The `ros2msg` schema text of `sensor_msgs/msg/Image`.
pub fn image_schema() -> String {
    with_dependencies(IMAGE_DEFINITION, &header_dependencies())
}

/// The `ros2msg` schema text of `sensor_msgs/msg/CompressedImage`.
pub fn compressed_image_schema() -> String {
    with_dependencies(COMPRESSED_IMAGE_DEFINITION, &header_dependencies())
}

/// The `ros2msg` schema text of `sensor_msgs/msg/CameraInfo`.
pub fn camera_info_schema() -> String {
    let [header, time] = header_dependencies();
    with_dependencies(
        CAMERA_INFO_DEFINITION,
        &[
            header,
            time,
            ("sensor_msgs/RegionOfInterest", ROI_DEFINITION),
        ],
    )
}

/// `builtin_interfaces/Time`: nanoseconds since the Unix epoch, split.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Stamp {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second, below 1e9.
    pub nanosec: u32,
}

const NANOS_PER_SECOND: u64 = 1_000_000_000;

impl Stamp {
    /// The stamp of `nanos` since the epoch (saturating at the end of `int32` seconds).
    pub fn from_nanos(nanos: u64) -> Self {
        Self {
            sec: i32::try_from(nanos / NANOS_PER_SECOND).unwrap_or(i32::MAX),
            nanosec: (nanos % NANOS_PER_SECOND) as u32,
        }
    }

    /// Seconds since the epoch.
    pub fn seconds(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

/// `std_msgs/Header`.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    /// When the data was taken.
    pub stamp: Stamp,
    /// The coordinate frame the data is in.
    pub frame_id: String,
}

impl Header {
    fn encode(&self, w: &mut CdrWriter) {
        w.i32(self.stamp.sec);
        w.u32(self.stamp.nanosec);
        w.string(&self.frame_id);
    }

    fn decode(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let sec = r.i32("header.stamp.sec")?;
        let nanosec = r.u32("header.stamp.nanosec")?;
        let frame_id = r.string("header.frame_id")?.to_owned();
        Ok(Self {
            stamp: Stamp { sec, nanosec },
            frame_id,
        })
    }
}

/// The optical frame of an eye: x right, y down, z forward, as REP 103 names them.
pub fn optical_frame_id(camera: CameraId) -> &'static str {
    match camera {
        CameraId::Left => "ripley_left_optical",
        CameraId::Right => "ripley_right_optical",
    }
}

/// `sensor_msgs/msg/Image`, its pixels borrowed from the message or the frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Image<'a> {
    /// Stamp and frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// `rgb8`, `bgr8`, `mono8`, … (REP 104 names).
    pub encoding: String,
    /// Whether multi-byte pixels are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// The pixels, row after row.
    pub data: &'a [u8],
}

impl<'a> Image<'a> {
    /// The CDR message.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(self.data.len() + 64);
        self.header.encode(&mut w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(self.is_bigendian);
        w.u32(self.step);
        w.byte_sequence(self.data);
        w.finish()
    }

    /// Reads a CDR message.
    pub fn decode(bytes: &'a [u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self {
            header: Header::decode(&mut r)?,
            height: r.u32("height")?,
            width: r.u32("width")?,
            encoding: r.string("encoding")?.to_owned(),
            is_bigendian: r.u8("is_bigendian")?,
            step: r.u32("step")?,
            data: r.byte_sequence("data")?,
        })
    }
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Clone, Debug, PartialEq)]
pub struct CompressedImage<'a> {
    /// Stamp and frame.
    pub header: Header,
    /// `jpeg`, `png`, or the `image_transport` form `rgb8; jpeg compressed bgr8`.
    pub format: String,
    /// The encoded image.
    pub data: &'a [u8],
}

impl<'a> CompressedImage<'a> {
    /// The CDR message.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(self.data.len() + 64);
        self.header.encode(&mut w);
        w.string(&self.format);
        w.byte_sequence(self.data);
        w.finish()
    }

    /// Reads a CDR message.
    pub fn decode(bytes: &'a [u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self {
            header: Header::decode(&mut r)?,
            format: r.string("format")?.to_owned(),
            data: r.byte_sequence("data")?,
        })
    }
}

/// `sensor_msgs/msg/CameraInfo` of an ideal pinhole eye.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraInfo {
    /// Stamp and frame (the image's).
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// `plumb_bob`.
    pub distortion_model: String,
    /// Distortion coefficients (k1, k2, t1, t2, k3).
    pub d: Vec<f64>,
    /// Intrinsic matrix, row-major.
    pub k: [f64; 9],
    /// Rectification rotation, row-major.
    pub r: [f64; 9],
    /// Projection matrix, row-major; `p[3]` is −fx·baseline for the right eye.
    pub p: [f64; 12],
}

impl CameraInfo {
    /// The calibration of `camera` in `rig`: an ideal, already rectified pinhole
    /// (plumb_bob with zero distortion, identity rectification), the right eye's
    /// projection carrying −fx·baseline as ROS stereo expects.
    pub fn of_rig(rig: &Rig, camera: CameraId, header: Header) -> Self {
        let k = &rig.intrinsics;
        let (f, cx, cy) = (k.focal_px, k.cx, k.cy);
        let tx = match camera {
            CameraId::Left => 0.0,
            CameraId::Right => -f * rig.baseline.0,
        };
        Self {
            header,
            height: k.height,
            width: k.width,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [f, 0.0, cx, tx, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }
    }

    /// The CDR message (no binning, the whole image as region of interest).
    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(512);
        self.header.encode(&mut w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.f64_sequence(&self.d);
        w.f64_array(&self.k);
        w.f64_array(&self.r);
        w.f64_array(&self.p);
        w.u32(0); // binning_x
        w.u32(0); // binning_y
        for roi_field in [0, 0, 0, 0] {
            w.u32(roi_field); // x_offset, y_offset, height, width: 0 is the full image
        }
        w.u8(0); // do_rectify
        w.finish()
    }

    /// Reads a CDR message.
    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self {
            header: Header::decode(&mut r)?,
            height: r.u32("height")?,
            width: r.u32("width")?,
            distortion_model: r.string("distortion_model")?.to_owned(),
            d: r.f64_sequence("d")?,
            k: r.f64_array("k")?,
            r: r.f64_array("r")?,
            p: r.f64_array("p")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::RigConfig;

    fn header() -> Header {
        Header {
            stamp: Stamp::from_nanos(1_700_000_000_250_000_000),
            frame_id: "ripley_left_optical".into(),
        }
    }

    #[test]
    fn image_round_trips_and_has_the_ros_layout() {
        let pixels = [1u8, 2, 3, 4, 5, 6];
        let image = Image {
            header: header(),
            height: 1,
            width: 2,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: 6,
            data: &pixels,
        };
        let bytes = image.encode();
        // header (4) + sec (4) + nanosec (4) + frame_id (4 + 20, padded to 4): width at 40.
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(&bytes[4..8], &1_700_000_000i32.to_le_bytes());
        assert_eq!(&bytes[8..12], &250_000_000u32.to_le_bytes());
        assert_eq!(Image::decode(&bytes).unwrap(), image);
        assert_eq!(header().stamp.seconds(), 1_700_000_000.25);
    }

    #[test]
    fn camera_info_is_an_ideal_rectified_pair() {
        let rig = Rig::from_config(&RigConfig::default()).unwrap();
        let left = CameraInfo::of_rig(&rig, CameraId::Left, header());
        let right = CameraInfo::of_rig(&rig, CameraId::Right, header());
        let f = rig.intrinsics.focal_px;
        assert_eq!(left.p[3], 0.0);
        assert!((right.p[3] + f * rig.baseline.0).abs() < 1e-9);
        // The baseline a ROS stereo node recovers: −Tx / fx.
        assert!((-right.p[3] / right.p[0] - rig.baseline.0).abs() < 1e-12);
        assert_eq!(CameraInfo::decode(&right.encode()).unwrap(), right);
    }

    #[test]
    fn schemas_name_their_dependencies() {
        let schema = camera_info_schema();
        assert!(schema.starts_with("std_msgs/Header header\n"));
        assert!(schema.contains("\nMSG: sensor_msgs/RegionOfInterest\n"));
        assert!(schema.contains("\nMSG: builtin_interfaces/Time\nint32 sec\n"));
        assert!(compressed_image_schema().contains("string format\n"));
        assert!(image_schema().contains("uint8[] data\n"));
    }
}
