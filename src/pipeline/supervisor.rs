//! The pipeline's supervisor: it spawns every stage linked to itself and restarts a
//! stage that fails (an error or a panic), with exponential back-off, so the service
//! stays up. A stage that fails more than `max_restarts` times within `window` is
//! given up on (and says so in the log and in `/v1/ready`).

use super::stats::StageStats;
use ractor::{
    Actor, ActorCell, ActorId, ActorProcessingErr, ActorRef, RpcReplyPort, SpawnErr,
    SupervisionEvent,
};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, VecDeque};
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// `[supervision]` in config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RestartPolicy {
    /// Wait before the first restart, milliseconds (10 to 60000: below, a stage that
    /// fails at once restarts in a storm).
    pub initial_backoff_ms: u64,
    /// The back-off doubles up to this, milliseconds (`initial_backoff_ms` to 600000).
    pub max_backoff_ms: u64,
    /// Restarts allowed within `window_s` before the stage is given up on (1 to 10000).
    pub max_restarts: u32,
    /// The window for `max_restarts`, seconds (1 to 86400).
    pub window_s: f64,
    /// A stage that ran this long since its last start before failing (a camera
    /// delivering good frames) is restarted after `initial_backoff_ms` again, seconds
    /// (1 to 86400): an unplug an hour after the last one is not a storm.
    pub backoff_reset_s: f64,
}

/// A `[supervision]` value out of its bounds.
#[derive(Debug, thiserror::Error)]
#[error("supervision.{key} = {value}: must be {bounds}")]
pub struct RestartPolicyError {
    /// The key under `[supervision]`.
    pub key: &'static str,
    /// The value found.
    pub value: f64,
    /// The bounds, in words.
    pub bounds: &'static str,
}

impl RestartPolicy {
    /// Checks every key against the bounds in its doc comment.
    pub fn validate(&self) -> Result<(), RestartPolicyError> {
        let check = |key, value: f64, low: f64, high: f64, bounds| {
            if (low..=high).contains(&value) {
                Ok(())
            } else {
                Err(RestartPolicyError { key, value, bounds })
            }
        };
        check(
            "initial_backoff_ms",
            self.initial_backoff_ms as f64,
            10.0,
            60_000.0,
            "10 to 60000 ms",
        )?;
        check(
            "max_backoff_ms",
            self.max_backoff_ms as f64,
            self.initial_backoff_ms as f64,
            600_000.0,
            "initial_backoff_ms to 600000 ms",
        )?;
        check(
            "max_restarts",
            f64::from(self.max_restarts),
            1.0,
            10_000.0,
            "1 to 10000",
        )?;
        // NaN is outside every range.
        check("window_s", self.window_s, 1.0, 86_400.0, "1 to 86400 s")?;
        check(
            "backoff_reset_s",
            self.backoff_reset_s,
            1.0,
            86_400.0,
            "1 to 86400 s",
        )
    }

    /// The wait before restarting a stage that failed after running for `ran_for`:
    /// the first wait, or the one after `previous` doubled up to the cap; a stage that
    /// ran `backoff_reset_s` or longer starts over from the first wait.
    pub fn next_backoff(&self, previous: Option<Duration>, ran_for: Duration) -> Duration {
        let initial = Duration::from_millis(self.initial_backoff_ms);
        let max = Duration::from_millis(self.max_backoff_ms.max(self.initial_backoff_ms));
        let reset = Duration::from_secs_f64(self.backoff_reset_s.max(0.0));
        match previous {
            Some(previous) if ran_for < reset => (previous * 2).min(max),
            _ => initial,
        }
    }
}

impl Default for RestartPolicy {
    fn default() -> Self {
        Self {
            initial_backoff_ms: 100,
            max_backoff_ms: 5_000,
            max_restarts: 20,
            window_s: 60.0,
            backoff_reset_s: 30.0,
        }
    }
}

/// Spawns one incarnation of a child, linked to the given supervisor.
pub type SpawnFn = Arc<
    dyn Fn(ActorCell) -> Pin<Box<dyn Future<Output = Result<ActorCell, SpawnErr>> + Send>>
        + Send
        + Sync,
>;

/// How to (re)start one child.
#[derive(Clone)]
pub struct ChildSpec {
    /// The child's name, as in figures and logs.
    pub name: String,
    /// Spawns one incarnation.
    pub spawn: SpawnFn,
    /// The child's figures (restarts are counted here).
    pub stats: Arc<StageStats>,
    /// A child whose normal end finishes the run (a camera at the end of its stream).
    pub ends_run: bool,
}

/// Messages to the supervisor.
pub enum SupervisorMsg {
    /// Start (again) the child of this name.
    Start(String),
    /// Stop every child for good (shutdown): no more restarts.
    StopAll,
    /// No more restarts; replies with the running children, named, in drain order
    /// (the reverse of their start order), for the owner to drain one after another.
    Wind(RpcReplyPort<Vec<(String, ActorCell)>>),
}

/// What the supervisor reports to the pipeline's owner.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SupervisorStatus {
    /// Children that ended normally (cameras whose stream is over).
    pub finished: Vec<String>,
    /// Children given up on after too many restarts.
    pub failed: Vec<String>,
    /// Restarts so far, over every child.
    pub restarts: u64,
}

/// The supervisor actor: starts its children, restarts failed ones, reports status.
pub struct Supervisor {
    /// When to restart and when to give up.
    pub policy: RestartPolicy,
    /// Started in this order, and drained at shutdown in the reverse order: list a
    /// stage before the stages that feed it, so each stage's consumers are up before
    /// it produces and are drained after it.
    pub children: Vec<ChildSpec>,
    /// Where the supervisor reports finished and failed children.
    pub status: watch::Sender<SupervisorStatus>,
}

/// The supervisor's book of its children.
pub struct SupervisorState {
    running: HashMap<ActorId, (String, ActorCell)>,
    history: HashMap<String, VecDeque<Instant>>,
    backoff: HashMap<String, Duration>,
    started: HashMap<String, Instant>,
    stopping: bool,
}

impl Supervisor {
    fn spec(&self, name: &str) -> Option<&ChildSpec> {
        self.children.iter().find(|c| c.name == name)
    }

    async fn start(
        &self,
        myself: &ActorRef<SupervisorMsg>,
        name: &str,
        state: &mut SupervisorState,
    ) {
        let Some(spec) = self.spec(name) else { return };
        match (spec.spawn)(myself.get_cell()).await {
            Ok(cell) => {
                state.started.insert(name.to_string(), Instant::now());
                state
                    .running
                    .insert(cell.get_id(), (name.to_string(), cell));
            }
            Err(e) => {
                tracing::warn!(stage = name, error = %e, "stage failed to start");
                self.schedule_restart(myself, name, state);
            }
        }
    }

    fn schedule_restart(
        &self,
        myself: &ActorRef<SupervisorMsg>,
        name: &str,
        state: &mut SupervisorState,
    ) {
        let now = Instant::now();
        let window = Duration::from_secs_f64(self.policy.window_s.max(0.0));
        let history = state.history.entry(name.to_string()).or_default();
        while history
            .front()
            .is_some_and(|t| now.duration_since(*t) > window)
        {
            history.pop_front();
        }
        if history.len() as u32 >= self.policy.max_restarts {
            tracing::error!(
                stage = name,
                restarts = history.len(),
                "stage keeps failing; giving up on it"
            );
            self.status.send_modify(|s| s.failed.push(name.to_string()));
            return;
        }
        history.push_back(now);
        // A stage that failed to start ran for no time at all.
        let ran_for = state
            .started
            .remove(name)
            .map_or(Duration::ZERO, |t| now.duration_since(t));
        let backoff = self
            .policy
            .next_backoff(state.backoff.get(name).copied(), ran_for);
        state.backoff.insert(name.to_string(), backoff);
        if let Some(spec) = self.spec(name) {
            spec.stats.add_restart();
        }
        self.status.send_modify(|s| s.restarts += 1);
        let me = myself.clone();
        let name = name.to_string();
        tokio::spawn(async move {
            tokio::time::sleep(backoff).await;
            let _ = me.send_message(SupervisorMsg::Start(name));
        });
    }
}

impl Actor for Supervisor {
    type Msg = SupervisorMsg;
    type State = SupervisorState;
    type Arguments = ();

    async fn pre_start(
        &self,
        _myself: ActorRef<SupervisorMsg>,
        _: (),
    ) -> Result<SupervisorState, ActorProcessingErr> {
        Ok(SupervisorState {
            running: HashMap::new(),
            history: HashMap::new(),
            backoff: HashMap::new(),
            started: HashMap::new(),
            stopping: false,
        })
    }

    async fn post_start(
        &self,
        myself: ActorRef<SupervisorMsg>,
        state: &mut SupervisorState,
    ) -> Result<(), ActorProcessingErr> {
        for child in &self.children {
            let name = child.name.clone();
            self.start(&myself, &name, state).await;
        }
        Ok(())
    }

    async fn handle(
        &self,
        myself: ActorRef<SupervisorMsg>,
        msg: SupervisorMsg,
        state: &mut SupervisorState,
    ) -> Result<(), ActorProcessingErr> {
        match msg {
            SupervisorMsg::Start(name) if !state.stopping => {
                self.start(&myself, &name, state).await
            }
            SupervisorMsg::Start(_) => {}
            SupervisorMsg::StopAll => {
                state.stopping = true;
                myself.stop_children(Some("shutdown".into()));
            }
            SupervisorMsg::Wind(reply) => {
                state.stopping = true;
                let mut running: Vec<(usize, String, ActorCell)> = state
                    .running
                    .values()
                    .filter_map(|(name, cell)| {
                        let order = self.children.iter().position(|c| &c.name == name)?;
                        Some((order, name.clone(), cell.clone()))
                    })
                    .collect();
                running.sort_by_key(|(order, _, _)| std::cmp::Reverse(*order));
                let _ = reply.send(
                    running
                        .into_iter()
                        .map(|(_, name, cell)| (name, cell))
                        .collect(),
                );
            }
        }
        Ok(())
    }

    async fn handle_supervisor_evt(
        &self,
        myself: ActorRef<SupervisorMsg>,
        evt: SupervisionEvent,
        state: &mut SupervisorState,
    ) -> Result<(), ActorProcessingErr> {
        if state.stopping {
            return Ok(());
        }
        match evt {
            SupervisionEvent::ActorFailed(cell, err) => {
                if let Some((name, _)) = state.running.remove(&cell.get_id()) {
                    tracing::warn!(stage = %name, error = %err, "stage failed; restarting");
                    self.schedule_restart(&myself, &name, state);
                }
            }
            SupervisionEvent::ActorTerminated(cell, _, reason) => {
                if let Some((name, _)) = state.running.remove(&cell.get_id()) {
                    let ends_run = self.spec(&name).is_some_and(|s| s.ends_run);
                    tracing::info!(stage = %name, reason = ?reason, "stage ended");
                    if ends_run {
                        self.status.send_modify(|s| s.finished.push(name));
                    } else {
                        // Only cameras end by themselves; any other end is a fault.
                        self.schedule_restart(&myself, &name, state);
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_back_off_doubles_to_its_cap_and_starts_over_after_a_long_run() {
        let policy = RestartPolicy {
            initial_backoff_ms: 100,
            max_backoff_ms: 500,
            backoff_reset_s: 10.0,
            ..RestartPolicy::default()
        };
        let short = Duration::from_secs(1);
        let mut waits = Vec::new();
        let mut previous = None;
        for _ in 0..5 {
            let wait = policy.next_backoff(previous, short);
            waits.push(wait.as_millis());
            previous = Some(wait);
        }
        assert_eq!(waits, [100, 200, 400, 500, 500]);
        assert_eq!(
            policy.next_backoff(previous, Duration::from_secs(10)),
            Duration::from_millis(100)
        );
        assert_eq!(
            policy.next_backoff(previous, Duration::from_millis(9_999)),
            Duration::from_millis(500)
        );
    }

    #[test]
    fn the_reset_period_is_bounded() {
        let policy = RestartPolicy {
            backoff_reset_s: 0.5,
            ..RestartPolicy::default()
        };
        let error = policy.validate().unwrap_err().to_string();
        assert_eq!(
            error,
            "supervision.backoff_reset_s = 0.5: must be 1 to 86400 s"
        );
    }
}
