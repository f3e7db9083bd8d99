//! `GET /v1/health`, `GET /v1/ready`, `GET /metrics`.

use crate::frame::CameraId;
use crate::pipeline::assemble::names;
use crate::pipeline::live::EyeSnapshot;
use crate::pipeline::pairing::PairingSnapshot;
use crate::server::AppState;
use crate::server::error::{ApiError, ErrorBody};
use crate::server::metrics::{install, push_gauge, push_help};
use axum::Json;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use std::sync::atomic::Ordering;
use std::time::Duration;
use utoipa::ToSchema;

/// The server is up.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Health {
    /// Always `ok`: a server that answers is alive.
    pub status: String,
    /// The ripley version.
    pub version: String,
    /// When the current session started, RFC 3339.
    pub session_start: String,
    /// Seconds since the left eye last delivered a frame (absent: never).
    pub left_frame_age_s: Option<f64>,
    /// Seconds since the right eye last delivered a frame (absent: never).
    pub right_frame_age_s: Option<f64>,
    /// Seconds since the situation model last took a stereo pair's percepts (absent:
    /// never).
    pub percept_age_s: Option<f64>,
    /// The stereo pairing: pairs made, frames dropped, tolerance, frame period, and
    /// how far apart in capture time the recent pairs' frames were.
    pub pairing: PairingSnapshot,
    /// Each eye's capture, left first: bad frames skipped, frames the driver lost,
    /// the negotiated frame interval, the V4L2 controls in force.
    pub cameras: Vec<EyeSnapshot>,
    /// The head: the pose the latest frame was interpreted with, whether it is the
    /// config's default, and the pose samples' figures (absent: no pipeline).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub head: Option<crate::head::HeadStatus>,
    /// The stereo rig ranged with: `ideal rig from [rig]`, or `calibrated: FILE, rms R
    /// px` when `rig.calibration` names a file (absent: no pipeline).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig: Option<String>,
}

/// A camera or the percepts older than this make the pipeline not ready: a frozen or
/// ended camera, or a model that refuses every pair, delivers nothing new.
pub const STALE_AFTER: Duration = Duration::from_secs(2);

/// Seconds since the newest frame of `camera`.
fn frame_age(state: &AppState, camera: CameraId) -> Option<Duration> {
    state.live().stats.since_last(&names::camera(camera))
}

/// Seconds since the situation model last took percepts.
fn percept_age(state: &AppState) -> Option<Duration> {
    state.live().stats.since_last(names::SITUATION)
}

/// A readiness check on the age of the newest item of something.
fn freshness(name: String, what: &str, age: Option<Duration>) -> ReadinessCheck {
    match age {
        None => ReadinessCheck {
            name,
            ok: false,
            detail: format!("no {what} yet"),
        },
        Some(age) => ReadinessCheck {
            name,
            ok: age <= STALE_AFTER,
            detail: format!(
                "newest {what} {:.3} s old (stale after {} s)",
                age.as_secs_f64(),
                STALE_AFTER.as_secs()
            ),
        },
    }
}

/// Whether the pipeline delivers, and each check behind the verdict.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Readiness {
    /// True when every check passes.
    pub ready: bool,
    /// The checks, each with what it found.
    pub checks: Vec<ReadinessCheck>,
}

/// One readiness check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ReadinessCheck {
    /// `camera_left`, `camera_right`, `percepts`, `models`, `stages`.
    pub name: String,
    /// Whether it passes.
    pub ok: bool,
    /// What was found.
    pub detail: String,
}

/// Liveness: answers as long as the server runs.
#[utoipa::path(get, path = "/v1/health", tag = "health",
    responses(
        (status = 200, description = "The server is up", body = Health),
        (status = 401, description = "A token is required", body = ErrorBody),
    ))]
pub async fn health(State(state): State<AppState>) -> Json<Health> {
    Json(Health {
        status: "ok".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        session_start: state
            .live()
            .session_start
            .to_rfc3339_opts(chrono::SecondsFormat::Millis, true),
        left_frame_age_s: frame_age(&state, CameraId::Left).map(|d| d.as_secs_f64()),
        right_frame_age_s: frame_age(&state, CameraId::Right).map(|d| d.as_secs_f64()),
        percept_age_s: percept_age(&state).map(|d| d.as_secs_f64()),
        pairing: state.live().capture.pairing(),
        cameras: state.live().capture.eyes(),
        head: state.live().head.as_ref().map(|feed| feed.status()),
        rig: state.live().rig_origin(),
    })
}

/// The readiness checks on the live view and the controls.
pub fn readiness(state: &AppState) -> Readiness {
    let live = state.live();
    let mut checks: Vec<ReadinessCheck> = CameraId::BOTH
        .into_iter()
        .map(|camera| {
            let mut check = freshness(
                format!("camera_{camera}"),
                "frame",
                frame_age(state, camera),
            );
            if let Some(v) = live.camera(camera) {
                check.detail = format!(
                    "{}; frame {} captured at {:.3} s",
                    check.detail, v.frame.seq, v.frame.captured_at.0
                );
            }
            check
        })
        .collect();
    checks.push(freshness(
        "percepts".into(),
        "stereo percepts taken by the situation model",
        percept_age(state),
    ));
    let models = state.models().map(|m| {
        CameraId::BOTH
            .into_iter()
            .map(|c| (c, m.classes(c)))
            .collect::<Vec<_>>()
    });
    checks.push(match models {
        None => ReadinessCheck {
            name: "models".into(),
            ok: false,
            detail: "no pipeline models are attached to this server".into(),
        },
        Some(per_camera) => {
            let missing: Vec<String> = per_camera
                .iter()
                .filter(|(_, classes)| classes.is_empty())
                .map(|(c, _)| c.to_string())
                .collect();
            ReadinessCheck {
                name: "models".into(),
                ok: missing.is_empty(),
                detail: if missing.is_empty() {
                    per_camera
                        .iter()
                        .map(|(c, classes)| format!("{c}: {}", classes.join(", ")))
                        .collect::<Vec<_>>()
                        .join("; ")
                } else {
                    format!("no colour model loaded for {}", missing.join(", "))
                },
            }
        }
    });
    let status = live.status.borrow().clone();
    checks.push(ReadinessCheck {
        name: "stages".into(),
        ok: status.failed.is_empty(),
        detail: if status.failed.is_empty() {
            format!("no stage given up on; {} restarts", status.restarts)
        } else {
            format!("given up on: {}", status.failed.join(", "))
        },
    });
    Readiness {
        ready: checks.iter().all(|c| c.ok),
        checks,
    }
}

/// Readiness: 200 while both cameras deliver fresh frames, the situation model takes
/// fresh percepts and the colour models are loaded, else 503.
#[utoipa::path(get, path = "/v1/ready", tag = "health",
    responses(
        (status = 200, description = "Ready", body = Readiness),
        (status = 503, description = "Not ready; the checks say why", body = Readiness),
        (status = 401, description = "A token is required", body = ErrorBody),
    ))]
pub async fn ready(State(state): State<AppState>) -> Response {
    let verdict = readiness(&state);
    let status = if verdict.ready {
        StatusCode::OK
    } else {
        StatusCode::SERVICE_UNAVAILABLE
    };
    (status, Json(verdict)).into_response()
}

/// Prometheus text: per-stage rates, latencies, drops; events by kind; subscribers.
#[utoipa::path(get, path = "/metrics", tag = "health",
    responses(
        (status = 200, description = "Prometheus text exposition format", body = String, content_type = "text/plain"),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 500, description = "The store could not be read", body = ErrorBody),
    ))]
pub async fn metrics(State(state): State<AppState>) -> Result<Response, ApiError> {
    let counts = state
        .query(|reader| Ok(reader.counts_by_kind(None, None)?))
        .await?;
    let mut out = install().render();
    push_help(
        &mut out,
        "ripley_stage_rate_hz",
        "Items a stage finished a second, over the last two seconds.",
    );
    let stages = state.live().stats.snapshot();
    for s in &stages {
        push_gauge(
            &mut out,
            "ripley_stage_rate_hz",
            &[("stage", &s.stage)],
            s.rate_hz,
        );
    }
    for (name, help, pick) in [
        (
            "ripley_stage_latency_p50_ms",
            "Median stage latency over the recent items, milliseconds.",
            (|s: &crate::pipeline::stats::StageSnapshot| s.latency_p50_ms) as fn(&_) -> f64,
        ),
        (
            "ripley_stage_latency_p99_ms",
            "99th-percentile stage latency over the recent items, milliseconds.",
            |s| s.latency_p99_ms,
        ),
        (
            "ripley_stage_dropped",
            "Items a stage dropped (latest wins).",
            |s| s.dropped as f64,
        ),
        ("ripley_stage_errors", "Items a stage failed on.", |s| {
            s.errors as f64
        }),
        (
            "ripley_stage_restarts",
            "Times a stage was restarted.",
            |s| s.restarts as f64,
        ),
    ] {
        push_help(&mut out, name, help);
        for s in &stages {
            push_gauge(&mut out, name, &[("stage", &s.stage)], pick(s));
        }
    }
    push_help(
        &mut out,
        "ripley_newest_frame_age_seconds",
        "Seconds since a camera last delivered a frame (absent: never).",
    );
    for camera in CameraId::BOTH {
        if let Some(age) = frame_age(&state, camera) {
            push_gauge(
                &mut out,
                "ripley_newest_frame_age_seconds",
                &[("camera", &camera.to_string())],
                age.as_secs_f64(),
            );
        }
    }
    push_help(
        &mut out,
        "ripley_newest_percept_age_seconds",
        "Seconds since the situation model last took stereo percepts (absent: never).",
    );
    if let Some(age) = percept_age(&state) {
        push_gauge(
            &mut out,
            "ripley_newest_percept_age_seconds",
            &[],
            age.as_secs_f64(),
        );
    }
    push_help(
        &mut out,
        "ripley_events_stored",
        "Events in the store, by kind.",
    );
    for kind in crate::memory::event::EventKind::ALL {
        let n = counts.get(&kind).copied().unwrap_or(0);
        push_gauge(
            &mut out,
            "ripley_events_stored",
            &[("kind", kind.as_str())],
            n as f64,
        );
    }
    push_help(
        &mut out,
        "ripley_stream_subscribers",
        "WebSocket subscribers connected now.",
    );
    push_gauge(
        &mut out,
        "ripley_stream_subscribers",
        &[],
        state.subscribers().load(Ordering::Relaxed) as f64,
    );
    Ok((
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        out,
    )
        .into_response())
}
