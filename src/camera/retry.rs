//! Reconnection with capped exponential back-off, for any source.
//!
//! A camera that is missing at start or unplugged mid-run must never take the service
//! down: [`Retrying`] reopens its source through a factory closure, waiting longer after
//! each failed attempt (capped), and counts reconnects. It is not tied to V4L, so it is
//! tested here with a fake flaky source.

use super::{CameraError, CameraSource, ErrorAction};
use crate::frame::{CameraId, Frame};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// How [`Retrying`] waits between attempts to (re)open a source.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RetryPolicy {
    /// Wait after the first failed attempt, milliseconds.
    pub initial_ms: u64,
    /// The longest wait between two attempts, milliseconds (the back-off's cap).
    pub max_ms: u64,
    /// Each further failure multiplies the wait by this (≥ 1).
    pub multiplier: f64,
    /// Give up (return the last error) after this many failed attempts in a row;
    /// absent: never give up.
    pub give_up_after: Option<u32>,
}

impl Default for RetryPolicy {
    /// 0.2 s, doubling, capped at 5 s, for ever: a camera unplugged over the weekend
    /// is back when it is plugged in again (`/v1/ready` says it is away meanwhile).
    fn default() -> Self {
        Self {
            initial_ms: 200,
            max_ms: 5_000,
            multiplier: 2.0,
            give_up_after: None,
        }
    }
}

impl RetryPolicy {
    /// The wait after `failures` failed attempts in a row (1 = the first failure).
    pub fn delay(&self, failures: u32) -> Duration {
        let exponent = failures.saturating_sub(1);
        let grown = self.initial_ms as f64 * self.multiplier.max(1.0).powf(f64::from(exponent));
        // `min` before the cast: a huge exponent gives infinity, which the cap absorbs.
        Duration::from_millis(grown.min(self.max_ms as f64) as u64)
    }
}

/// What a [`Retrying`] source went through.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RetryStats {
    /// Successful opens after the first one.
    pub reconnects: u64,
    /// Failed attempts to open or read, in all.
    pub failures: u64,
}

/// Sleeps between attempts; a test passes one that records instead of sleeping.
pub type Sleeper = Box<dyn FnMut(Duration) + Send>;

/// A source that reopens itself through `open` when it is unavailable or disconnects.
///
/// Frames keep one sequence numbering across reconnects (the inner source restarts at
/// 0). A bad frame passes through untouched (the next frame may be fine, the device
/// is still there); an unsupported configuration is returned at once (no retry helps).
pub struct Retrying<S, F> {
    open: F,
    current: Option<S>,
    camera: CameraId,
    description: String,
    policy: RetryPolicy,
    sleeper: Sleeper,
    failures_in_a_row: u32,
    opened_before: bool,
    next_seq: u64,
    stats: RetryStats,
}

impl<S, F> Retrying<S, F>
where
    S: CameraSource,
    F: FnMut() -> Result<S, CameraError> + Send,
{
    /// A source for `camera` that opens through `open` on its first frame and again
    /// after every transient failure. `description` names it until it is open.
    pub fn new(
        camera: CameraId,
        description: impl Into<String>,
        policy: RetryPolicy,
        open: F,
    ) -> Self {
        Self {
            open,
            current: None,
            camera,
            description: description.into(),
            policy,
            sleeper: Box::new(std::thread::sleep),
            failures_in_a_row: 0,
            opened_before: false,
            next_seq: 0,
            stats: RetryStats::default(),
        }
    }

    /// Replaces the sleep between attempts (tests record the waits instead).
    pub fn with_sleeper(mut self, sleeper: Sleeper) -> Self {
        self.sleeper = sleeper;
        self
    }

    /// Reconnects and failures so far.
    pub fn stats(&self) -> RetryStats {
        self.stats
    }

    /// Counts a failure; returns the error when the policy gives up, else waits.
    fn fail(&mut self, error: CameraError) -> Result<(), CameraError> {
        self.failures_in_a_row = self.failures_in_a_row.saturating_add(1);
        self.stats.failures += 1;
        if let Some(limit) = self
            .policy
            .give_up_after
            .filter(|&l| self.failures_in_a_row >= l)
        {
            tracing::error!(camera = %self.camera, failures = limit, %error, "camera: giving up");
            return Err(error);
        }
        let wait = self.policy.delay(self.failures_in_a_row);
        tracing::warn!(camera = %self.camera, %error, wait_ms = wait.as_millis() as u64, "camera: retrying");
        metrics::counter!("camera_failures_total", "camera" => self.camera.as_str()).increment(1);
        (self.sleeper)(wait);
        Ok(())
    }
}

impl<S, F> CameraSource for Retrying<S, F>
where
    S: CameraSource,
    F: FnMut() -> Result<S, CameraError> + Send,
{
    fn camera(&self) -> CameraId {
        self.camera
    }

    fn describe(&self) -> String {
        match &self.current {
            Some(source) => source.describe(),
            None => self.description.clone(),
        }
    }

    fn status(&self) -> super::SourceStatus {
        self.current
            .as_ref()
            .map(CameraSource::status)
            .unwrap_or_default()
    }

    fn next_frame(&mut self) -> Result<Option<Frame>, CameraError> {
        loop {
            let source = match self.current.as_mut() {
                Some(source) => source,
                None => match (self.open)() {
                    Ok(source) => {
                        if self.opened_before {
                            self.stats.reconnects += 1;
                            metrics::counter!("camera_reconnects_total", "camera" => self.camera.as_str())
                                .increment(1);
                            tracing::info!(camera = %self.camera, reconnects = self.stats.reconnects, "camera: reconnected");
                        }
                        self.opened_before = true;
                        self.current.insert(source)
                    }
                    Err(e) if !e.is_transient() => return Err(e),
                    Err(e) => {
                        self.fail(e)?;
                        continue;
                    }
                },
            };
            match source.next_frame() {
                Ok(Some(mut frame)) => {
                    self.failures_in_a_row = 0;
                    frame.seq = self.next_seq;
                    self.next_seq += 1;
                    return Ok(Some(frame));
                }
                Ok(None) => return Ok(None),
                Err(e) if e.action() != ErrorAction::Reopen => return Err(e),
                Err(e) => {
                    // Drop the dead source before waiting: it may hold the device open.
                    self.current = None;
                    self.fail(e)?;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::SessionTime;
    use std::collections::VecDeque;
    use std::sync::{Arc, Mutex};

    /// A scripted source: each step is a frame or an error; after the script, it ends.
    struct Flaky {
        steps: VecDeque<Result<(), CameraError>>,
        seq: u64,
    }

    impl CameraSource for Flaky {
        fn camera(&self) -> CameraId {
            CameraId::Left
        }
        fn describe(&self) -> String {
            "flaky".into()
        }
        fn next_frame(&mut self) -> Result<Option<Frame>, CameraError> {
            match self.steps.pop_front() {
                None => Ok(None),
                Some(Err(e)) => Err(e),
                Some(Ok(())) => {
                    let frame = Frame::new(
                        CameraId::Left,
                        self.seq,
                        SessionTime(0.0),
                        1,
                        1,
                        vec![0u8; 3],
                    )
                    .map_err(|e| CameraError::BadFrame {
                        camera: CameraId::Left,
                        fault: e.into(),
                    })?;
                    self.seq += 1;
                    Ok(Some(frame))
                }
            }
        }
    }

    fn unplugged() -> CameraError {
        CameraError::Disconnected {
            camera: CameraId::Left,
            source_name: "/dev/video0".into(),
            reason: "No such device (os error 19)".into(),
        }
    }

    fn missing() -> CameraError {
        CameraError::Unavailable {
            camera: CameraId::Left,
            source_name: "/dev/video0".into(),
            reason: "No such file or directory (os error 2)".into(),
        }
    }

    /// A factory that plays `opens` in order: `Err` fails the open, `Ok(steps)` gives a
    /// source running those steps.
    type Opens = VecDeque<Result<Vec<Result<(), CameraError>>, CameraError>>;

    type Waits = Arc<Mutex<Vec<Duration>>>;

    fn retrying(
        opens: Opens,
        policy: RetryPolicy,
    ) -> (
        Retrying<Flaky, impl FnMut() -> Result<Flaky, CameraError> + Send>,
        Waits,
    ) {
        let opens = Mutex::new(opens);
        let waits = Arc::new(Mutex::new(Vec::new()));
        let recorded = Arc::clone(&waits);
        let source = Retrying::new(CameraId::Left, "/dev/video0", policy, move || {
            match opens.lock().map_err(|_| missing())?.pop_front() {
                Some(Ok(steps)) => Ok(Flaky {
                    steps: steps.into(),
                    seq: 0,
                }),
                Some(Err(e)) => Err(e),
                None => Err(missing()),
            }
        })
        .with_sleeper(Box::new(move |d| recorded.lock().unwrap().push(d)));
        (source, waits)
    }

    #[test]
    fn an_absent_give_up_after_retries_for_ever() {
        let policy: RetryPolicy = toml::from_str("initial_ms = 1\nmax_ms = 1").unwrap();
        assert_eq!(policy.give_up_after, None);
        assert_eq!(RetryPolicy::default().give_up_after, None);
        // 500 failed openings in a row, and the source is still trying.
        let mut opens: Opens = (0..500).map(|_| Err(missing())).collect();
        opens.push_back(Ok(vec![Ok(())]));
        let (mut source, waits) = retrying(opens, policy);
        assert_eq!(source.next_frame().unwrap().map(|f| f.seq), Some(0));
        assert_eq!(waits.lock().unwrap().len(), 500);
        assert_eq!(source.stats().failures, 500);
    }

    #[test]
    fn delay_grows_exponentially_and_is_capped() {
        let policy = RetryPolicy {
            initial_ms: 100,
            max_ms: 1000,
            multiplier: 2.0,
            give_up_after: None,
        };
        let waits: Vec<u64> = (1..=6)
            .map(|n| policy.delay(n).as_millis() as u64)
            .collect();
        assert_eq!(waits, [100, 200, 400, 800, 1000, 1000]);
        assert_eq!(policy.delay(u32::MAX), Duration::from_millis(1000));
    }

    #[test]
    fn reopens_after_unplug_and_missing_device_keeping_sequence() {
        let policy = RetryPolicy {
            initial_ms: 10,
            max_ms: 25,
            multiplier: 2.0,
            give_up_after: Some(5),
        };
        let opens: Opens = VecDeque::from([
            Ok(vec![Ok(()), Ok(()), Err(unplugged())]),
            Err(missing()),
            Err(missing()),
            Ok(vec![Ok(())]),
        ]);
        let (mut source, waits) = retrying(opens, policy);
        let mut seqs = Vec::new();
        while let Some(frame) = source.next_frame().unwrap() {
            seqs.push(frame.seq);
        }
        assert_eq!(seqs, [0, 1, 2]);
        assert_eq!(
            *waits.lock().unwrap(),
            [10, 20, 25].map(Duration::from_millis)
        );
        assert_eq!(
            source.stats(),
            RetryStats {
                reconnects: 1,
                failures: 3
            }
        );
    }

    #[test]
    fn gives_up_after_the_limit_with_the_last_error() {
        let policy = RetryPolicy {
            initial_ms: 1,
            max_ms: 1,
            multiplier: 2.0,
            give_up_after: Some(3),
        };
        let (mut source, waits) = retrying(VecDeque::new(), policy);
        let error = source.next_frame().unwrap_err();
        assert!(matches!(error, CameraError::Unavailable { .. }), "{error}");
        assert_eq!(waits.lock().unwrap().len(), 2);
        assert_eq!(source.stats().failures, 3);
    }

    #[test]
    fn unsupported_and_bad_frames_are_not_retried() {
        let unsupported = CameraError::Unsupported {
            camera: CameraId::Left,
            reason: "no YUYV".into(),
        };
        let (mut source, waits) =
            retrying(VecDeque::from([Err(unsupported)]), RetryPolicy::default());
        assert!(matches!(
            source.next_frame(),
            Err(CameraError::Unsupported { .. })
        ));
        assert!(waits.lock().unwrap().is_empty());

        let bad = CameraError::BadFrame {
            camera: CameraId::Left,
            fault: crate::camera::FrameFault::DriverFlagged,
        };
        let (mut source, waits) = retrying(
            VecDeque::from([Ok(vec![Err(bad), Ok(())])]),
            RetryPolicy::default(),
        );
        assert!(matches!(
            source.next_frame(),
            Err(CameraError::BadFrame { .. })
        ));
        assert_eq!(source.next_frame().unwrap().map(|f| f.seq), Some(0));
        assert!(waits.lock().unwrap().is_empty());
        assert_eq!(source.stats(), RetryStats::default());
    }
}
