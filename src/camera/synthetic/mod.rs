//! The synthetic stereo world: a scripted table-top scene ([`scenario`]) drawn by a
//! ray-casting renderer ([`render`]) through the rig's two pinhole cameras, with a
//! pointing hand ([`hand`]) and per-frame ground truth (class masks, 3-D positions,
//! and the events the scene's geometry implies, [`truth`]).
//!
//! [`SyntheticCamera`] is one eye of it behind [`CameraSource`]; [`SyntheticWorld`]
//! renders both eyes and the truth together (the `render` command, evaluation).

pub mod generator;
pub mod hand;
pub mod lens_rig;
pub mod portrait;
pub mod render;
pub mod scenario;
pub mod truth;

pub use render::{
    CLASS_FIRST_OBJECT, CLASS_HAND, CLASS_TABLE, EyeRenderer, RenderedView, object_class,
};
pub use scenario::{Scenario, ScenarioError, SceneState};

use crate::camera::{CameraError, CameraSource};
use crate::frame::{CameraId, Frame, SessionTime};
use crate::geometry::Rig;
use crate::head::{HeadFeed, HeadSample};
use crate::units::Seconds;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// `[cameras.synthetic]`: the synthetic world the cameras see — the scenario it plays,
/// and how its cameras look (sensor and light; the geometry is the rig's, `[rig]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SyntheticConfig {
    /// The scenario file the world plays (relative to the config file's folder); unset:
    /// the demo scenario shipped with ripley (README, "Configuration").
    pub scenario: Option<PathBuf>,
    /// Start over when the scenario ends (a demo that runs forever).
    pub looping: bool,
    /// Standard deviation of the per-pixel sensor noise, in 8-bit levels (0 = none).
    pub noise_sigma: f64,
    /// Per-channel (R, G, B) gain of the left camera: its colour tuning.
    pub left_gain: [f64; 3],
    /// Per-channel (R, G, B) gain of the right camera; the seed's right camera was
    /// redder than the left, hence the default.
    pub right_gain: [f64; 3],
    /// Whether the hand and objects cast soft shadows.
    pub shadows: bool,
    /// Direction towards the lamp, table frame (normalised on use): above the table,
    /// a little towards the robot and to its left.
    pub light_direction: [f64; 3],
    /// Share of light that comes from everywhere (0..1) rather than from the lamp.
    pub ambient: f64,
    /// How much later than the left eye the right eye captures, milliseconds (0 to
    /// 1000): two free-running webcams are out of phase by anything up to a period.
    pub right_delay_ms: f64,
    /// The right eye's frame rate, frames a second (above 0, at most 240); unset: the
    /// scenario's rate, as the left eye's. Two webcams at one nominal rate differ a little.
    pub right_fps: Option<f64>,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        Self {
            scenario: None,
            looping: true,
            noise_sigma: 3.0,
            left_gain: [1.0, 1.0, 1.0],
            right_gain: [1.12, 0.98, 0.90],
            shadows: true,
            light_direction: [-0.3, -0.4, 1.0],
            ambient: 0.35,
            right_delay_ms: 0.0,
            right_fps: None,
        }
    }
}

/// Why a synthetic configuration cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SyntheticConfigError {
    /// A value out of its range.
    #[error("cameras.synthetic.{key}: {problem}")]
    Invalid {
        /// The key.
        key: &'static str,
        /// What is wrong.
        problem: String,
    },
}

/// Highest noise accepted, 8-bit levels: beyond it the image is mostly noise.
pub const MAX_NOISE_SIGMA: f64 = 64.0;
/// Highest channel gain accepted.
pub const MAX_GAIN: f64 = 4.0;
/// Longest right-eye delay accepted, milliseconds: beyond it the eyes see different moments.
pub const MAX_RIGHT_DELAY_MS: f64 = 1_000.0;

impl SyntheticConfig {
    /// Checks the ranges (the renderer would draw nonsense outside them).
    pub fn validate(&self) -> Result<(), SyntheticConfigError> {
        let bad = |key, problem: String| Err(SyntheticConfigError::Invalid { key, problem });
        if !(self.noise_sigma.is_finite() && (0.0..=MAX_NOISE_SIGMA).contains(&self.noise_sigma)) {
            return bad(
                "noise_sigma",
                format!(
                    "{} is not between 0 and {MAX_NOISE_SIGMA}",
                    self.noise_sigma
                ),
            );
        }
        for (key, gain) in [
            ("left_gain", self.left_gain),
            ("right_gain", self.right_gain),
        ] {
            if !gain
                .iter()
                .all(|g| g.is_finite() && (0.0..=MAX_GAIN).contains(g))
            {
                return bad(
                    key,
                    format!("{gain:?}: each gain must be between 0 and {MAX_GAIN}"),
                );
            }
        }
        let [x, y, z] = self.light_direction;
        if !([x, y, z].iter().all(|v| v.is_finite()) && z > 0.0) {
            return bad(
                "light_direction",
                format!("{:?} must point up (z > 0)", self.light_direction),
            );
        }
        if !(self.ambient.is_finite() && (0.0..=1.0).contains(&self.ambient)) {
            return bad(
                "ambient",
                format!("{} is not between 0 and 1", self.ambient),
            );
        }
        if !(self.right_delay_ms.is_finite()
            && (0.0..=MAX_RIGHT_DELAY_MS).contains(&self.right_delay_ms))
        {
            return bad(
                "right_delay_ms",
                format!(
                    "{} is not between 0 and {MAX_RIGHT_DELAY_MS}",
                    self.right_delay_ms
                ),
            );
        }
        let max_fps = f64::from(crate::camera::config::MAX_FPS);
        if let Some(fps) = self
            .right_fps
            .filter(|f| !(f.is_finite() && *f > 0.0 && *f <= max_fps))
        {
            return bad(
                "right_fps",
                format!("{fps} must be above 0 and at most {max_fps}"),
            );
        }
        Ok(())
    }
}

/// When one eye of the synthetic world captures: frame `k` at `delay + k / fps`.
/// The left eye runs at the scenario's rate with no delay; the right one may lag it
/// and run at a rate of its own (`right_delay_ms`, `right_fps`), as free-running
/// webcams do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EyeTiming {
    /// Frames a second.
    pub fps: f64,
    /// The capture time of frame 0.
    pub delay: Seconds,
}

impl EyeTiming {
    /// The timing of `camera` under `config` for a scenario played at `scenario_fps`.
    pub fn of(camera: CameraId, config: &SyntheticConfig, scenario_fps: f64) -> Self {
        match camera {
            CameraId::Left => Self {
                fps: scenario_fps,
                delay: Seconds(0.0),
            },
            CameraId::Right => Self {
                fps: config.right_fps.unwrap_or(scenario_fps),
                delay: Seconds(config.right_delay_ms / 1_000.0),
            },
        }
    }

    /// Whether frame `k` is the scenario's own frame `k` (no delay, the scenario's rate).
    fn in_step(&self, scenario_fps: f64) -> bool {
        self.delay.0 == 0.0 && self.fps == scenario_fps
    }

    /// The capture time of frame `index`.
    pub fn captured_at(&self, index: u64) -> SessionTime {
        SessionTime(self.delay.0 + index as f64 / self.fps)
    }

    /// The first frame captured at or after `t`.
    pub fn first_index_from(&self, t: SessionTime) -> u64 {
        ((t.0 - self.delay.0).max(0.0) * self.fps).ceil() as u64
    }

    /// The last frame captured by `t` (0 before the first).
    pub fn due_by(&self, t: Seconds) -> u64 {
        ((t.0 - self.delay.0).max(0.0) * self.fps).floor() as u64
    }

    /// Frame `index`'s time in `scenario`'s loop; `None` past the scenario's end when
    /// it does not loop.
    pub fn scene_time(&self, scenario: &Scenario, index: u64, looping: bool) -> Option<Seconds> {
        let per_loop = scenario.frame_count().max(1);
        if self.in_step(scenario.fps) {
            // Exactly the scenario's frame times, as the eyes in step always had.
            return (looping || index < per_loop).then(|| scenario.frame_time(index % per_loop));
        }
        let loop_length = per_loop as f64 / scenario.fps;
        let t = self.captured_at(index).0;
        if !looping && t >= loop_length {
            return None;
        }
        Some(Seconds(t.rem_euclid(loop_length)))
    }
}

/// One eye of the synthetic world, as a frame source.
///
/// Frame `k` shows the scene at its capture time (see [`EyeTiming`]). Without looping the stream ends after
/// the scenario's last frame; looping plays it again and again while the capture
/// time (and the frame sequence number) runs on. Paced sources deliver frames at the
/// scenario's rate in real time (the service), skipping frames when rendering falls
/// behind; unpaced ones every frame, as fast as asked (tests).
pub struct SyntheticCamera {
    scenario: Arc<Scenario>,
    renderer: EyeRenderer,
    camera: CameraId,
    timing: EyeTiming,
    next_index: u64,
    looping: bool,
    paced_since: Option<Instant>,
    paced: bool,
    last_state: Option<SceneState>,
    last_classes: Vec<u8>,
    /// Where the scripted head poses go (`[[head]]`), as a motor controller's would.
    head: Option<Arc<HeadFeed>>,
}

impl SyntheticCamera {
    /// A source for `camera`'s view of `scenario` through `rig`.
    pub fn new(
        scenario: Arc<Scenario>,
        rig: Rig,
        config: SyntheticConfig,
        camera: CameraId,
    ) -> SyntheticCamera {
        let renderer = EyeRenderer::new(&rig, camera, &config, scenario.seed);
        let timing = EyeTiming::of(camera, &config, scenario.fps);
        SyntheticCamera {
            scenario,
            renderer,
            camera,
            timing,
            next_index: 0,
            looping: false,
            paced_since: None,
            paced: false,
            last_state: None,
            last_classes: Vec::new(),
            head: None,
        }
    }

    /// Renders through the head of `feed` (its neck; its default pose when the
    /// scenario scripts no head) and writes every scripted pose into it at the frame's
    /// capture time, before the frame leaves: the pipeline reads them as it reads a
    /// motor controller's. The eyes stay this source's own rig's: the feed's rig is
    /// what the pipeline believes (a calibration's estimate), not the world.
    pub fn with_head(mut self, feed: Arc<HeadFeed>) -> Self {
        let mount = crate::head::HeadMount::new(
            self.renderer.rest_rig().clone(),
            Some(feed.mount().neck()),
        );
        self.renderer.set_mount(mount, feed.default_pose());
        self.head = Some(feed);
        self
    }

    /// Plays the scenario forever (the service's demo), capture time running on.
    pub fn looping(mut self, looping: bool) -> Self {
        self.looping = looping;
        self
    }

    /// Delivers frames at the scenario's frame rate in real time.
    pub fn paced(mut self, paced: bool) -> Self {
        self.paced = paced;
        self
    }

    /// Paces frames by a session clock and starts at the frame due now: a source
    /// reopened after a failure carries on where the session is, instead of going back
    /// to the scenario's start (implies `paced`).
    pub fn on_clock(mut self, clock: &crate::camera::clock::SessionClock) -> Self {
        self.paced = true;
        self.paced_since = Some(clock.start());
        self.next_index = self.timing.first_index_from(clock.now());
        self
    }

    /// The scenario this source plays.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The ground truth of the last delivered frame: the scene's 3-D state and the
    /// class mask (see [`render::CLASS_HAND`] and friends).
    pub fn last_truth(&self) -> Option<(&SceneState, &[u8])> {
        self.last_state
            .as_ref()
            .map(|s| (s, self.last_classes.as_slice()))
    }
}

impl CameraSource for SyntheticCamera {
    fn camera(&self) -> CameraId {
        self.camera
    }

    fn describe(&self) -> String {
        format!(
            "synthetic: {} ({})",
            self.scenario.origin, self.scenario.name
        )
    }

    fn status(&self) -> crate::camera::SourceStatus {
        crate::camera::SourceStatus {
            frame_interval: Some(Seconds(1.0 / self.timing.fps)),
            ..crate::camera::SourceStatus::default()
        }
    }

    fn next_frame(&mut self) -> Result<Option<Frame>, CameraError> {
        let mut index = self.next_index;
        let paced_since = self
            .paced
            .then(|| *self.paced_since.get_or_insert_with(Instant::now));
        if let Some(start) = paced_since {
            // A renderer slower than the frame rate skips the frames it missed, as a
            // real camera's consumer would: both eyes stay on the frame due now, so
            // their capture times keep pairing. Played frame by frame instead, the
            // slower eye would fall further behind the other until no pair matched.
            let due_now = self.timing.due_by(Seconds(start.elapsed().as_secs_f64()));
            index = index.max(due_now);
        }
        let Some(scene_time) = self.timing.scene_time(&self.scenario, index, self.looping) else {
            return Ok(None);
        };
        let captured_at = self.timing.captured_at(index);
        if let Some(start) = paced_since {
            let due = start + Duration::from_secs_f64(captured_at.0);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        let state = self.scenario.state_at(scene_time);
        if let (Some(feed), Some(pose)) = (&self.head, state.head) {
            // A sample the timeline cannot take (older than all of a full one) is a
            // frame the pipeline reads with the held pose, as it would a lost sample.
            if let Err(e) = feed.push(HeadSample {
                t: captured_at,
                pose,
            }) {
                tracing::debug!(error = %e, "synthetic head sample not taken");
            }
        }
        let view = self
            .renderer
            .render(&self.scenario, &state, index, captured_at)
            .map_err(|e| CameraError::BadFrame {
                camera: self.camera,
                fault: e.into(),
            })?;
        self.next_index = index + 1;
        self.last_state = Some(state);
        self.last_classes = view.classes;
        Ok(Some(view.frame))
    }
}

/// Both eyes of the synthetic world and its ground truth, frame by frame.
pub struct SyntheticWorld {
    scenario: Arc<Scenario>,
    rig: Rig,
    left: EyeRenderer,
    right: EyeRenderer,
}

/// One stereo frame of the synthetic world with its ground truth.
#[derive(Clone, Debug)]
pub struct StereoView {
    /// The left eye's image and class mask.
    pub left: RenderedView,
    /// The right eye's image and class mask.
    pub right: RenderedView,
    /// The scene's 3-D state at the frame's time.
    pub state: SceneState,
}

impl StereoView {
    /// The view of one eye.
    pub fn eye(&self, camera: CameraId) -> &RenderedView {
        match camera {
            CameraId::Left => &self.left,
            CameraId::Right => &self.right,
        }
    }
}

impl SyntheticWorld {
    /// Prepares both eyes' renderers for `scenario`.
    pub fn new(scenario: Arc<Scenario>, rig: Rig, config: &SyntheticConfig) -> Self {
        let left = EyeRenderer::new(&rig, CameraId::Left, config, scenario.seed);
        let right = EyeRenderer::new(&rig, CameraId::Right, config, scenario.seed);
        Self {
            scenario,
            rig,
            left,
            right,
        }
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The rig.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// Renders frame `index` (at `index / fps`) in both eyes.
    pub fn render(&mut self, index: u64) -> Result<StereoView, crate::frame::FrameError> {
        let t: Seconds = self.scenario.frame_time(index);
        let state = self.scenario.state_at(t);
        let at = SessionTime(t.0);
        let left = self.left.render(&self.scenario, &state, index, at)?;
        let right = self.right.render(&self.scenario, &state, index, at)?;
        Ok(StereoView { left, right, state })
    }
}
