//! Video4Linux capture (cargo feature `v4l`): one device per eye, YUYV or MJPEG,
//! converted to RGB8, stamped with the driver's capture time mapped to session time.
//!
//! The `v4l` crate can panic: `Handle`'s and the stream's `Drop` unwrap errors, and
//! reading a format `expect`s that the driver's enum values are known ones. Every
//! call into it, drops included, runs inside [`std::panic::catch_unwind`] here, so a
//! driver quirk or an unplugged camera becomes a [`CameraError`], never a crash.
//! (This needs the default `panic = "unwind"`; the crate's profiles keep it.)

use super::clock::{ClockAnchor, SessionClock};
use super::config::PixelFormat;
use super::convert::{YUYV_BYTES_PER_PIXEL, mjpeg_to_rgb, yuyv_to_rgb};
use super::{CameraError, CameraSource};
use crate::frame::{CameraId, Frame, SessionTime};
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
        let wanted = Format::new(
            options.width,
            options.height,
            FourCC::new(&options.format.fourcc()),
        );
        let format = device
            .set_format(&wanted)
            .map_err(|e| unsupported(format!("cannot set the format: {e}")))?;
        let negotiated = Negotiated {
            width: format.width,
            height: format.height,
            stride: format.stride,
            fourcc: format.fourcc.repr,
        };
        check_negotiated(options, negotiated).map_err(unsupported)?;
        let params = device
            .set_params(&::v4l::video::capture::Parameters::with_fps(options.fps))
            .map_err(|e| unsupported(format!("cannot set {} fps: {e}", options.fps)))?;
        let interval = params.interval;
        if interval.numerator == 0 || interval.denominator != options.fps * interval.numerator {
            tracing::warn!(%camera, device = %source_name, asked = options.fps,
                interval = %format!("{}/{}", interval.numerator, interval.denominator),
                "v4l: the driver chose another frame rate");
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

    /// Dequeues one buffer: its bytes (copied out of the mapping), flags and stamp.
    fn dequeue(&mut self) -> Result<(Vec<u8>, u32, i64, i64), CameraError> {
        let timeout_ms = self.options.frame_timeout.as_millis();
        let stream = self
            .stream
            .as_mut()
            .ok_or_else(|| "the stream is closed".to_owned());
        let result = match stream {
            Err(reason) => return Err(self.disconnected(reason)),
            Ok(stream) => catch_unwind(AssertUnwindSafe(|| {
                CaptureStream::next(stream).map(|(bytes, meta)| {
                    let used = match meta.bytesused as usize {
                        0 => bytes.len(),
                        n => n.min(bytes.len()),
                    };
                    (
                        bytes[..used].to_vec(),
                        meta.flags.bits(),
                        i64::from(meta.timestamp.sec),
                        i64::from(meta.timestamp.usec),
                    )
                })
            })),
        };
        match result {
            Ok(Ok(buffer)) => Ok(buffer),
            Ok(Err(e)) if e.kind() == std::io::ErrorKind::TimedOut => {
                Err(self.disconnected(format!("no frame for {timeout_ms} ms")))
            }
            Ok(Err(e)) if e.raw_os_error() == Some(ENODEV) => {
                Err(self.disconnected(format!("{e}: the camera was unplugged")))
            }
            Ok(Err(e)) => Err(self.disconnected(e.to_string())),
            Err(payload) => Err(self.disconnected(format!(
                "the v4l layer panicked: {}",
                panic_message(payload.as_ref())
            ))),
        }
    }
}

impl CameraSource for V4lCamera {
    fn camera(&self) -> CameraId {
        self.camera
    }

    fn describe(&self) -> String {
        format!(
            "{} {}x{} {} @ {} fps",
            self.options.device.display(),
            self.negotiated.width,
            self.negotiated.height,
            fourcc_text(self.negotiated.fourcc),
            self.options.fps
        )
    }

    fn next_frame(&mut self) -> Result<Option<Frame>, CameraError> {
        let (bytes, flags, sec, usec) = self.dequeue()?;
        let dequeued_at = self.clock.now();
        let bad_frame = |reason: String| CameraError::BadFrame {
            camera: self.camera,
            reason,
        };
        if flags & BufferFlags::ERROR.bits() != 0 {
            return Err(bad_frame(
                "the driver flagged the buffer as corrupt".to_owned(),
            ));
        }
        let Negotiated {
            width,
            height,
            stride,
            ..
        } = self.negotiated;
        let rgb = match self.options.format {
            PixelFormat::Yuyv => {
                let stride = (stride as usize).max(width as usize * YUYV_BYTES_PER_PIXEL);
                yuyv_to_rgb(&bytes, width, height, stride)
            }
            PixelFormat::Mjpeg => mjpeg_to_rgb(&bytes, width, height),
        }
        .map_err(|e| bad_frame(e.to_string()))?;
        let captured_at = capture_time(flags, sec, usec, &self.anchor, dequeued_at);
        let frame = Frame::new(self.camera, self.seq, captured_at, width, height, rgb)
            .map_err(|e| bad_frame(e.to_string()))?;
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
        };
        assert_eq!(check_negotiated(&asked, same), Ok(()));
        let other = Negotiated {
            width: 640,
            height: 480,
            stride: 1280,
            fourcc: *b"MJPG",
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
