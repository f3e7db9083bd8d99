//! Work beside the hot path on a thread of its own: the face detector and the hull's
//! carving cost tens of milliseconds a call, and the hot path's stages run on the tokio
//! workers (one per core). Run there, a carving held a worker — on two cores, half the
//! pipeline — for its whole length; on a thread of its own it still competes for the
//! cores, so the thread also lowers its scheduling priority: when a hot-path stage
//! wakes, the kernel gives it the core (docs/BENCHMARKS.md, "Pipeline"). A live run's
//! worker is put in Linux's idle class (`SCHED_IDLE`): a waking hot-path thread takes
//! its core at once, where ten nice levels still left it waiting for the worker's
//! slice (capture → event p99 1.4–1.5× with both workers busy). A lossless run's
//! worker stays in the normal class, 10 nice levels down: the run waits for it, and in
//! the idle class a busy machine (a test suite) could starve it for seconds.
//!
//! The intake (a stage's actor) hands jobs over a rendezvous channel: a live run skips
//! a job that finds the worker busy (the next one is as good, and fresher); a lossless
//! run waits, and a job's `Tagged` credits return only when the worker drops it, so
//! headless runs see the same results in the same frames every time.

use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};

/// How much lower than the hot path the worker threads run (Linux nice levels: weight
/// about 1/10 of a nice-0 thread's when both want the core).
pub const OFF_PATH_NICE: i32 = 10;

/// What became of a job handed to the worker.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Handed {
    /// The worker took it.
    Taken,
    /// The worker was busy: skipped (live runs only).
    Skipped,
}

/// The worker thread has stopped (it panicked or gave up): the stage should fail, so
/// the supervisor restarts it with a new worker.
#[derive(Debug, thiserror::Error)]
#[error("the {0} worker thread stopped")]
pub struct WorkerStopped(pub String);

/// The intake's end of an off-path worker thread.
pub struct OffPathWorker<T> {
    name: String,
    to_worker: SyncSender<T>,
    lossless: bool,
}

impl<T: Send + 'static> OffPathWorker<T> {
    /// Starts thread `name` running `run` over the jobs it is handed, at
    /// [`OFF_PATH_NICE`]; `run` should return when the receiver says the intake is gone.
    /// A `lossless` intake waits for a busy worker instead of skipping the job.
    pub fn spawn(
        name: &str,
        lossless: bool,
        run: impl FnOnce(Receiver<T>) + Send + 'static,
    ) -> std::io::Result<Self> {
        // One job in hand, none queued: a job that finds the worker busy is skipped
        // (live), never left waiting with stale pixels.
        let (to_worker, jobs) = sync_channel::<T>(0);
        let thread = name.to_string();
        std::thread::Builder::new()
            .name(thread.clone())
            .spawn(move || {
                lower_this_threads_priority(&thread, lossless);
                run(jobs);
            })?;
        Ok(Self {
            name: name.to_string(),
            to_worker,
            lossless,
        })
    }

    /// Hands `job` to the worker: waits for it in lossless runs, skips it when the worker
    /// is busy in live runs.
    pub fn hand(&self, job: T) -> Result<Handed, WorkerStopped> {
        let stopped = || WorkerStopped(self.name.clone());
        if self.lossless {
            return self
                .to_worker
                .send(job)
                .map(|()| Handed::Taken)
                .map_err(|_| stopped());
        }
        match self.to_worker.try_send(job) {
            Ok(()) => Ok(Handed::Taken),
            Err(TrySendError::Full(_)) => Ok(Handed::Skipped),
            Err(TrySendError::Disconnected(_)) => Err(stopped()),
        }
    }
}

/// Lowers the calling thread's scheduling priority: into the idle class for a live
/// worker, else by [`OFF_PATH_NICE`] nice levels (Linux applies both to the calling
/// thread alone; a process already niced keeps the difference). Lowering is always
/// allowed; a failure is logged and the work goes on at the priority it had.
fn lower_this_threads_priority(thread: &str, lossless: bool) {
    #[cfg(target_os = "linux")]
    {
        if !lossless {
            let param = libc::sched_param { sched_priority: 0 };
            // SAFETY: a plain system call on the calling thread (id 0); `param` outlives it.
            if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } == 0 {
                return;
            }
            tracing::warn!(
                thread,
                error = %std::io::Error::last_os_error(),
                "cannot put the thread in the idle class; lowering its nice level instead"
            );
        }
        let lowered = (this_threads_nice() + OFF_PATH_NICE).min(MAX_NICE);
        // SAFETY: plain system calls on the calling thread's own id; no memory is shared.
        let status = unsafe {
            let tid = libc::gettid();
            libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, lowered)
        };
        if status != 0 {
            tracing::warn!(
                thread,
                error = %std::io::Error::last_os_error(),
                "cannot lower the thread's priority; it competes with the hot path"
            );
        }
    }
    #[cfg(not(target_os = "linux"))]
    tracing::debug!(
        thread,
        lossless,
        "thread priorities are left alone on this platform"
    );
}

/// The lowest priority there is (the highest nice level).
#[cfg(target_os = "linux")]
const MAX_NICE: i32 = 19;

/// The calling thread's nice level (Linux). `getpriority` can return -1 as a level,
/// and fails only for a bad `which` or id, never for the caller's own thread.
#[cfg(target_os = "linux")]
fn this_threads_nice() -> i32 {
    // SAFETY: a plain system call on the calling thread's own id.
    unsafe {
        let tid = libc::gettid();
        libc::getpriority(libc::PRIO_PROCESS, tid as libc::id_t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc::channel;

    #[test]
    fn a_live_intake_skips_while_the_worker_is_busy_and_a_lossless_one_waits() {
        let (done_tx, done) = channel::<u32>();
        let (release_tx, release) = channel::<()>();
        let worker = OffPathWorker::spawn("test-live", false, move |jobs: Receiver<u32>| {
            while let Ok(job) = jobs.recv() {
                let _ = release.recv();
                let _ = done_tx.send(job);
            }
        })
        .expect("thread");
        // Until the worker waits in `recv`, a live hand-off is skipped: retry till taken.
        while worker.hand(1).expect("running") == Handed::Skipped {
            std::thread::yield_now();
        }
        // The worker now holds job 1 (waiting for release): job 2 is skipped.
        assert_eq!(worker.hand(2).expect("running"), Handed::Skipped);
        release_tx.send(()).expect("worker");
        assert_eq!(done.recv().expect("job 1"), 1);

        let (done_tx, done) = channel::<u32>();
        let lossless = OffPathWorker::spawn("test-lossless", true, move |jobs: Receiver<u32>| {
            while let Ok(job) = jobs.recv() {
                std::thread::sleep(std::time::Duration::from_millis(5));
                let _ = done_tx.send(job);
            }
        })
        .expect("thread");
        for job in 0..5 {
            assert_eq!(lossless.hand(job).expect("running"), Handed::Taken);
        }
        drop(lossless);
        assert_eq!(done.iter().collect::<Vec<_>>(), vec![0, 1, 2, 3, 4]);
    }

    #[test]
    fn a_stopped_worker_is_an_error() {
        let worker =
            OffPathWorker::spawn("test-stops", true, |_jobs: Receiver<u32>| {}).expect("thread");
        // The worker returned at once and dropped its receiver.
        let mut outcome = worker.hand(1);
        for _ in 0..100 {
            if outcome.is_err() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
            outcome = worker.hand(1);
        }
        let error = outcome.expect_err("stopped");
        assert!(error.to_string().contains("test-stops"), "{error}");
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn the_worker_runs_at_the_lower_priority() {
        let (tx, rx) = channel();
        let before = this_threads_nice();
        let worker = OffPathWorker::spawn("test-nice", true, move |jobs: Receiver<()>| {
            let _ = tx.send(this_threads_nice());
            while jobs.recv().is_ok() {}
        })
        .expect("thread");
        let nice = rx.recv().expect("the worker reports");
        // Nice levels stop at 19: a test run already niced near it is lowered as far as
        // it goes.
        assert_eq!(nice, (before + OFF_PATH_NICE).min(MAX_NICE));
        assert_eq!(
            this_threads_nice(),
            before,
            "the caller's own priority is untouched"
        );
        drop(worker);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_live_worker_runs_in_the_idle_class() {
        // SAFETY: a plain system call on the calling thread.
        let policy = || unsafe { libc::sched_getscheduler(0) };
        let (tx, rx) = channel();
        let worker = OffPathWorker::spawn("test-idle", false, move |jobs: Receiver<()>| {
            let _ = tx.send(policy());
            while jobs.recv().is_ok() {}
        })
        .expect("thread");
        assert_eq!(rx.recv().expect("the worker reports"), libc::SCHED_IDLE);
        assert_ne!(
            policy(),
            libc::SCHED_IDLE,
            "the caller's own class is untouched"
        );
        drop(worker);
    }
}
