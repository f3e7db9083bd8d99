//! Flow control between stages: frames are never queued without bound.
//!
//! A stage's input is a [`Slot`]: one place, latest wins. A producer that finds the
//! place still full overwrites it and counts a drop, so a stage that falls behind sees
//! only the freshest input and the drop counter says how far behind it fell. The actor
//! is woken by a message only when the slot goes from empty to full, so its mailbox
//! holds at most one wake-up per input.
//!
//! Headless runs (`ripley simulate`, benches) must be deterministic and lose nothing:
//! there the cameras take a [`Credits`] permit before each frame, and the last stage
//! gives it back when it is done with that frame, so no slot is ever overwritten.
//! A stage that holds frames back (the stereo pairer) must hear when an eye's stream
//! is over ([`StreamEnds`]), or what it holds would keep its credits for good.

use crate::frame::CameraId;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// A latest-wins input place.
pub struct Slot<T> {
    value: Mutex<Option<T>>,
    dropped: AtomicU64,
}

impl<T> Default for Slot<T> {
    fn default() -> Self {
        Self {
            value: Mutex::new(None),
            dropped: AtomicU64::new(0),
        }
    }
}

/// What [`Slot::offer`] found.
#[derive(Debug, PartialEq, Eq)]
pub enum Offered {
    /// The slot was empty: the consumer must be woken.
    WakeConsumer,
    /// A stale value was replaced (and counted as dropped); a wake-up is already pending.
    ReplacedStale,
}

impl<T> Slot<T> {
    /// An empty slot.
    pub fn new() -> Arc<Self> {
        Arc::new(Self::default())
    }

    fn lock(&self) -> MutexGuard<'_, Option<T>> {
        // A panic while holding this lock cannot leave the Option half-written.
        self.value
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Puts a value in, replacing (and counting) a stale one.
    pub fn offer(&self, value: T) -> Offered {
        let mut v = self.lock();
        let replaced = v.replace(value).is_some();
        if replaced {
            self.dropped.fetch_add(1, Ordering::Relaxed);
            Offered::ReplacedStale
        } else {
            Offered::WakeConsumer
        }
    }

    /// Takes the value out, if any.
    pub fn take(&self) -> Option<T> {
        self.lock().take()
    }

    /// Values overwritten before the consumer took them.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// Permits that bound the frames in flight in lossless (headless) runs.
#[derive(Debug)]
pub struct Credits {
    capacity: usize,
    available: Mutex<usize>,
    changed: Condvar,
    closed: AtomicBool,
}

impl Credits {
    /// `in_flight` permits (at least one).
    pub fn new(in_flight: usize) -> Arc<Self> {
        Arc::new(Self {
            capacity: in_flight.max(1),
            available: Mutex::new(in_flight.max(1)),
            changed: Condvar::new(),
            closed: AtomicBool::new(false),
        })
    }

    /// Blocks until a permit is free; `false` when the credits were closed (shutdown)
    /// or `timeout` passed.
    pub fn acquire(&self, timeout: Duration) -> bool {
        let mut n = self.available.lock().unwrap_or_else(|p| p.into_inner());
        let deadline = std::time::Instant::now() + timeout;
        while *n == 0 {
            if self.closed.load(Ordering::Acquire) {
                return false;
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return false;
            }
            n = self
                .changed
                .wait_timeout(n, left.min(Duration::from_millis(50)))
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
        *n -= 1;
        true
    }

    /// Gives a permit back.
    pub fn release(&self) {
        let mut n = self.available.lock().unwrap_or_else(|p| p.into_inner());
        *n += 1;
        self.changed.notify_all();
    }

    /// Whether every permit is back (nothing in flight).
    pub fn all_returned(&self) -> bool {
        *self.available.lock().unwrap_or_else(|p| p.into_inner()) >= self.capacity
    }

    /// Wakes every waiter for good (shutdown).
    pub fn close(&self) {
        self.closed.store(true, Ordering::Release);
        self.changed.notify_all();
    }
}

/// Gives a permit back to the cameras when the last piece of data derived from a
/// frame is dropped (processed to the end, or discarded on the way).
pub struct CreditToken {
    credits: Arc<Credits>,
}

impl CreditToken {
    /// Holds one permit of `credits`, given back when dropped.
    pub fn new(credits: Arc<Credits>) -> Self {
        Self { credits }
    }
}

impl Drop for CreditToken {
    fn drop(&mut self) {
        self.credits.release();
    }
}

/// Data on its way through the pipeline, with when its frame entered the pipeline and
/// the credit it holds (lossless runs only).
pub struct Tagged<T> {
    /// The data.
    pub value: T,
    /// When the camera delivered the frame this was derived from.
    pub born: Instant,
    credits: Vec<Arc<CreditToken>>,
}

impl<T> Tagged<T> {
    /// Data born at `born`, holding `credit` (lossless runs) until its last piece is dropped.
    pub fn new(value: T, born: Instant, credit: Option<CreditToken>) -> Self {
        Self {
            value,
            born,
            credits: credit.map(Arc::new).into_iter().collect(),
        }
    }

    /// The same provenance, another value.
    pub fn map<U>(self, f: impl FnOnce(T) -> U) -> Tagged<U> {
        Tagged {
            value: f(self.value),
            born: self.born,
            credits: self.credits,
        }
    }

    /// Shares provenance with another item (e.g. the right frame of a stereo pair):
    /// the earliest birth counts and both credits travel on.
    pub fn join<U, V>(self, other: Tagged<U>, f: impl FnOnce(T, U) -> V) -> Tagged<V> {
        let mut credits = self.credits;
        credits.extend(other.credits);
        Tagged {
            value: f(self.value, other.value),
            born: self.born.min(other.born),
            credits,
        }
    }

    /// Lets go of the credits this piece holds (the frame may be held a long time
    /// while its source must deliver on); the provenance stays.
    pub fn release_credits(&mut self) {
        self.credits.clear();
    }

    /// A copy for a second consumer, holding the same credits.
    pub fn fork<U>(&self, value: U) -> Tagged<U> {
        Tagged {
            value,
            born: self.born,
            credits: self.credits.clone(),
        }
    }
}

impl<T, E> Tagged<Result<T, E>> {
    /// `Ok` with the same provenance, or the error (the credits are given back).
    pub fn transpose(self) -> Result<Tagged<T>, E> {
        let Tagged {
            value,
            born,
            credits,
        } = self;
        value.map(|value| Tagged {
            value,
            born,
            credits,
        })
    }
}

/// Called when an eye's stream ends (e.g. to wake the stage that acts on it).
pub type EndListener = Box<dyn Fn(CameraId) + Send + Sync>;

/// Which eyes' streams are over. A camera tells it once its source has nothing more;
/// in lossless runs it then holds its credit back, so every frame it delivered has
/// already reached the stages. It outlives every incarnation of the stages that read it.
#[derive(Default)]
pub struct StreamEnds {
    ended: [AtomicBool; 2],
    listeners: Mutex<Vec<EndListener>>,
}

impl std::fmt::Debug for StreamEnds {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StreamEnds")
            .field("left", &self.has_ended(CameraId::Left))
            .field("right", &self.has_ended(CameraId::Right))
            .finish()
    }
}

/// Where `eye` sits in a per-eye array: left first.
pub(crate) fn eye_index(eye: CameraId) -> usize {
    match eye {
        CameraId::Left => 0,
        CameraId::Right => 1,
    }
}

impl StreamEnds {
    /// `eye`'s stream is over: marks it and tells every listener.
    pub fn end(&self, eye: CameraId) {
        self.ended[eye_index(eye)].store(true, Ordering::Release);
        let listeners = self.listeners.lock().unwrap_or_else(|p| p.into_inner());
        for listener in listeners.iter() {
            listener(eye);
        }
    }

    /// Whether `eye`'s stream is over.
    pub fn has_ended(&self, eye: CameraId) -> bool {
        self.ended[eye_index(eye)].load(Ordering::Acquire)
    }

    /// Calls `listener` on every end from now on.
    pub fn on_end(&self, listener: impl Fn(CameraId) + Send + Sync + 'static) {
        self.listeners
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(Box::new(listener));
    }
}

/// An amount of memory, bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Bytes(pub u64);

impl Bytes {
    /// `mib` mebibytes.
    pub fn from_mib(mib: u64) -> Self {
        Self(mib.saturating_mul(1 << 20))
    }
}

impl std::fmt::Display for Bytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        const MIB: f64 = (1u64 << 20) as f64;
        let mib = self.0 as f64 / MIB;
        if mib >= 1024.0 {
            write!(f, "{:.1} GiB", mib / 1024.0)
        } else {
            write!(f, "{mib:.0} MiB")
        }
    }
}

/// Bytes a pixel of a frame as the stages pass it (RGB8).
pub const FRAME_BYTES_PER_PIXEL: u64 = 3;

/// Where one eye's frames sit, at most, at one time after the camera source has
/// handed them on, and how many whole frames each place holds. The stereo matcher and
/// everything after it keep no pixels.
pub const FRAMES_HELD_PER_EYE: [(&str, u64); 9] = [
    ("the segmenter's inlet slot", 1),
    ("the segmenter at work", 1),
    (
        "the objecter's inlet slot (a frame travels with its segmentation)",
        1,
    ),
    ("the objecter at work", 1),
    ("the live view the dashboard reads", 1),
    ("a dashboard picture being drawn over and encoded", 2),
    ("the face stage's inlet slot", 1),
    ("the face stage's frame waiting for the other eye", 1),
    ("the face worker at work", 1),
];

/// The face detector's grey copy of a frame (1 byte a pixel) and its image pyramid
/// (scale 0.8: 1 / (1 − 0.64) ≈ 2.8 times that), counted per eye as 2 bytes: one
/// worker looks at both eyes in turn.
const FACE_BYTES_PER_PIXEL: u64 = 2;

/// The camera source's own buffers, which depend on its kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SourceBuffers {
    /// The synthetic world's renderer: per pixel a ray (3 × f64), the table's depth
    /// (f64), ambient, direct and light terms (3 × 3 × f32), lit levels (3 × u16), the
    /// depth, owner and shadow buffers (f64, u16, f32), the frame and class map being
    /// drawn (3 + 1) and the camera's last class map (1): 93 bytes; the cloth's texture
    /// and lamp share kept to lay another cloth (`Option<(f32, f32)>`, 12) and, with a
    /// motion blur, its accumulators (3 × u16 + 3): 114; 120 with what the allocator was
    /// seen to hold at the peak (tests/frame_memory.rs).
    Synthetic,
    /// Video4Linux: the driver's memory-mapped buffers (YUYV, 2 bytes a pixel; an
    /// MJPEG buffer is sized for the same) and the frame converted to RGB.
    V4l {
        /// `cameras.v4l.buffers`.
        driver_buffers: u32,
    },
    /// A recording: the file's bytes (a PNG of noise is about the raw size), the
    /// decoded image (RGBA at worst) and its RGB conversion.
    Replay,
}

impl SourceBuffers {
    /// Bytes a pixel the source holds for one eye.
    pub fn bytes_per_pixel(self) -> u64 {
        match self {
            SourceBuffers::Synthetic => 120,
            SourceBuffers::V4l { driver_buffers } => {
                2 * u64::from(driver_buffers) + FRAME_BYTES_PER_PIXEL
            }
            SourceBuffers::Replay => FRAME_BYTES_PER_PIXEL + 4 + FRAME_BYTES_PER_PIXEL,
        }
    }
}

/// The segmenter's pixel-level refinement keeps up to one point (2 × u16) a pixel.
const REFINE_BYTES_PER_PIXEL: u64 = 4;

/// Per block of the segmenter's grid: the vote (u8) and provisional label (u32) of its
/// scratch, and each class's label (u16, hands and objects) in the three places a
/// segmentation is held (the segmenter, the objecter's slot, the objecter at work).
const SEGMENTER_BYTES_PER_BLOCK: u64 = 1 + 4 + 2 * 2 * 3;

/// The memory a running pipeline's frames take at one time, both eyes: what
/// `pipeline.memory_budget_mb` must hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameMemory {
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// The segmenter's block edge, pixels.
    pub block: u32,
    /// The camera source's kind.
    pub source: SourceBuffers,
}

impl FrameMemory {
    /// Bytes a pixel that do not depend on the block size, one eye.
    fn bytes_per_pixel(&self) -> u64 {
        let held: u64 = FRAMES_HELD_PER_EYE.iter().map(|(_, frames)| frames).sum();
        held * FRAME_BYTES_PER_PIXEL
            + self.source.bytes_per_pixel()
            + REFINE_BYTES_PER_PIXEL
            + FACE_BYTES_PER_PIXEL
    }

    /// The frames in flight, both eyes, at `width`×`height`.
    pub fn total(&self) -> Bytes {
        let pixels = u64::from(self.width) * u64::from(self.height);
        let block = u64::from(self.block.max(1));
        let blocks = (u64::from(self.width) / block) * (u64::from(self.height) / block);
        let one_eye = pixels * self.bytes_per_pixel() + blocks * SEGMENTER_BYTES_PER_BLOCK;
        Bytes(2 * one_eye)
    }

    /// The largest frame at this frame's aspect ratio whose frames in flight fit
    /// `budget`, (width, height) in pixels.
    pub fn largest_frame_like_this(&self, budget: Bytes) -> (u32, u32) {
        let block = f64::from(self.block.max(1));
        // The segmenter's grid counted as if it covered every pixel: never below the truth.
        let per_pixel =
            self.bytes_per_pixel() as f64 + SEGMENTER_BYTES_PER_BLOCK as f64 / (block * block);
        let pixels = budget.0 as f64 / (2.0 * per_pixel);
        let aspect = f64::from(self.width.max(1)) / f64::from(self.height.max(1));
        let height = (pixels / aspect).sqrt().floor();
        let width = (height * aspect).floor();
        (width as u32, height as u32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slot_keeps_latest_and_counts_drops() {
        let s = Slot::new();
        assert_eq!(s.offer(1), Offered::WakeConsumer);
        assert_eq!(s.offer(2), Offered::ReplacedStale);
        assert_eq!(s.offer(3), Offered::ReplacedStale);
        assert_eq!(s.take(), Some(3));
        assert_eq!(s.take(), None);
        assert_eq!(s.dropped(), 2);
        assert_eq!(s.offer(4), Offered::WakeConsumer);
    }

    #[test]
    fn credits_bound_in_flight() {
        let c = Credits::new(2);
        assert!(c.acquire(Duration::from_millis(1)));
        assert!(c.acquire(Duration::from_millis(1)));
        assert!(!c.acquire(Duration::from_millis(20)));
        c.release();
        assert!(c.acquire(Duration::from_millis(1)));
        let c2 = Arc::clone(&c);
        let t = std::thread::spawn(move || c2.acquire(Duration::from_secs(5)));
        std::thread::sleep(Duration::from_millis(20));
        c.close();
        assert!(!t.join().unwrap());
    }

    #[test]
    fn stream_ends_mark_the_eye_and_tell_every_listener() {
        let ends = StreamEnds::default();
        let heard = Arc::new(Mutex::new(Vec::new()));
        let log = Arc::clone(&heard);
        ends.on_end(move |eye| log.lock().expect("log").push(eye));
        assert!(!ends.has_ended(CameraId::Left));
        ends.end(CameraId::Right);
        assert!(ends.has_ended(CameraId::Right));
        assert!(!ends.has_ended(CameraId::Left));
        ends.end(CameraId::Left);
        assert!(ends.has_ended(CameraId::Left));
        assert_eq!(
            *heard.lock().expect("log"),
            [CameraId::Right, CameraId::Left]
        );
    }

    fn memory(width: u32, height: u32, source: SourceBuffers) -> FrameMemory {
        FrameMemory {
            width,
            height,
            block: 5,
            source,
        }
    }

    #[test]
    fn frame_memory_counts_every_place_a_frame_sits() {
        // 720x480, blocks of 5: 345,600 pixels and 144 × 96 = 13,824 blocks an eye.
        // Held frames 10 × 3 bytes (the face stage's three included), refinement 4 bytes,
        // the face detector's grey copies 2 bytes, the renderer 120 bytes a pixel.
        let m = memory(720, 480, SourceBuffers::Synthetic);
        assert_eq!(
            m.total(),
            Bytes(2 * (345_600 * (30 + 4 + 2 + 120) + 13_824 * 17))
        );
        // Four YUYV driver buffers and the RGB conversion: 8 + 3 bytes a pixel.
        let v4l = memory(720, 480, SourceBuffers::V4l { driver_buffers: 4 });
        assert_eq!(
            v4l.total(),
            Bytes(2 * (345_600 * (30 + 4 + 2 + 11) + 13_824 * 17))
        );
        let replay = memory(720, 480, SourceBuffers::Replay);
        assert_eq!(
            replay.total(),
            Bytes(2 * (345_600 * (30 + 4 + 2 + 10) + 13_824 * 17))
        );
    }

    #[test]
    fn the_largest_frame_fits_the_budget_and_one_more_row_does_not() {
        let budget = Bytes::from_mib(1024);
        for source in [
            SourceBuffers::Synthetic,
            SourceBuffers::V4l { driver_buffers: 4 },
            SourceBuffers::Replay,
        ] {
            let m = memory(1920, 1080, source);
            let (width, height) = m.largest_frame_like_this(budget);
            let fits = memory(width, height, source);
            assert!(fits.total() <= budget, "{source:?}: {width}x{height}");
            assert!((f64::from(width) / f64::from(height) - 16.0 / 9.0).abs() < 0.01);
            let taller = memory(width + 16, height + 9, source);
            assert!(
                taller.total() > budget,
                "{source:?}: {width}x{height} is not the largest"
            );
        }
        // The largest size allowed by the rig needs far more than a default budget.
        let huge = memory(8192, 8192, SourceBuffers::Synthetic);
        assert!(
            huge.total() > Bytes::from_mib(12 * 1024),
            "{}",
            huge.total()
        );
        assert_eq!(huge.total().to_string(), "19.6 GiB");
        assert_eq!(Bytes::from_mib(500).to_string(), "500 MiB");
    }
}
