//! Video4Linux capture (cargo feature `v4l`): one device per eye, YUYV or MJPEG,
//! converted to RGB8, stamped with the driver's capture time mapped to session time.
//!
//! The `v4l` crate can panic: `Handle`'s and the stream's `Drop` unwrap errors, and
//! reading a format `expect`s that the driver's enum values are known ones. Every
//! call into it, drops included, runs inside [`std::panic::catch_unwind`] here, so a
//! driver quirk or an unplugged camera becomes a [`CameraError`], never a crash.
//! (This needs the default `panic = "unwind"`; the crate's profiles keep it.)

use super::ControlReading;
use super::clock::{ClockAnchor, SessionClock};
use super::config::{ControlSetting, PixelFormat, V4lControl};
use super::convert::{YUYV_BYTES_PER_PIXEL, YcbcrRange, mjpeg_to_rgb, yuyv_to_rgb};
use super::{CameraError, CameraSource, FrameFault, SourceStatus};
use crate::frame::{CameraId, Frame, SessionTime};
use crate::units::Seconds;
use ::v4l::buffer::{Flags as BufferFlags, Type as BufferType};
use ::v4l::capability::Flags as CapabilityFlags;
use ::v4l::io::mmap::Stream;
use ::v4l::io::traits::CaptureStream;
use ::v4l::video::Capture;
use ::v4l::{Device, Format, FourCC};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::time::Duration;

/// The kernel's errno for a device that went away (unplugged).
const ENODEV: i32 = 19;
/// The kernel's errno for a device another process (or this one) holds.
const EBUSY: i32 = 16;
/// The kernel's errno uvcvideo gives when the USB bus has no bandwidth left for a stream.
const ENOSPC: i32 = 28;
/// Microseconds in a second, for the driver's `timeval` stamps.
const MICROS_PER_SECOND: i64 = 1_000_000;

/// Everything needed to open one device (validated `[cameras.v4l.*]` values).
#[derive(Clone, Debug, PartialEq)]
pub struct V4lOptions {
    /// The device node.
    pub device: PathBuf,
    /// Capture width, pixels.
    pub width: u32,
    /// Capture height, pixels.
    pub height: u32,
    /// Frames per second asked of the driver.
    pub fps: u32,
    /// The pixel format asked of the driver.
    pub format: PixelFormat,
    /// Memory-mapped driver buffers.
    pub buffers: u32,
    /// No frame for this long counts as a disconnect.
    pub frame_timeout: Duration,
    /// Controls set after opening, in order.
    pub controls: Vec<ControlSetting>,
    /// The config key of the controls table (`cameras.v4l.left.controls`), for errors.
    pub controls_key: String,
}

/// What the driver agreed to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Negotiated {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Bytes per row (YUYV rows may be padded).
    pub stride: u32,
    /// The pixel format's four-character code.
    pub fourcc: [u8; 4],
    /// The YCbCr range the driver reports for the format (used by the YUYV conversion).
    pub range: YcbcrRange,
}

fn fourcc_text(code: [u8; 4]) -> String {
    code.iter()
        .map(|&b| if b.is_ascii_graphic() { b as char } else { '?' })
        .collect()
}

/// Checks the driver's answer to a format request: drivers silently substitute the
/// nearest mode they have, which would feed the pipeline the wrong geometry.
pub fn check_negotiated(options: &V4lOptions, got: Negotiated) -> Result<(), String> {
    let wanted = options.format.fourcc();
    if got.fourcc != wanted || (got.width, got.height) != (options.width, options.height) {
        return Err(format!(
            "asked for {} {}x{}, the driver offers {} {}x{}",
            fourcc_text(wanted),
            options.width,
            options.height,
            fourcc_text(got.fourcc),
            got.width,
            got.height
        ));
    }
    Ok(())
}

/// What an I/O error from the driver means for the camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriverFault {
    /// EBUSY: another process holds the device (or a second eye names the same node).
    Busy,
    /// ENOSPC on stream start: the USB bus cannot carry another stream this size.
    NoBandwidth,
    /// ENODEV: the camera was unplugged.
    Unplugged,
    /// No frame within the frame timeout.
    TimedOut,
    /// Anything else.
    Other,
}

/// Reads an I/O error of the v4l layer.
pub fn driver_fault(error: &std::io::Error) -> DriverFault {
    match error.raw_os_error() {
        Some(EBUSY) => DriverFault::Busy,
        Some(ENOSPC) => DriverFault::NoBandwidth,
        Some(ENODEV) => DriverFault::Unplugged,
        _ if error.kind() == std::io::ErrorKind::TimedOut => DriverFault::TimedOut,
        _ => DriverFault::Other,
    }
}

/// What to do about the bandwidth refusal, named for the user.
pub const NO_BANDWIDTH_REMEDIES: &str = "the USB bus has no bandwidth left for this stream (ENOSPC; uvcvideo reserves what the camera asks for, about 83 Mbit/s for 640x480 YUYV at 15 fps): set format = \"mjpeg\" for this camera, or a lower width/height or fps, or plug the cameras into ports on different USB buses (lsusb -t shows them)";

/// The camera error for `error` from the driver while `doing` something; `otherwise`
/// makes the error of a fault with no meaning of its own.
pub fn device_error(
    camera: CameraId,
    source_name: &str,
    doing: &str,
    error: &std::io::Error,
    timeout: Duration,
    otherwise: impl FnOnce(String) -> CameraError,
) -> CameraError {
    let source_name = source_name.to_owned();
    match driver_fault(error) {
        DriverFault::Busy => CameraError::Unavailable {
            camera,
            source_name,
            reason: format!(
                "{doing}: {error}: the device is busy (another program has it open?); retrying"
            ),
        },
        DriverFault::NoBandwidth => CameraError::Unsupported {
            camera,
            reason: format!("{source_name}: {doing}: {NO_BANDWIDTH_REMEDIES}"),
        },
        DriverFault::Unplugged => CameraError::Disconnected {
            camera,
            source_name,
            reason: format!("{doing}: {error}: the camera was unplugged"),
        },
        DriverFault::TimedOut => CameraError::Disconnected {
            camera,
            source_name,
            reason: format!("{doing}: no frame for {} ms", timeout.as_millis()),
        },
        DriverFault::Other => otherwise(format!("{doing}: {error}")),
    }
}

/// The YCbCr range of a format the driver reports: V4L2's default quantization of
/// a YUV format is limited range, and full range when said so (or for JPEG's colour
/// space).
pub fn ycbcr_range(
    quantization: ::v4l::format::Quantization,
    colorspace: ::v4l::format::Colorspace,
) -> YcbcrRange {
    use ::v4l::format::{Colorspace, Quantization};
    match (quantization, colorspace) {
        (Quantization::FullRange, _) => YcbcrRange::Full,
        (Quantization::Default, Colorspace::JPEG) => YcbcrRange::Full,
        _ => YcbcrRange::Limited,
    }
}

/// The negotiated frame interval (`numerator / denominator` seconds), if sensible.
pub fn frame_interval(numerator: u32, denominator: u32) -> Option<Seconds> {
    (numerator > 0 && denominator > 0)
        .then(|| Seconds(f64::from(numerator) / f64::from(denominator)))
}

/// Checks one dequeued buffer and returns how many of its bytes hold the frame: the
/// driver's error flag, and for a raw format fewer bytes than a frame takes, make it
/// a bad frame (`needed` 0: a compressed format, whose decoder checks it).
pub fn check_buffer(
    flags: u32,
    bytesused: u32,
    length: usize,
    needed: usize,
) -> Result<usize, FrameFault> {
    if flags & BufferFlags::ERROR.bits() != 0 {
        return Err(FrameFault::DriverFlagged);
    }
    // Some drivers leave bytesused at 0 for a full buffer.
    let used = match bytesused as usize {
        0 => length,
        n => n.min(length),
    };
    if used < needed {
        return Err(FrameFault::ShortBuffer { used, needed });
    }
    Ok(used)
}

/// Frames the driver dropped, counted from the gaps in its buffer sequence numbers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SequenceGaps {
    last: Option<u32>,
    dropped: u64,
}

/// A sequence jump larger than this is a restarted stream, not lost frames.
const SEQUENCE_RESTART: u32 = 1 << 16;

impl SequenceGaps {
    /// Takes the next buffer's sequence number; returns how many frames were lost
    /// just before it.
    pub fn note(&mut self, sequence: u32) -> u64 {
        let missed = match self.last {
            Some(last) => {
                let step = sequence.wrapping_sub(last);
                if step == 0 || step > SEQUENCE_RESTART {
                    0
                } else {
                    u64::from(step - 1)
                }
            }
            None => 0,
        };
        self.last = Some(sequence);
        self.dropped += missed;
        missed
    }

    /// Notes a dequeued buffer's sequence number, good buffer or bad, then checks the
    /// buffer (`check_buffer`): a bad frame is counted once, as bad, and not again as
    /// lost by the driver when the next good one comes.
    pub fn admit(
        &mut self,
        sequence: u32,
        flags: u32,
        bytesused: u32,
        length: usize,
        needed: usize,
    ) -> Result<usize, FrameFault> {
        self.note(sequence);
        check_buffer(flags, bytesused, length, needed)
    }

    /// Frames lost so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// The sizes a device offers for a format, as `WxH` (stepwise ranges as `min–max`).
pub fn describe_sizes(sizes: &[::v4l::framesize::FrameSizeEnum]) -> String {
    use ::v4l::framesize::FrameSizeEnum;
    let listed: Vec<String> = sizes
        .iter()
        .map(|size| match size {
            FrameSizeEnum::Discrete(d) => format!("{}x{}", d.width, d.height),
            FrameSizeEnum::Stepwise(s) => format!(
                "{}x{} to {}x{} in steps of {}x{}",
                s.min_width, s.min_height, s.max_width, s.max_height, s.step_width, s.step_height
            ),
        })
        .collect();
    if listed.is_empty() {
        "none listed".to_owned()
    } else {
        listed.join(", ")
    }
}

/// The V4L2 id of a control.
pub fn control_id(control: V4lControl) -> u32 {
    use ::v4l::v4l_sys as sys;
    match control {
        V4lControl::ExposureAuto => sys::V4L2_CID_EXPOSURE_AUTO,
        V4lControl::ExposureAutoPriority => sys::V4L2_CID_EXPOSURE_AUTO_PRIORITY,
        V4lControl::WhiteBalanceTemperatureAuto => sys::V4L2_CID_AUTO_WHITE_BALANCE,
        V4lControl::FocusAuto => sys::V4L2_CID_FOCUS_AUTO,
        V4lControl::ExposureAbsolute => sys::V4L2_CID_EXPOSURE_ABSOLUTE,
        V4lControl::WhiteBalanceTemperature => sys::V4L2_CID_WHITE_BALANCE_TEMPERATURE,
        V4lControl::FocusAbsolute => sys::V4L2_CID_FOCUS_ABSOLUTE,
        V4lControl::Gain => sys::V4L2_CID_GAIN,
        V4lControl::Brightness => sys::V4L2_CID_BRIGHTNESS,
        V4lControl::Contrast => sys::V4L2_CID_CONTRAST,
        V4lControl::Saturation => sys::V4L2_CID_SATURATION,
        V4lControl::Sharpness => sys::V4L2_CID_SHARPNESS,
        V4lControl::BacklightCompensation => sys::V4L2_CID_BACKLIGHT_COMPENSATION,
        V4lControl::PowerLineFrequency => sys::V4L2_CID_POWER_LINE_FREQUENCY,
    }
}

/// A control's range as the device describes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ControlRange {
    /// Lowest value.
    pub minimum: i64,
    /// Highest value.
    pub maximum: i64,
    /// Values step from the minimum by this (at least 1).
    pub step: u64,
}

/// Checks an asked value against the device's range for it; the problem in words.
pub fn check_control_value(value: i64, range: ControlRange) -> Result<(), String> {
    let ControlRange {
        minimum,
        maximum,
        step,
    } = range;
    if !(minimum..=maximum).contains(&value) {
        return Err(format!(
            "{value} is outside the camera's range {minimum}..={maximum}"
        ));
    }
    let step = step.max(1);
    if !(value - minimum).unsigned_abs().is_multiple_of(step) {
        return Err(format!(
            "{value} is not one of the camera's steps ({minimum}, {}, ... by {step})",
            minimum.saturating_add(step as i64)
        ));
    }
    Ok(())
}

/// Sets `settings` on `device` in order and reads each back; an unknown control or
/// a value the camera refuses is an error naming its key under `key`.
fn apply_controls(
    device: &Device,
    settings: &[ControlSetting],
    key: &str,
) -> Result<Vec<ControlReading>, String> {
    if settings.is_empty() {
        return Ok(Vec::new());
    }
    let described = device
        .query_controls()
        .map_err(|e| format!("{key}: cannot list the camera's controls: {e}"))?;
    let mut readings = Vec::with_capacity(settings.len());
    for setting in settings {
        let name = setting.control.name();
        let id = control_id(setting.control);
        let Some(description) = described.iter().find(|d| d.id == id) else {
            let offered: Vec<&str> = V4lControl::ALL
                .into_iter()
                .filter(|c| described.iter().any(|d| d.id == control_id(*c)))
                .map(V4lControl::name)
                .collect();
            return Err(format!(
                "{key}.{name}: this camera has no such control (of those ripley knows it has: {})",
                if offered.is_empty() {
                    "none".to_owned()
                } else {
                    offered.join(", ")
                }
            ));
        };
        let range = ControlRange {
            minimum: description.minimum,
            maximum: description.maximum,
            step: description.step,
        };
        check_control_value(setting.value, range).map_err(|p| format!("{key}.{name}: {p}"))?;
        let value = match description.typ {
            ::v4l::control::Type::Boolean => ::v4l::control::Value::Boolean(setting.value != 0),
            _ => ::v4l::control::Value::Integer(setting.value),
        };
        device
            .set_control(::v4l::control::Control { id, value })
            .map_err(|e| format!("{key}.{name}: the camera refused {}: {e}", setting.value))?;
        let read_back = match device.control(id).map(|c| c.value) {
            Ok(::v4l::control::Value::Integer(v)) => Some(v),
            Ok(::v4l::control::Value::Boolean(on)) => Some(i64::from(on)),
            _ => None,
        };
        if read_back != Some(setting.value) {
            tracing::warn!(
                control = name,
                asked = setting.value,
                ?read_back,
                "v4l: the camera holds another value than asked"
            );
        }
        readings.push(ControlReading {
            name: name.to_owned(),
            asked: setting.value,
            read_back,
        });
    }
    Ok(readings)
}

/// The capture time of a buffer. Drivers that stamp with the monotonic clock (the
/// norm since Linux 3.10, flagged in the buffer) map through `anchor`; a buffer with
/// another or no stamp gets the time it was dequeued (`dequeued_at`).
pub fn capture_time(
    flags: u32,
    sec: i64,
    usec: i64,
    anchor: &ClockAnchor,
    dequeued_at: SessionTime,
) -> SessionTime {
    let monotonic =
        flags & BufferFlags::TIMESTAMP_MASK.bits() == BufferFlags::TIMESTAMP_MONOTONIC.bits();
    let valid = sec > 0 && (0..MICROS_PER_SECOND).contains(&usec);
    if !(monotonic && valid) {
        return dequeued_at;
    }
    let stamp =
        Duration::from_secs(sec.unsigned_abs()) + Duration::from_micros(usec.unsigned_abs());
    anchor.to_session(stamp)
}

/// The kernel's monotonic clock now: the clock drivers stamp buffers with.
fn kernel_monotonic_now() -> Option<Duration> {
    let mut now = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the valid, owned `now`.
    let status = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut now) };
    (status == 0).then(|| {
        Duration::from_secs(now.tv_sec.unsigned_abs())
            + Duration::from_nanos(now.tv_nsec.unsigned_abs())
    })
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_owned())
}

/// Runs `f` (which calls into the v4l crate) so that a panic inside becomes `on_panic`.
fn guarded<T>(
    f: impl FnOnce() -> Result<T, CameraError>,
    on_panic: impl FnOnce(String) -> CameraError,
) -> Result<T, CameraError> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|payload| {
        Err(on_panic(format!(
            "the v4l layer panicked: {}",
            panic_message(payload.as_ref())
        )))
    })
}

/// One eye's Video4Linux device, streaming through memory-mapped buffers.
pub struct V4lCamera {
    camera: CameraId,
    options: V4lOptions,
    negotiated: Negotiated,
    /// Always `Some` until dropped; an `Option` so `Drop` can move it into the guard.
    stream: Option<Stream<'static>>,
    device: Option<Device>,
    anchor: ClockAnchor,
    clock: SessionClock,
    seq: u64,
    /// The negotiated frame interval (`None`: the driver gave none).
    interval: Option<Seconds>,
    gaps: SequenceGaps,
    /// Whether a buffer was dequeued yet (the stream starts on the first dequeue).
    streaming: bool,
    /// The controls set at opening, as read back.
    controls: Vec<ControlReading>,
}

impl V4lCamera {
    /// Opens `options.device`, sets format and rate, and maps the buffers. A missing
    /// or busy device is `Unavailable`; a format the driver will not give is
    /// `Unsupported`.
    pub fn open(
        camera: CameraId,
        options: &V4lOptions,
        clock: &SessionClock,
    ) -> Result<Self, CameraError> {
        let source_name = options.device.display().to_string();
        guarded(
            || Self::open_unguarded(camera, options, clock),
            |reason| CameraError::Unsupported {
                camera,
                reason: format!("{source_name}: {reason}"),
            },
        )
    }

    fn open_unguarded(
        camera: CameraId,
        options: &V4lOptions,
        clock: &SessionClock,
    ) -> Result<Self, CameraError> {
        let source_name = options.device.display().to_string();
        let unavailable = |reason: String| CameraError::Unavailable {
            camera,
            source_name: source_name.clone(),
            reason,
        };
        let unsupported = |reason: String| CameraError::Unsupported {
            camera,
            reason: format!("{source_name}: {reason}"),
        };
        let timeout = options.frame_timeout;
        let device = Device::with_path(&options.device).map_err(|e| {
            unavailable(match e.kind() {
                std::io::ErrorKind::NotFound => format!("{e}: is the camera plugged in?"),
                std::io::ErrorKind::PermissionDenied => {
                    format!("{e}: is the user in the 'video' group?")
                }
                _ => e.to_string(),
            })
        })?;
        let caps = device
            .query_caps()
            .map_err(|e| unavailable(format!("cannot query capabilities: {e}")))?;
        let needed = CapabilityFlags::VIDEO_CAPTURE | CapabilityFlags::STREAMING;
        if !caps.capabilities.contains(needed) {
            return Err(unsupported(format!(
                "'{}' ({}) is not a streaming capture device",
                caps.card, caps.driver
            )));
        }
        let fourcc = FourCC::new(&options.format.fourcc());
        let wanted = Format::new(options.width, options.height, fourcc);
        let format = device.set_format(&wanted).map_err(|e| {
            device_error(
                camera,
                &source_name,
                "setting the format",
                &e,
                timeout,
                unsupported,
            )
        })?;
        let negotiated = Negotiated {
            width: format.width,
            height: format.height,
            stride: format.stride,
            fourcc: format.fourcc.repr,
            range: ycbcr_range(format.quantization, format.colorspace),
        };
        check_negotiated(options, negotiated).map_err(|refusal| {
            // The sizes the device offers in the asked format tell the user what to ask.
            let sizes: Vec<_> = device
                .enum_framesizes(fourcc)
                .map(|sizes| sizes.into_iter().map(|s| s.size).collect())
                .unwrap_or_default();
            unsupported(format!(
                "{refusal}; {} sizes it offers: {}",
                fourcc_text(options.format.fourcc()),
                describe_sizes(&sizes)
            ))
        })?;
        let params = device
            .set_params(&::v4l::video::capture::Parameters::with_fps(options.fps))
            .map_err(|e| {
                device_error(
                    camera,
                    &source_name,
                    &format!("setting {} fps", options.fps),
                    &e,
                    timeout,
                    unsupported,
                )
            })?;
        let interval = frame_interval(params.interval.numerator, params.interval.denominator);
        let controls = apply_controls(&device, &options.controls, &options.controls_key)
            .map_err(unsupported)?;
        if interval.is_none_or(|i| (i.0 * f64::from(options.fps) - 1.0).abs() > 1e-6) {
            tracing::warn!(%camera, device = %source_name, asked = options.fps,
                interval = %format!("{}/{}", params.interval.numerator, params.interval.denominator),
                "v4l: the driver chose another frame rate; pairing and health use its rate");
        }
        let mut stream =
            Stream::with_buffers(&device, BufferType::VideoCapture, options.buffers)
                .map_err(|e| unavailable(format!("cannot map {} buffers: {e}", options.buffers)))?;
        stream.set_timeout(options.frame_timeout);
        let kernel = kernel_monotonic_now()
            .ok_or_else(|| unsupported("the monotonic clock cannot be read".to_owned()))?;
        let anchor = ClockAnchor {
            kernel,
            session: clock.now(),
        };
        tracing::info!(%camera, device = %source_name, driver = %caps.driver, card = %caps.card,
            format = %fourcc_text(negotiated.fourcc), width = negotiated.width,
            height = negotiated.height, "v4l: streaming");
        Ok(Self {
            camera,
            options: options.clone(),
            negotiated,
            stream: Some(stream),
            device: Some(device),
            anchor,
            clock: *clock,
            seq: 0,
            interval,
            gaps: SequenceGaps::default(),
            streaming: false,
            controls,
        })
    }

    /// The format the driver agreed to.
    pub fn negotiated(&self) -> Negotiated {
        self.negotiated
    }

    fn disconnected(&self, reason: String) -> CameraError {
        CameraError::Disconnected {
            camera: self.camera,
            source_name: self.options.device.display().to_string(),
            reason,
        }
    }

    /// Dequeues one buffer: its bytes (copied out of the mapping, up to what the
    /// driver used, or a bad frame) and its stamp.
    // `timeval`'s fields are i64 here but i32 on 32-bit targets (a Raspberry Pi's).
    #[allow(clippy::useless_conversion)]
    fn dequeue(&mut self) -> Result<Result<Dequeued, FrameFault>, CameraError> {
        let needed = match self.options.format {
            PixelFormat::Yuyv => {
                let Negotiated {
                    width,
                    height,
                    stride,
                    ..
                } = self.negotiated;
                let row = width as usize * YUYV_BYTES_PER_PIXEL;
                (stride as usize).max(row) * (height as usize).saturating_sub(1) + row
            }
            PixelFormat::Mjpeg => 0,
        };
        let stream = self
            .stream
            .as_mut()
            .ok_or_else(|| "the stream is closed".to_owned());
        let gaps = &mut self.gaps;
        let result = match stream {
            Err(reason) => return Err(self.disconnected(reason)),
            Ok(stream) => catch_unwind(AssertUnwindSafe(|| {
                CaptureStream::next(stream).map(|(bytes, meta)| {
                    gaps.admit(
                        meta.sequence,
                        meta.flags.bits(),
                        meta.bytesused,
                        bytes.len(),
                        needed,
                    )
                    .map(|used| Dequeued {
                        bytes: bytes[..used].to_vec(),
                        flags: meta.flags.bits(),
                        sec: i64::from(meta.timestamp.sec),
                        usec: i64::from(meta.timestamp.usec),
                    })
                })
            })),
        };
        let doing = if self.streaming {
            "reading a frame"
        } else {
            "starting the stream"
        };
        self.streaming = true;
        match result {
            Ok(Ok(buffer)) => Ok(buffer),
            Ok(Err(e)) => {
                let source_name = self.options.device.display().to_string();
                Err(device_error(
                    self.camera,
                    &source_name,
                    doing,
                    &e,
                    self.options.frame_timeout,
                    |reason| self.disconnected(reason),
                ))
            }
            Err(payload) => Err(self.disconnected(format!(
                "the v4l layer panicked: {}",
                panic_message(payload.as_ref())
            ))),
        }
    }
}

/// One buffer as dequeued.
struct Dequeued {
    bytes: Vec<u8>,
    flags: u32,
    sec: i64,
    usec: i64,
}

impl CameraSource for V4lCamera {
    fn camera(&self) -> CameraId {
        self.camera
    }

    fn describe(&self) -> String {
        let rate = match self.interval {
            Some(interval) => format!("{:.2} fps", 1.0 / interval.0),
            None => format!("{} fps asked", self.options.fps),
        };
        format!(
            "{} {}x{} {} @ {rate}",
            self.options.device.display(),
            self.negotiated.width,
            self.negotiated.height,
            fourcc_text(self.negotiated.fourcc),
        )
    }

    fn status(&self) -> SourceStatus {
        SourceStatus {
            frame_interval: self.interval,
            driver_drops: self.gaps.dropped(),
            controls: self.controls.clone(),
        }
    }

    fn next_frame(&mut self) -> Result<Option<Frame>, CameraError> {
        let buffer = self.dequeue()?;
        let dequeued_at = self.clock.now();
        let camera = self.camera;
        let bad_frame = |fault: FrameFault| CameraError::BadFrame { camera, fault };
        let buffer = buffer.map_err(bad_frame)?;
        let Negotiated {
            width,
            height,
            stride,
            range,
            ..
        } = self.negotiated;
        let rgb = match self.options.format {
            PixelFormat::Yuyv => {
                let stride = (stride as usize).max(width as usize * YUYV_BYTES_PER_PIXEL);
                yuyv_to_rgb(&buffer.bytes, width, height, stride, range)
            }
            PixelFormat::Mjpeg => mjpeg_to_rgb(&buffer.bytes, width, height),
        }
        .map_err(|e| bad_frame(e.into()))?;
        let captured_at = capture_time(
            buffer.flags,
            buffer.sec,
            buffer.usec,
            &self.anchor,
            dequeued_at,
        );
        let frame = Frame::new(self.camera, self.seq, captured_at, width, height, rgb)
            .map_err(|e| bad_frame(e.into()))?;
        self.seq += 1;
        Ok(Some(frame))
    }
}

impl Drop for V4lCamera {
    fn drop(&mut self) {
        // The stream's Drop panics when STREAMOFF fails, the handle's when close fails:
        // both run here, inside the boundary, stream first (it holds the handle too).
        let stream = self.stream.take();
        let device = self.device.take();
        let outcome = catch_unwind(AssertUnwindSafe(move || {
            drop(stream);
            drop(device);
        }));
        if let Err(payload) = outcome {
            tracing::warn!(camera = %self.camera, device = %self.options.device.display(),
                reason = %panic_message(payload.as_ref()), "v4l: closing the device failed");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(device: &str) -> V4lOptions {
        V4lOptions {
            device: PathBuf::from(device),
            width: 720,
            height: 480,
            fps: 15,
            format: PixelFormat::Yuyv,
            buffers: 4,
            frame_timeout: Duration::from_millis(500),
            controls: Vec::new(),
            controls_key: "cameras.v4l.left.controls".into(),
        }
    }

    #[test]
    fn a_missing_device_is_unavailable_and_named() {
        let error = V4lCamera::open(
            CameraId::Right,
            &options("/dev/video-ripley-test-missing"),
            &SessionClock::start_now(),
        )
        .err()
        .unwrap();
        assert!(error.is_transient());
        let text = error.to_string();
        assert!(
            matches!(
                error,
                CameraError::Unavailable {
                    camera: CameraId::Right,
                    ..
                }
            ),
            "{text}"
        );
        assert!(text.contains("/dev/video-ripley-test-missing"), "{text}");
        assert!(text.contains("plugged in"), "{text}");
    }

    #[test]
    fn a_file_that_is_not_a_camera_is_rejected_without_a_panic() {
        // A regular file opens, but every V4L ioctl on it fails.
        let file = tempfile::NamedTempFile::new().unwrap();
        let path = file.path().to_str().unwrap().to_owned();
        let error = V4lCamera::open(CameraId::Left, &options(&path), &SessionClock::start_now())
            .err()
            .unwrap();
        assert!(error.to_string().contains(&path), "{error}");
    }

    #[test]
    fn a_nul_byte_in_the_path_is_an_error_not_a_panic() {
        // The crate unwraps CString::new on the path; the guard turns that into an error.
        let error = V4lCamera::open(
            CameraId::Left,
            &options("/dev/vid\0eo0"),
            &SessionClock::start_now(),
        )
        .err()
        .unwrap();
        assert!(!matches!(error, CameraError::BadFrame { .. }), "{error}");
    }

    #[test]
    fn the_driver_substituting_a_format_is_unsupported() {
        let asked = options("/dev/video0");
        let same = Negotiated {
            width: 720,
            height: 480,
            stride: 1440,
            fourcc: *b"YUYV",
            range: YcbcrRange::Limited,
        };
        assert_eq!(check_negotiated(&asked, same), Ok(()));
        let other = Negotiated {
            width: 640,
            height: 480,
            stride: 1280,
            fourcc: *b"MJPG",
            range: YcbcrRange::Full,
        };
        assert_eq!(
            check_negotiated(&asked, other),
            Err("asked for YUYV 720x480, the driver offers MJPG 640x480".to_owned())
        );
    }

    #[test]
    fn monotonic_stamps_map_to_session_time_others_fall_back() {
        let anchor = ClockAnchor {
            kernel: Duration::from_secs(5_000),
            session: SessionTime(10.0),
        };
        let dequeued = SessionTime(10.9);
        let monotonic = BufferFlags::TIMESTAMP_MONOTONIC.bits() | BufferFlags::DONE.bits();
        let t = capture_time(monotonic, 5_000, 750_000, &anchor, dequeued);
        assert!((t.seconds() - 10.75).abs() < 1e-9, "{t:?}");
        // Copied (memory-to-memory) or unknown stamps are not capture times.
        let copied = BufferFlags::TIMESTAMP_COPY.bits();
        assert_eq!(
            capture_time(copied, 5_000, 750_000, &anchor, dequeued),
            dequeued
        );
        assert_eq!(capture_time(0, 5_000, 750_000, &anchor, dequeued), dequeued);
        // A zero or malformed stamp falls back too.
        assert_eq!(capture_time(monotonic, 0, 0, &anchor, dequeued), dequeued);
        assert_eq!(
            capture_time(monotonic, 5_000, 2_000_000, &anchor, dequeued),
            dequeued
        );
    }

    fn os_error(errno: i32) -> std::io::Error {
        std::io::Error::from_raw_os_error(errno)
    }

    fn camera_error(error: &std::io::Error, doing: &str) -> CameraError {
        device_error(
            CameraId::Right,
            "/dev/video2",
            doing,
            error,
            Duration::from_millis(2_000),
            |reason| CameraError::Disconnected {
                camera: CameraId::Right,
                source_name: "/dev/video2".into(),
                reason,
            },
        )
    }

    #[test]
    fn no_bandwidth_on_stream_start_names_the_remedies_and_is_not_retried() {
        let error = camera_error(&os_error(ENOSPC), "starting the stream");
        assert!(!error.is_transient(), "{error}");
        let text = error.to_string();
        for remedy in ["mjpeg", "lower width/height or fps", "different USB buses"] {
            assert!(text.contains(remedy), "{remedy}: {text}");
        }
        assert!(
            text.contains("/dev/video2") && text.contains("starting the stream"),
            "{text}"
        );
    }

    #[test]
    fn a_busy_device_is_unavailable_and_retried_an_unplugged_one_disconnected() {
        let busy = camera_error(&os_error(EBUSY), "setting the format");
        assert!(matches!(busy, CameraError::Unavailable { .. }), "{busy}");
        assert!(busy.to_string().contains("busy"), "{busy}");
        assert_eq!(busy.action(), crate::camera::ErrorAction::Reopen);
        let gone = camera_error(&os_error(ENODEV), "reading a frame");
        assert!(matches!(gone, CameraError::Disconnected { .. }), "{gone}");
        assert!(gone.to_string().contains("unplugged"), "{gone}");
        let late = camera_error(
            &std::io::Error::from(std::io::ErrorKind::TimedOut),
            "reading a frame",
        );
        assert!(late.to_string().contains("no frame for 2000 ms"), "{late}");
        // A fault without a meaning of its own is the caller's.
        let other = camera_error(&os_error(5), "reading a frame");
        assert!(matches!(other, CameraError::Disconnected { .. }), "{other}");
        assert_eq!(driver_fault(&os_error(5)), DriverFault::Other);
    }

    #[test]
    fn buffers_are_checked_for_the_error_flag_and_their_length() {
        let done = BufferFlags::DONE.bits();
        assert_eq!(check_buffer(done, 691_200, 691_200, 691_200), Ok(691_200));
        // bytesused 0: the whole buffer; above the buffer: clipped to it.
        assert_eq!(check_buffer(done, 0, 691_200, 691_200), Ok(691_200));
        assert_eq!(check_buffer(done, 900_000, 691_200, 691_200), Ok(691_200));
        assert_eq!(
            check_buffer(done | BufferFlags::ERROR.bits(), 691_200, 691_200, 691_200),
            Err(FrameFault::DriverFlagged)
        );
        assert_eq!(
            check_buffer(done, 460_800, 691_200, 691_200),
            Err(FrameFault::ShortBuffer {
                used: 460_800,
                needed: 691_200
            })
        );
        // A compressed frame's length is the decoder's to judge.
        assert_eq!(check_buffer(done, 31_000, 691_200, 0), Ok(31_000));
    }

    #[test]
    fn sequence_gaps_count_the_driver_s_lost_frames() {
        let mut gaps = SequenceGaps::default();
        assert_eq!(gaps.note(7), 0);
        assert_eq!(gaps.note(8), 0);
        assert_eq!(gaps.note(11), 2);
        // The counter wraps.
        let mut wrapping = SequenceGaps::default();
        wrapping.note(u32::MAX - 1);
        assert_eq!(wrapping.note(1), 2);
        // A restarted stream (back to 0) or a repeat is no loss.
        assert_eq!(gaps.note(0), 0);
        assert_eq!(gaps.note(0), 0);
        assert_eq!(gaps.dropped(), 2);
    }

    #[test]
    fn a_bad_buffer_is_no_frame_lost_by_the_driver() {
        let mut gaps = SequenceGaps::default();
        let (needed, length) = (691_200, 691_200);
        assert!(gaps.admit(4, 0, 691_200, length, needed).is_ok());
        // Sequence 5 comes flagged by the driver, 6 short: bad frames, not lost ones.
        assert_eq!(
            gaps.admit(5, BufferFlags::ERROR.bits(), 691_200, length, needed),
            Err(FrameFault::DriverFlagged)
        );
        assert!(gaps.admit(6, 0, 1_000, length, needed).is_err());
        assert!(gaps.admit(7, 0, 691_200, length, needed).is_ok());
        assert_eq!(gaps.dropped(), 0);
        // 8 never came: that one the driver lost.
        assert!(gaps.admit(9, 0, 691_200, length, needed).is_ok());
        assert_eq!(gaps.dropped(), 1);
    }

    #[test]
    fn the_negotiated_interval_and_range_are_read_from_the_driver() {
        use ::v4l::format::{Colorspace, Quantization};
        assert_eq!(frame_interval(1, 15), Some(Seconds(1.0 / 15.0)));
        assert_eq!(
            frame_interval(1_001, 30_000),
            Some(Seconds(1_001.0 / 30_000.0))
        );
        assert_eq!(frame_interval(0, 15), None);
        assert_eq!(frame_interval(1, 0), None);
        assert_eq!(
            ycbcr_range(Quantization::FullRange, Colorspace::SMPTE170M),
            YcbcrRange::Full
        );
        assert_eq!(
            ycbcr_range(Quantization::Default, Colorspace::JPEG),
            YcbcrRange::Full
        );
        assert_eq!(
            ycbcr_range(Quantization::Default, Colorspace::SMPTE170M),
            YcbcrRange::Limited
        );
        assert_eq!(
            ycbcr_range(Quantization::LimitedRange, Colorspace::JPEG),
            YcbcrRange::Limited
        );
    }

    #[test]
    fn refused_sizes_list_what_the_device_offers() {
        use ::v4l::framesize::{Discrete, FrameSizeEnum, Stepwise};
        let sizes = [
            FrameSizeEnum::Discrete(Discrete {
                width: 640,
                height: 480,
            }),
            FrameSizeEnum::Discrete(Discrete {
                width: 1280,
                height: 720,
            }),
            FrameSizeEnum::Stepwise(Stepwise {
                min_width: 160,
                max_width: 1920,
                step_width: 16,
                min_height: 120,
                max_height: 1080,
                step_height: 8,
            }),
        ];
        assert_eq!(
            describe_sizes(&sizes),
            "640x480, 1280x720, 160x120 to 1920x1080 in steps of 16x8"
        );
        assert_eq!(describe_sizes(&[]), "none listed");
    }

    #[test]
    fn control_values_are_checked_against_the_camera_s_range() {
        let exposure = ControlRange {
            minimum: 3,
            maximum: 2047,
            step: 1,
        };
        assert_eq!(check_control_value(250, exposure), Ok(()));
        assert_eq!(
            check_control_value(5000, exposure),
            Err("5000 is outside the camera's range 3..=2047".to_owned())
        );
        let temperature = ControlRange {
            minimum: 2800,
            maximum: 6500,
            step: 10,
        };
        assert_eq!(check_control_value(4600, temperature), Ok(()));
        assert_eq!(
            check_control_value(4605, temperature),
            Err("4605 is not one of the camera's steps (2800, 2810, ... by 10)".to_owned())
        );
        // Every named control has its own V4L2 id.
        let mut ids: Vec<u32> = V4lControl::ALL.into_iter().map(control_id).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), V4lControl::ALL.len());
        assert_eq!(control_id(V4lControl::Brightness), 0x0098_0900);
        assert_eq!(control_id(V4lControl::ExposureAuto), 0x009a_0901);
    }

    #[test]
    fn the_kernel_clock_reads() {
        let a = kernel_monotonic_now().unwrap();
        let b = kernel_monotonic_now().unwrap();
        assert!(b >= a);
    }

    #[test]
    fn a_panic_inside_the_guard_becomes_the_given_error() {
        let result: Result<(), CameraError> = guarded(
            || panic!("Invalid colorspace"),
            |reason| CameraError::Unsupported {
                camera: CameraId::Left,
                reason,
            },
        );
        let error = result.unwrap_err();
        assert_eq!(
            error.to_string(),
            "camera left: the v4l layer panicked: Invalid colorspace"
        );
    }
}
