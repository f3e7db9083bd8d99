//! Colour models (seed 2.2, 4.1): a foreground and a background RGB histogram, a
//! diffusion smoothing of both, a Laplace `alpha` and a prior, compiled into a
//! [`DecisionTable`].
//!
//! The decision rule is the peer's (`shared/tools/peer_opencv_segmenter.py`,
//! `build_lut`), operation for operation in `f64`, so that for the same histograms and
//! settings our table equals the peer's byte for byte:
//!
//! ```text
//! S_x    = histogram x smoothed by `passes` separable [1,2,1]/4 passes along R, G, B
//!          (zero outside the cube)
//! P(c|x) = (S_x[c] + alpha) / (ΣS_x + alpha·cells)
//! fg(c)  = P(c|fg)·p(fg) > P(c|bg)·(1 − p(fg))      strict: ties are background
//! ```
//!
//! Model files (one per class and camera, named by [`model_file_name`], e.g.
//! `config/models/left-hand.rcm`) are a small versioned binary format, described at
//! [`ColourModel::to_bytes`], checked on load and written atomically.

mod file;

pub use file::{
    MODEL_FILE_EXTENSION, MODEL_FORMAT_VERSION, MODEL_MAGIC, ModelFileError, model_file_name,
    sidecar,
};

use crate::vision::decision_table::{DecisionTable, DecisionTableError};
use crate::vision::region::PixelBox;
use thiserror::Error;

/// Bins per channel when none is given (the seed's and the peer's 32).
pub const DEFAULT_BINS: u32 = 32;
/// Smoothing passes when none is given (the peer's default).
pub const DEFAULT_SMOOTHING_PASSES: u32 = 1;
/// Laplace count added to every cell when none is given (the peer's default).
pub const DEFAULT_ALPHA: f64 = 1.0;

/// Weight of the centre tap of the [1,2,1]/4 kernel.
const SMOOTH_CENTRE: f64 = 0.5;
/// Weight of each side tap of the [1,2,1]/4 kernel.
const SMOOTH_SIDE: f64 = 0.25;

/// Errors of building, training, saving and loading colour models.
#[derive(Debug, Error)]
pub enum ColourModelError {
    /// The bins value is not a usable power of two.
    #[error(transparent)]
    Table(#[from] DecisionTableError),
    /// A foreground prior outside (0, 1).
    #[error("foreground prior must be strictly between 0 and 1, got {0}")]
    BadPrior(f64),
    /// A negative or non-finite Laplace alpha.
    #[error("alpha must be finite and >= 0, got {0}")]
    BadAlpha(f64),
    /// Pixel buffer of the wrong size for its frame.
    #[error("RGB8 image of {width}x{height} needs {expected} bytes, found {found}")]
    ImageLength {
        /// Frame width, pixels.
        width: u32,
        /// Frame height, pixels.
        height: u32,
        /// `width · height · 3`.
        expected: usize,
        /// What was given.
        found: usize,
    },
    /// Mask of the wrong size for its image.
    #[error("mask of a {width}x{height} image needs {expected} values, found {found}")]
    MaskLength {
        /// Frame width, pixels.
        width: u32,
        /// Frame height, pixels.
        height: u32,
        /// `width · height`.
        expected: usize,
        /// What was given.
        found: usize,
    },
    /// A training rectangle that does not lie inside the frame.
    #[error(
        "training rectangle x={x} y={y} {w}x{h} is not inside the {width}x{height} frame",
        x = rect.x, y = rect.y, w = rect.width, h = rect.height
    )]
    RectOutside {
        /// The rectangle.
        rect: PixelBox,
        /// Frame width, pixels.
        width: u32,
        /// Frame height, pixels.
        height: u32,
    },
    /// Two models (or a model and held-out counts) of different bin counts.
    #[error("histograms of {left} and {right} bins a channel cannot be combined")]
    BinsDiffer {
        /// Bins of the first.
        left: u32,
        /// Bins of the second.
        right: u32,
    },
    /// A model file that cannot be read, written or trusted.
    #[error(transparent)]
    File(#[from] ModelFileError),
}

/// A histogram of RGB colours, `bins` bins a channel, cells indexed as in
/// [`DecisionTable::index`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ColourHistogram {
    bits: u32,
    counts: Vec<u64>,
}

impl ColourHistogram {
    /// An empty histogram of `bins` bins a channel (a power of two, 2..=256).
    pub fn new(bins: u32) -> Result<Self, ColourModelError> {
        let bits = DecisionTable::bits_for_bins(bins)?;
        Ok(Self {
            bits,
            counts: vec![0; 1usize << (3 * bits)],
        })
    }

    /// A histogram from raw counts in cell order (`bins³` of them).
    pub fn from_counts(bins: u32, counts: Vec<u64>) -> Result<Self, ColourModelError> {
        let mut h = Self::new(bins)?;
        if counts.len() != h.counts.len() {
            return Err(DecisionTableError::WrongSize {
                bins,
                expected: h.counts.len(),
                found: counts.len(),
            }
            .into());
        }
        h.counts = counts;
        Ok(h)
    }

    /// Bins per channel.
    pub fn bins(&self) -> u32 {
        1 << self.bits
    }

    /// Number of cells, `bins³`.
    pub fn cell_count(&self) -> usize {
        self.counts.len()
    }

    /// The cell of a colour (same convention as [`DecisionTable::index`]).
    #[inline(always)]
    pub fn index(&self, r: u8, g: u8, b: u8) -> usize {
        let s = 8 - self.bits;
        ((r as usize >> s) << (2 * self.bits))
            | ((g as usize >> s) << self.bits)
            | (b as usize >> s)
    }

    /// Counts one pixel of colour (r, g, b).
    #[inline(always)]
    pub fn add(&mut self, r: u8, g: u8, b: u8) {
        let i = self.index(r, g, b);
        self.counts[i] += 1;
    }

    /// Adds another histogram's counts (same bins).
    pub fn merge(&mut self, other: &ColourHistogram) -> Result<(), ColourModelError> {
        if other.bits != self.bits {
            return Err(ColourModelError::BinsDiffer {
                left: self.bins(),
                right: other.bins(),
            });
        }
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        Ok(())
    }

    /// Raw counts, in cell order.
    pub fn counts(&self) -> &[u64] {
        &self.counts
    }

    /// Total count.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// The counts after `passes` separable [1,2,1]/4 diffusion passes along R, G and B,
    /// zero outside the cube (mass diffusing out of the cube is lost, as in the peer).
    pub fn smoothed(&self, passes: u32) -> Vec<f64> {
        let mut h: Vec<f64> = self.counts.iter().map(|&c| c as f64).collect();
        let mut scratch = vec![0.0; h.len()];
        for _ in 0..passes {
            self.smooth_once(&mut h, &mut scratch);
        }
        h
    }

    /// One pass along each of the three axes, in the peer's order (R, G, B) and with
    /// its order of additions, so the floating-point results are identical.
    fn smooth_once(&self, h: &mut Vec<f64>, scratch: &mut Vec<f64>) {
        let n = 1usize << self.bits;
        // stride of the R, G and B axes in cell order
        for stride in [n * n, n, 1] {
            for (i, out) in scratch.iter_mut().enumerate() {
                let pos = (i / stride) % n;
                let mut v = SMOOTH_CENTRE * h[i];
                if pos > 0 {
                    v += SMOOTH_SIDE * h[i - stride];
                }
                if pos + 1 < n {
                    v += SMOOTH_SIDE * h[i + stride];
                }
                *out = v;
            }
            std::mem::swap(h, scratch);
        }
    }
}

/// How the foreground prior p(fg) is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Prior {
    /// The ratio of foreground to all training pixels (the peer's default).
    Empirical,
    /// A fixed p(fg), strictly between 0 and 1.
    Foreground(f64),
}

/// Class a colour model separates from the background.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ColourClass {
    /// Human hands (and bare arms).
    Hand,
    /// Table-top objects.
    Objects,
}

impl ColourClass {
    /// Every class, in the order the segmenter runs them.
    pub const ALL: [ColourClass; 2] = [ColourClass::Hand, ColourClass::Objects];

    /// Lower-case name used in file names and config.
    pub fn as_str(self) -> &'static str {
        match self {
            ColourClass::Hand => "hand",
            ColourClass::Objects => "objects",
        }
    }
}

impl std::str::FromStr for ColourClass {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ColourClass::ALL
            .into_iter()
            .find(|c| c.as_str() == s)
            .ok_or_else(|| format!("unknown model class '{s}' (expected 'hand' or 'objects')"))
    }
}
/// Per-cell class likelihoods P(c|fg), P(c|bg) of a model at one smoothing amount;
/// a table for any prior is then one comparison a cell (the ROC sweep reuses them).
#[derive(Clone, Debug)]
pub struct Likelihoods {
    bins: u32,
    p_fg: Vec<f64>,
    p_bg: Vec<f64>,
}

impl Likelihoods {
    /// Likelihoods of `fg`/`bg` histograms smoothed `passes` times with Laplace `alpha`.
    pub fn new(
        fg: &ColourHistogram,
        bg: &ColourHistogram,
        passes: u32,
        alpha: f64,
    ) -> Result<Self, ColourModelError> {
        if fg.bits != bg.bits {
            return Err(ColourModelError::BinsDiffer {
                left: fg.bins(),
                right: bg.bins(),
            });
        }
        Ok(Self {
            bins: fg.bins(),
            p_fg: normalised(fg, passes, alpha),
            p_bg: normalised(bg, passes, alpha),
        })
    }

    /// The decision table for foreground prior `prior_fg` (strict `>`: ties are
    /// background).
    pub fn table(&self, prior_fg: f64) -> DecisionTable {
        let prior_bg = 1.0 - prior_fg;
        let cells = self
            .p_fg
            .iter()
            .zip(&self.p_bg)
            .map(|(&f, &b)| u8::from(f * prior_fg > b * prior_bg))
            .collect();
        match DecisionTable::from_cells(self.bins, cells) {
            Ok(t) => t,
            // bins and cell count come from a validated histogram: no input reaches this
            Err(e) => unreachable!("likelihoods hold bins³ cells of valid bins: {e}"),
        }
    }

    /// Whether cell `index` is foreground at `prior_fg` (the same rule as [`Self::table`]).
    pub fn is_foreground(&self, index: usize, prior_fg: f64) -> bool {
        match (self.p_fg.get(index), self.p_bg.get(index)) {
            (Some(&f), Some(&b)) => f * prior_fg > b * (1.0 - prior_fg),
            _ => false,
        }
    }
}

/// A trained (or training) colour model of one class for one camera.
#[derive(Clone, Debug, PartialEq)]
pub struct ColourModel {
    foreground: ColourHistogram,
    background: ColourHistogram,
    smoothing_passes: u32,
    alpha: f64,
    prior: Prior,
}

impl ColourModel {
    /// An empty model of `bins` bins a channel with the default smoothing, alpha and
    /// the empirical prior.
    pub fn new(bins: u32) -> Result<Self, ColourModelError> {
        Ok(Self {
            foreground: ColourHistogram::new(bins)?,
            background: ColourHistogram::new(bins)?,
            smoothing_passes: DEFAULT_SMOOTHING_PASSES,
            alpha: DEFAULT_ALPHA,
            prior: Prior::Empirical,
        })
    }

    /// A model from two histograms of equal bins.
    pub fn from_histograms(
        foreground: ColourHistogram,
        background: ColourHistogram,
    ) -> Result<Self, ColourModelError> {
        if foreground.bits != background.bits {
            return Err(ColourModelError::BinsDiffer {
                left: foreground.bins(),
                right: background.bins(),
            });
        }
        Ok(Self {
            foreground,
            background,
            smoothing_passes: DEFAULT_SMOOTHING_PASSES,
            alpha: DEFAULT_ALPHA,
            prior: Prior::Empirical,
        })
    }

    /// Bins per channel.
    pub fn bins(&self) -> u32 {
        self.foreground.bins()
    }

    /// Foreground histogram (raw counts).
    pub fn foreground(&self) -> &ColourHistogram {
        &self.foreground
    }

    /// Background histogram (raw counts).
    pub fn background(&self) -> &ColourHistogram {
        &self.background
    }

    /// Smoothing passes applied before the decision.
    pub fn smoothing_passes(&self) -> u32 {
        self.smoothing_passes
    }

    /// Laplace count added to every cell.
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// The prior setting.
    pub fn prior(&self) -> Prior {
        self.prior
    }

    /// Sets the smoothing passes.
    pub fn set_smoothing_passes(&mut self, passes: u32) {
        self.smoothing_passes = passes;
    }

    /// Sets the Laplace alpha (finite, >= 0).
    pub fn set_alpha(&mut self, alpha: f64) -> Result<(), ColourModelError> {
        if !alpha.is_finite() || alpha < 0.0 {
            return Err(ColourModelError::BadAlpha(alpha));
        }
        self.alpha = alpha;
        Ok(())
    }

    /// Sets the prior (a fixed prior must lie strictly between 0 and 1).
    pub fn set_prior(&mut self, prior: Prior) -> Result<(), ColourModelError> {
        if let Prior::Foreground(p) = prior {
            check_prior(p)?;
        }
        self.prior = prior;
        Ok(())
    }

    /// p(fg) in force: the fixed value, or the training ratio (0.5 with no training).
    pub fn prior_foreground(&self) -> f64 {
        match self.prior {
            Prior::Foreground(p) => p,
            Prior::Empirical => empirical_prior(&self.foreground, &self.background),
        }
    }

    /// Counts one labelled pixel (the UCI pixel list's rows).
    #[inline(always)]
    pub fn add_pixel(&mut self, r: u8, g: u8, b: u8, is_foreground: bool) {
        if is_foreground {
            self.foreground.add(r, g, b);
        } else {
            self.background.add(r, g, b);
        }
    }

    /// Trains from an RGB8 image and a mask of the same size (`true` = foreground).
    pub fn train_masked(
        &mut self,
        width: u32,
        height: u32,
        rgb: &[u8],
        mask: &[bool],
    ) -> Result<(), ColourModelError> {
        check_image(width, height, rgb)?;
        let expected = width as usize * height as usize;
        if mask.len() != expected {
            return Err(ColourModelError::MaskLength {
                width,
                height,
                expected,
                found: mask.len(),
            });
        }
        for (px, &fg) in rgb.chunks_exact(3).zip(mask) {
            self.add_pixel(px[0], px[1], px[2], fg);
        }
        Ok(())
    }

    /// Trains from rectangles of one frame, as the seed's trainmodel did: every pixel
    /// of the `foreground` rectangles counts as foreground, of `background` ones as
    /// background (see [`centre_rect`] for "the middle of the view").
    pub fn train_rects(
        &mut self,
        width: u32,
        height: u32,
        rgb: &[u8],
        foreground: &[PixelBox],
        background: &[PixelBox],
    ) -> Result<(), ColourModelError> {
        check_image(width, height, rgb)?;
        for &rect in foreground.iter().chain(background) {
            if !rect.fits_in(width, height) {
                return Err(ColourModelError::RectOutside {
                    rect,
                    width,
                    height,
                });
            }
        }
        let labelled = foreground
            .iter()
            .map(|r| (r, true))
            .chain(background.iter().map(|r| (r, false)));
        for (rect, is_fg) in labelled {
            for y in rect.y..rect.y + rect.height {
                let row = (y as usize * width as usize + rect.x as usize) * 3;
                let end = row + rect.width as usize * 3;
                for px in rgb[row..end].chunks_exact(3) {
                    self.add_pixel(px[0], px[1], px[2], is_fg);
                }
            }
        }
        Ok(())
    }

    /// Adds another model's counts (same bins); settings stay this model's.
    pub fn merge_counts(&mut self, other: &ColourModel) -> Result<(), ColourModelError> {
        self.foreground.merge(&other.foreground)?;
        self.background.merge(&other.background)
    }

    /// Likelihoods at this model's smoothing and alpha.
    pub fn likelihoods(&self) -> Likelihoods {
        self.likelihoods_at(self.smoothing_passes)
    }

    /// Likelihoods at another smoothing amount (for the sweep).
    pub fn likelihoods_at(&self, passes: u32) -> Likelihoods {
        // equal bins are an invariant of the model
        Likelihoods {
            bins: self.bins(),
            p_fg: normalised(&self.foreground, passes, self.alpha),
            p_bg: normalised(&self.background, passes, self.alpha),
        }
    }

    /// The decision table: foreground where P(c|fg)·p(fg) > P(c|bg)·p(bg).
    pub fn decision_table(&self) -> DecisionTable {
        self.likelihoods().table(self.prior_foreground())
    }
}

/// The middle `fraction` (0..=1, of width and height) of a frame: where the seed's
/// trainmodel had the hand or object held while it sampled.
pub fn centre_rect(width: u32, height: u32, fraction: f64) -> PixelBox {
    let f = fraction.clamp(0.0, 1.0);
    let w = (f64::from(width) * f).round() as u32;
    let h = (f64::from(height) * f).round() as u32;
    PixelBox {
        x: (width - w) / 2,
        y: (height - h) / 2,
        width: w,
        height: h,
    }
}

/// The training ratio p(fg) = N_fg / (N_fg + N_bg), 0.5 with no training.
pub fn empirical_prior(fg: &ColourHistogram, bg: &ColourHistogram) -> f64 {
    let (nf, nb) = (fg.total() as f64, bg.total() as f64);
    if nf + nb == 0.0 { 0.5 } else { nf / (nf + nb) }
}

fn normalised(h: &ColourHistogram, passes: u32, alpha: f64) -> Vec<f64> {
    let s = h.smoothed(passes);
    let denominator = s.iter().sum::<f64>() + alpha * h.cell_count() as f64;
    s.into_iter().map(|v| (v + alpha) / denominator).collect()
}

fn check_prior(p: f64) -> Result<(), ColourModelError> {
    if p.is_finite() && p > 0.0 && p < 1.0 {
        Ok(())
    } else {
        Err(ColourModelError::BadPrior(p))
    }
}

/// Checks that `rgb` holds a `width × height` RGB8 image.
pub(crate) fn check_image(width: u32, height: u32, rgb: &[u8]) -> Result<(), ColourModelError> {
    let expected = width as usize * height as usize * 3;
    if rgb.len() != expected {
        return Err(ColourModelError::ImageLength {
            width,
            height,
            expected,
            found: rgb.len(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests;
