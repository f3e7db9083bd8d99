//! Per-stage figures: rate, latency, drops, restarts. Every stage owns one
//! [`StageStats`]; the pipeline's [`StatsRegistry`] lists them for `/metrics`,
//! `/v1/ready`, the dashboard and the benches.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Latency samples kept for percentiles (the most recent ones).
const LATENCY_WINDOW: usize = 2048;
/// The rate is measured over this trailing window.
const RATE_WINDOW: Duration = Duration::from_secs(2);

/// Figures of one stage.
#[derive(Debug)]
pub struct StageStats {
    /// The stage's name, as in logs and `/v1/stats`.
    pub name: String,
    processed: AtomicU64,
    dropped: AtomicU64,
    errors: AtomicU64,
    restarts: AtomicU64,
    inner: Mutex<Window>,
}

#[derive(Debug, Default)]
struct Window {
    latencies_us: VecDeque<u64>,
    done_at: VecDeque<Instant>,
}

/// A point-in-time copy of a stage's figures.
#[derive(Clone, Debug, serde::Serialize)]
pub struct StageSnapshot {
    /// The stage's name.
    pub stage: String,
    /// Items processed.
    pub processed: u64,
    /// Items dropped (latest wins) before the stage took them.
    pub dropped: u64,
    /// Failures (errors and panics).
    pub errors: u64,
    /// Restarts by the supervisor.
    pub restarts: u64,
    /// Items a second over the last two seconds.
    pub rate_hz: f64,
    /// Median latency over the last `LATENCY_WINDOW` items, milliseconds.
    pub latency_p50_ms: f64,
    /// 99th percentile latency over the last `LATENCY_WINDOW` items, milliseconds.
    pub latency_p99_ms: f64,
}

impl StageStats {
    /// Figures for the stage `name`, all zero.
    pub fn new(name: impl Into<String>) -> Arc<Self> {
        Arc::new(Self {
            name: name.into(),
            processed: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            errors: AtomicU64::new(0),
            restarts: AtomicU64::new(0),
            inner: Mutex::new(Window::default()),
        })
    }

    /// One item done, `latency` after it entered the stage.
    pub fn record(&self, latency: Duration) {
        self.processed.fetch_add(1, Ordering::Relaxed);
        let us = latency.as_micros().min(u64::MAX as u128) as u64;
        let now = Instant::now();
        let mut w = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        if w.latencies_us.len() == LATENCY_WINDOW {
            w.latencies_us.pop_front();
        }
        w.latencies_us.push_back(us);
        w.done_at.push_back(now);
        while w
            .done_at
            .front()
            .is_some_and(|t| now.duration_since(*t) > RATE_WINDOW)
        {
            w.done_at.pop_front();
        }
        drop(w);
        metrics::counter!("ripley_stage_processed_total", "stage" => self.name.clone())
            .increment(1);
        metrics::histogram!("ripley_stage_latency_seconds", "stage" => self.name.clone())
            .record(latency.as_secs_f64());
    }

    /// Counts `n` dropped items.
    pub fn add_dropped(&self, n: u64) {
        if n > 0 {
            self.dropped.fetch_add(n, Ordering::Relaxed);
            metrics::counter!("ripley_stage_dropped_total", "stage" => self.name.clone())
                .increment(n);
        }
    }

    /// Counts a failure.
    pub fn add_error(&self) {
        self.errors.fetch_add(1, Ordering::Relaxed);
        metrics::counter!("ripley_stage_errors_total", "stage" => self.name.clone()).increment(1);
    }

    /// Counts a restart.
    pub fn add_restart(&self) {
        self.restarts.fetch_add(1, Ordering::Relaxed);
        metrics::counter!("ripley_stage_restarts_total", "stage" => self.name.clone()).increment(1);
    }

    /// Items processed so far.
    pub fn processed(&self) -> u64 {
        self.processed.load(Ordering::Relaxed)
    }

    /// Restarts so far.
    pub fn restarts(&self) -> u64 {
        self.restarts.load(Ordering::Relaxed)
    }

    /// How long ago the stage last finished an item (`None`: never).
    pub fn since_last(&self) -> Option<Duration> {
        let w = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        // `record` pushes before it trims, so the back is always the latest item.
        w.done_at.back().map(Instant::elapsed)
    }

    /// The figures now.
    pub fn snapshot(&self) -> StageSnapshot {
        let w = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        let mut lat: Vec<u64> = w.latencies_us.iter().copied().collect();
        lat.sort_unstable();
        let pct = |q: f64| -> f64 {
            if lat.is_empty() {
                return 0.0;
            }
            let i = ((lat.len() as f64 - 1.0) * q).round() as usize;
            lat[i.min(lat.len() - 1)] as f64 / 1000.0
        };
        let now = Instant::now();
        let recent = w
            .done_at
            .iter()
            .filter(|t| now.duration_since(**t) <= RATE_WINDOW)
            .count();
        StageSnapshot {
            stage: self.name.clone(),
            processed: self.processed(),
            dropped: self.dropped.load(Ordering::Relaxed),
            errors: self.errors.load(Ordering::Relaxed),
            restarts: self.restarts(),
            rate_hz: recent as f64 / RATE_WINDOW.as_secs_f64(),
            latency_p50_ms: pct(0.5),
            latency_p99_ms: pct(0.99),
        }
    }
}

/// All stages of one pipeline.
#[derive(Debug, Default, Clone)]
pub struct StatsRegistry {
    stages: Arc<Mutex<Vec<Arc<StageStats>>>>,
}

impl StatsRegistry {
    /// The stats of stage `name`, created on first use (a restarted stage keeps its figures).
    pub fn stage(&self, name: &str) -> Arc<StageStats> {
        let mut v = self.stages.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(s) = v.iter().find(|s| s.name == name) {
            return Arc::clone(s);
        }
        let s = StageStats::new(name);
        v.push(Arc::clone(&s));
        s
    }

    /// How long ago stage `name` last finished an item; `None` when it never did or
    /// does not exist.
    pub fn since_last(&self, name: &str) -> Option<Duration> {
        let v = self.stages.lock().unwrap_or_else(|p| p.into_inner());
        v.iter().find(|s| s.name == name)?.since_last()
    }

    /// Every stage's figures now, in the order the stages were registered.
    pub fn snapshot(&self) -> Vec<StageSnapshot> {
        let v = self.stages.lock().unwrap_or_else(|p| p.into_inner());
        v.iter().map(|s| s.snapshot()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_counts() {
        let s = StageStats::new("t");
        for ms in 1..=100 {
            s.record(Duration::from_millis(ms));
        }
        s.add_dropped(3);
        let snap = s.snapshot();
        assert_eq!(snap.processed, 100);
        assert_eq!(snap.dropped, 3);
        assert!((snap.latency_p50_ms - 50.0).abs() <= 1.0);
        assert!((snap.latency_p99_ms - 99.0).abs() <= 1.0);
        assert!(snap.rate_hz > 0.0);
        let reg = StatsRegistry::default();
        let a = reg.stage("a");
        a.record(Duration::ZERO);
        assert_eq!(reg.stage("a").processed(), 1);
    }
}
