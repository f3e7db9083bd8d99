//! The table cloth's colours, learned online from what one eye sees, and the decision
//! tables adapted to it.
//!
//! The colour models are trained under one light on one cloth (navy). On another cloth,
//! or under a light that moves the cloth's colours into cells the models never saw as
//! background, the object or hand table calls parts of the cloth foreground, and the
//! rest of the pipeline makes up objects from them. The cloth fills most of every frame,
//! so its colours are the dominant mode of the frame's colour histogram: the cells
//! reached from the histogram's peak through neighbouring cells that each hold at least
//! [`ClothConfig::mode_floor`] of the peak's count. Those cells are background whatever
//! the model's table says ([`ClothModel::adapt`]); every other cell keeps the model's
//! decision, so the model's tables themselves (and their equality with the peer's) are
//! untouched.
//!
//! Why a colour mode and not a per-pixel background image: objects lie on the table
//! from the first frame, so a per-pixel model would learn them as background, and an
//! object picked up would leave a phantom at its old place. A colour mode learns no
//! place: an object is kept as long as its colours are not the cloth's (they form a mode
//! of their own, separated from the cloth's by cells holding almost nothing), wherever
//! it is and however long it rests. What it assumes: the cloth is one colour under a
//! smoothly varying light (texture, the lamp's pool and shading spread its mode, they
//! do not split it) and covers more of the frame than anything else.
//!
//! The histogram keeps learning from every frame, with older frames forgotten at
//! [`ClothConfig::forget_per_frame`], so a light that drifts during the session carries
//! the mode with it.

use crate::vision::decision_table::{DecisionTable, DecisionTableError};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Bytes of one RGB8 pixel.
const RGB_BYTES: usize = 3;

/// `[segmenter.cloth]` in config: learning the table cloth's colours online.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClothConfig {
    /// Learn the cloth's colours from each eye's frames and make them background in the
    /// hand and object tables. Off, the tables are used exactly as trained.
    pub enabled: bool,
    /// Every how many pixels, along a row and down a column, a pixel is counted.
    pub sample_stride: u32,
    /// Share of the histogram each new frame replaces (0..1): 0.05 forgets a frame's
    /// colours with a half-life of about 14 frames.
    pub forget_per_frame: f64,
    /// A cell joins the cloth's mode when it holds at least this share of the peak
    /// cell's count (and touches a cell of the mode).
    pub mode_floor: f64,
    /// Every how many frames the mode is found again and the tables adapted.
    pub refresh_frames: u32,
    /// The darkest shadow on the cloth, as a share of its lit colour (0..=1): every
    /// colour of the mode scaled down to this share is the cloth in a shadow, which a
    /// hand casts where the frames learned from had none. 1 learns no shadow.
    pub darkest_shadow: f64,
}

impl Default for ClothConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            sample_stride: 4,
            forget_per_frame: 0.05,
            mode_floor: 0.01,
            refresh_frames: 3,
            darkest_shadow: 0.35,
        }
    }
}

/// A `[segmenter.cloth]` value that cannot work.
#[derive(Debug, Error, PartialEq)]
pub enum ClothConfigError {
    #[error("segmenter.cloth.sample_stride must be at least 1, got {0}")]
    SampleStride(u32),
    #[error("segmenter.cloth.forget_per_frame must be in (0, 1), got {0}")]
    Forget(f64),
    #[error("segmenter.cloth.mode_floor must be in (0, 1), got {0}")]
    ModeFloor(f64),
    #[error("segmenter.cloth.refresh_frames must be at least 1, got {0}")]
    RefreshFrames(u32),
    #[error("segmenter.cloth.darkest_shadow must be in (0, 1], got {0}")]
    DarkestShadow(f64),
}

impl ClothConfig {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), ClothConfigError> {
        let open_unit = |v: f64| v.is_finite() && v > 0.0 && v < 1.0;
        if self.sample_stride == 0 {
            return Err(ClothConfigError::SampleStride(self.sample_stride));
        }
        if !open_unit(self.forget_per_frame) {
            return Err(ClothConfigError::Forget(self.forget_per_frame));
        }
        if !open_unit(self.mode_floor) {
            return Err(ClothConfigError::ModeFloor(self.mode_floor));
        }
        if self.refresh_frames == 0 {
            return Err(ClothConfigError::RefreshFrames(self.refresh_frames));
        }
        if !(self.darkest_shadow.is_finite()
            && self.darkest_shadow > 0.0
            && self.darkest_shadow <= 1.0)
        {
            return Err(ClothConfigError::DarkestShadow(self.darkest_shadow));
        }
        Ok(())
    }
}

/// Why a cloth model could not be built or a table not adapted.
#[derive(Debug, Error, PartialEq)]
pub enum ClothError {
    /// A setting that cannot work.
    #[error(transparent)]
    Config(#[from] ClothConfigError),
    /// The table's bins differ from those the cloth was learned in.
    #[error("cloth learned in {learned} bins a channel cannot adapt a table of {table} bins")]
    BinsMismatch {
        /// Bins a channel of the cloth's histogram.
        learned: u32,
        /// Bins a channel of the table.
        table: u32,
    },
    /// The adapted table could not be built.
    #[error(transparent)]
    Table(#[from] DecisionTableError),
}

/// One eye's learned cloth: a forgetting colour histogram and the cells of its mode.
#[derive(Clone, Debug)]
pub struct ClothModel {
    config: ClothConfig,
    bits: u32,
    /// Forgetting counts per cell, in the decision table's index order.
    histogram: Vec<f32>,
    /// 1 for the cells of the cloth's mode.
    mode: Vec<u8>,
    /// Scratch of the flood fill.
    frontier: Vec<u32>,
    frames_seen: u64,
    /// Bumped whenever `mode` changes, so adapted tables are rebuilt only then.
    generation: u64,
}

impl ClothModel {
    /// An empty model in the bins of tables with `bits` bits a channel (1..=8).
    pub fn new(config: ClothConfig, bits: u32) -> Result<Self, ClothError> {
        config.validate()?;
        let bins = 1u32
            .checked_shl(bits)
            .ok_or(DecisionTableError::BadBins(u32::MAX))?;
        DecisionTable::bits_for_bins(bins)?;
        let cells = 1usize << (3 * bits);
        Ok(Self {
            config,
            bits,
            histogram: vec![0.0; cells],
            mode: vec![0; cells],
            frontier: Vec::new(),
            frames_seen: 0,
            generation: 0,
        })
    }

    /// Bins a channel the cloth is learned in.
    pub fn bins(&self) -> u32 {
        1 << self.bits
    }

    /// Frames learned from so far.
    pub fn frames_seen(&self) -> u64 {
        self.frames_seen
    }

    /// Changes whenever the cloth's cells change.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Whether the cell of colour (r, g, b) is the cloth's.
    pub fn is_cloth(&self, r: u8, g: u8, b: u8) -> bool {
        self.mode[self.index(r, g, b)] != 0
    }

    /// Cells of the cloth's mode.
    pub fn cloth_cells(&self) -> usize {
        self.mode.iter().filter(|&&m| m != 0).count()
    }

    #[inline(always)]
    fn index(&self, r: u8, g: u8, b: u8) -> usize {
        let s = 8 - self.bits;
        ((usize::from(r) >> s) << (2 * self.bits))
            | ((usize::from(g) >> s) << self.bits)
            | (usize::from(b) >> s)
    }

    /// Learns from one RGB8 frame of `width` pixels a row (a buffer not a whole number
    /// of rows is read as far as its whole rows go). The mode is found again on the
    /// first frame and every `refresh_frames` frames after.
    pub fn observe(&mut self, width: u32, rgb: &[u8]) {
        let row_bytes = width as usize * RGB_BYTES;
        if row_bytes == 0 {
            return;
        }
        let stride = self.config.sample_stride.max(1) as usize;
        let keep = (1.0 - self.config.forget_per_frame) as f32;
        // The first frame fills the histogram; after it each frame weighs as much as
        // it replaces, so the histogram's total stays the frame's sample count.
        let weight = if self.frames_seen == 0 {
            1.0
        } else {
            self.histogram.iter_mut().for_each(|h| *h *= keep);
            self.config.forget_per_frame as f32
        };
        for row in rgb.chunks_exact(row_bytes).step_by(stride) {
            for pixel in row.chunks_exact(RGB_BYTES * stride) {
                let index = self.index(pixel[0], pixel[1], pixel[2]);
                self.histogram[index] += weight;
            }
        }
        let refresh = u64::from(self.config.refresh_frames.max(1));
        if self.frames_seen.is_multiple_of(refresh) {
            self.find_mode();
        }
        self.frames_seen += 1;
    }

    /// The cells reached from the peak through 26-neighbours holding at least
    /// `mode_floor` of the peak's count.
    fn find_mode(&mut self) {
        let Some((peak, &peak_count)) = self
            .histogram
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
        else {
            return;
        };
        let mut mode = vec![0u8; self.mode.len()];
        if peak_count > 0.0 {
            let floor = peak_count * self.config.mode_floor as f32;
            let n = 1i32 << self.bits;
            let bits = self.bits;
            self.frontier.clear();
            self.frontier.push(peak as u32);
            mode[peak] = 1;
            while let Some(cell) = self.frontier.pop() {
                let cell = cell as i32;
                let (r, g, b) = (cell >> (2 * bits), (cell >> bits) & (n - 1), cell & (n - 1));
                for (dr, dg, db) in NEIGHBOURS {
                    let (nr, ng, nb) = (r + dr, g + dg, b + db);
                    if !(0..n).contains(&nr) || !(0..n).contains(&ng) || !(0..n).contains(&nb) {
                        continue;
                    }
                    let next = ((nr << (2 * bits)) | (ng << bits) | nb) as usize;
                    if mode[next] == 0 && self.histogram[next] >= floor {
                        mode[next] = 1;
                        self.frontier.push(next as u32);
                    }
                }
            }
        }
        self.add_shadows(&mut mode);
        if mode != self.mode {
            self.mode = mode;
            self.generation += 1;
        }
    }

    /// Adds to `mode` each of its cells darkened down to `darkest_shadow` of its colour
    /// (same chromaticity), in steps of under half a bin on its brightest channel.
    fn add_shadows(&self, mode: &mut [u8]) {
        let darkest = self.config.darkest_shadow;
        if darkest >= 1.0 {
            return;
        }
        let bits = self.bits;
        let n = 1usize << bits;
        let lit: Vec<usize> = (0..mode.len()).filter(|&i| mode[i] != 0).collect();
        for cell in lit {
            let centre = [cell >> (2 * bits), (cell >> bits) & (n - 1), cell & (n - 1)]
                .map(|c| c as f64 + 0.5);
            let brightest = centre.iter().copied().fold(0.0, f64::max);
            let steps = (2.0 * brightest * (1.0 - darkest)).ceil().max(1.0) as usize;
            for step in 1..=steps {
                let share = 1.0 - (1.0 - darkest) * step as f64 / steps as f64;
                let [r, g, b] = centre.map(|c| (c * share) as usize);
                mode[(r << (2 * bits)) | (g << bits) | b] = 1;
            }
        }
    }

    /// `table` with the cloth's cells made background. Before the first frame the
    /// cloth is unknown and the table comes back unchanged.
    pub fn adapt(&self, table: &DecisionTable) -> Result<DecisionTable, ClothError> {
        if table.bins() != self.bins() {
            return Err(ClothError::BinsMismatch {
                learned: self.bins(),
                table: table.bins(),
            });
        }
        let cells = table
            .cells()
            .iter()
            .zip(&self.mode)
            .map(|(&foreground, &cloth)| foreground & (cloth ^ 1))
            .collect();
        Ok(DecisionTable::from_cells(table.bins(), cells)?)
    }
}

/// The 26 neighbours of a cell in the colour cube.
const NEIGHBOURS: [(i32, i32, i32); 26] = {
    let mut out = [(0, 0, 0); 26];
    let mut i = 0;
    let mut d = 0;
    while d < 27 {
        let (dr, dg, db) = (d / 9 - 1, (d / 3) % 3 - 1, d % 3 - 1);
        if !(dr == 0 && dg == 0 && db == 0) {
            out[i] = (dr, dg, db);
            i += 1;
        }
        d += 1;
    }
    out
};

#[cfg(test)]
mod tests {
    use super::*;

    const WIDTH: u32 = 64;
    const HEIGHT: u32 = 48;

    /// A frame of `cloth` with a `size`-pixel square of `object` at (x, y), and a
    /// brightness ramp across the cloth (as the lamp's pool gives).
    fn frame(cloth: [u8; 3], object: [u8; 3], at: (u32, u32), size: u32) -> Vec<u8> {
        let mut rgb = Vec::with_capacity((WIDTH * HEIGHT * 3) as usize);
        for y in 0..HEIGHT {
            for x in 0..WIDTH {
                let inside = (at.0..at.0 + size).contains(&x) && (at.1..at.1 + size).contains(&y);
                let pixel = if inside {
                    object
                } else {
                    let shade = 0.8 + 0.4 * f64::from(x) / f64::from(WIDTH);
                    cloth.map(|c| (f64::from(c) * shade).round().min(255.0) as u8)
                };
                rgb.extend_from_slice(&pixel);
            }
        }
        rgb
    }

    fn config() -> ClothConfig {
        ClothConfig {
            sample_stride: 1,
            refresh_frames: 1,
            ..ClothConfig::default()
        }
    }

    const GREY: [u8; 3] = [0x6a, 0x6a, 0x6a];
    const RED: [u8; 3] = [200, 40, 30];

    #[test]
    fn the_cloth_is_learned_and_an_object_lying_there_from_the_first_frame_is_not() {
        let mut cloth = ClothModel::new(config(), 5).unwrap();
        let rgb = frame(GREY, RED, (10, 10), 12);
        for _ in 0..40 {
            cloth.observe(WIDTH, &rgb);
        }
        assert!(cloth.is_cloth(0x6a, 0x6a, 0x6a));
        assert!(
            cloth.is_cloth(0x58, 0x58, 0x58),
            "the darker end of the ramp"
        );
        assert!(
            cloth.is_cloth(0x7e, 0x7e, 0x7e),
            "the brighter end of the ramp"
        );
        assert!(
            !cloth.is_cloth(200, 40, 30),
            "the resting object stays foreground"
        );
        let everything = DecisionTable::from_fn(32, |_, _, _| true).unwrap();
        let adapted = cloth.adapt(&everything).unwrap();
        assert!(!adapted.is_foreground(0x6a, 0x6a, 0x6a));
        assert!(adapted.is_foreground(200, 40, 30));
        assert_eq!(
            adapted.foreground_cells(),
            everything.foreground_cells() - cloth.cloth_cells()
        );
    }

    #[test]
    fn the_cloth_in_a_shadow_is_cloth_and_a_dark_object_of_another_hue_is_not() {
        let mut cloth = ClothModel::new(config(), 5).unwrap();
        let dark_red = RED.map(|c| c / 3);
        for _ in 0..10 {
            cloth.observe(WIDTH, &frame(GREY, dark_red, (10, 10), 12));
        }
        let shadowed = GREY.map(|c| (f64::from(c) * 0.45) as u8);
        assert!(cloth.is_cloth(shadowed[0], shadowed[1], shadowed[2]));
        assert!(!cloth.is_cloth(dark_red[0], dark_red[1], dark_red[2]));
        let unlit = ClothModel::new(
            ClothConfig {
                darkest_shadow: 1.0,
                ..config()
            },
            5,
        );
        let mut unlit = unlit.unwrap();
        unlit.observe(WIDTH, &frame(GREY, RED, (10, 10), 12));
        assert!(!unlit.is_cloth(shadowed[0], shadowed[1], shadowed[2]));
    }

    #[test]
    fn a_drifting_light_carries_the_mode_with_it() {
        // Without shadows, so the dimmed cloth is new to the mode until the light has
        // drifted there.
        let unshadowed = ClothConfig {
            darkest_shadow: 1.0,
            ..config()
        };
        let mut cloth = ClothModel::new(unshadowed, 5).unwrap();
        let dim = |level: f64| GREY.map(|c| (f64::from(c) * level) as u8);
        for _ in 0..20 {
            cloth.observe(WIDTH, &frame(GREY, RED, (10, 10), 12));
        }
        let before = cloth.generation();
        assert!(!cloth.is_cloth(dim(0.5)[0], dim(0.5)[1], dim(0.5)[2]));
        for step in 0..60 {
            let level = 1.0 - 0.5 * f64::from(step) / 59.0;
            cloth.observe(WIDTH, &frame(dim(level), RED, (10, 10), 12));
        }
        assert!(cloth.generation() > before);
        let [r, g, b] = dim(0.5);
        assert!(cloth.is_cloth(r, g, b));
        for _ in 0..60 {
            cloth.observe(WIDTH, &frame(dim(0.5), RED, (10, 10), 12));
        }
        assert!(cloth.is_cloth(r, g, b));
        assert!(
            !cloth.is_cloth(0x6a, 0x6a, 0x6a),
            "the old light is forgotten"
        );
        assert!(!cloth.is_cloth(200, 40, 30));
    }

    #[test]
    fn an_unseen_cloth_changes_nothing_and_bins_must_agree() {
        let cloth = ClothModel::new(config(), 5).unwrap();
        let table = DecisionTable::from_fn(32, |r, _, _| r > 10).unwrap();
        assert_eq!(cloth.adapt(&table).unwrap(), table);
        let coarse = DecisionTable::from_fn(16, |_, _, _| true).unwrap();
        assert_eq!(
            cloth.adapt(&coarse),
            Err(ClothError::BinsMismatch {
                learned: 32,
                table: 16
            })
        );
    }

    #[test]
    fn bad_settings_are_named() {
        let bad = ClothConfig {
            mode_floor: 1.5,
            ..ClothConfig::default()
        };
        assert_eq!(
            bad.validate().unwrap_err().to_string(),
            "segmenter.cloth.mode_floor must be in (0, 1), got 1.5"
        );
        assert!(ClothConfig::default().validate().is_ok());
        assert!(ClothModel::new(ClothConfig::default(), 9).is_err());
    }
}
