//! The synthetic stereo world: a scripted table-top scene ([`scenario`]) drawn by a
//! ray-casting renderer ([`render`]) through the rig's two pinhole cameras, with a
//! pointing hand ([`hand`]) and per-frame ground truth (class masks, 3-D positions,
//! and the events the scene's geometry implies, [`truth`]).
//!
//! [`SyntheticCamera`] is one eye of it behind [`CameraSource`]; [`SyntheticWorld`]
//! renders both eyes and the truth together (the `render` command, evaluation).

pub mod generator;
pub mod hand;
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
        Ok(())
    }
}

/// One eye of the synthetic world, as a frame source.
///
/// Frame `k` shows the scene at `k / fps`. Without looping the stream ends after
/// the scenario's last frame; looping plays it again and again while the capture
/// time (and the frame sequence number) runs on. Paced sources deliver frames at the
/// scenario's rate in real time (the service), skipping frames when rendering falls
/// behind; unpaced ones every frame, as fast as asked (tests).
pub struct SyntheticCamera {
    scenario: Arc<Scenario>,
    renderer: EyeRenderer,
    camera: CameraId,
    next_index: u64,
    looping: bool,
    paced_since: Option<Instant>,
    paced: bool,
    last_state: Option<SceneState>,
    last_classes: Vec<u8>,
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
        SyntheticCamera {
            scenario,
            renderer,
            camera,
            next_index: 0,
            looping: false,
            paced_since: None,
            paced: false,
            last_state: None,
            last_classes: Vec::new(),
        }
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
        self.next_index = (clock.now().0.max(0.0) * self.scenario.fps).ceil() as u64;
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

    fn next_frame(&mut self) -> Result<Option<Frame>, CameraError> {
        let per_loop = self.scenario.frame_count();
        let mut index = self.next_index;
        let paced_since = self
            .paced
            .then(|| *self.paced_since.get_or_insert_with(Instant::now));
        if let Some(start) = paced_since {
            // A renderer slower than the frame rate skips the frames it missed, as a
            // real camera's consumer would: both eyes stay on the frame due now, so
            // their capture times keep pairing. Played frame by frame instead, the
            // slower eye would fall further behind the other until no pair matched.
            let due_now = (start.elapsed().as_secs_f64() * self.scenario.fps).floor() as u64;
            index = index.max(due_now);
        }
        if !self.looping && index >= per_loop {
            return Ok(None);
        }
        let scene_index = index % per_loop.max(1);
        let captured_at = SessionTime(index as f64 / self.scenario.fps);
        if let Some(start) = paced_since {
            let due = start + Duration::from_secs_f64(captured_at.0);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        let state = self
            .scenario
            .state_at(self.scenario.frame_time(scene_index));
        let view = self
            .renderer
            .render(&self.scenario, &state, index, captured_at)
            .map_err(|e| CameraError::BadFrame {
                camera: self.camera,
                reason: e.to_string(),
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
