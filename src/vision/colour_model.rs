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

use crate::frame::CameraId;
use crate::vision::decision_table::{DecisionTable, DecisionTableError};
use crate::vision::region::PixelBox;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Bins per channel when none is given (the seed's and the peer's 32).
pub const DEFAULT_BINS: u32 = 32;
/// Smoothing passes when none is given (the peer's default).
pub const DEFAULT_SMOOTHING_PASSES: u32 = 1;
/// Laplace count added to every cell when none is given (the peer's default).
pub const DEFAULT_ALPHA: f64 = 1.0;
/// File name extension of model files ("ripley colour model").
pub const MODEL_FILE_EXTENSION: &str = "rcm";

/// First bytes of every model file.
pub const MODEL_MAGIC: [u8; 8] = *b"RIPLEYCM";
/// The model file format this code writes and reads.
pub const MODEL_FORMAT_VERSION: u16 = 1;

/// Weight of the centre tap of the [1,2,1]/4 kernel.
const SMOOTH_CENTRE: f64 = 0.5;
/// Weight of each side tap of the [1,2,1]/4 kernel.
const SMOOTH_SIDE: f64 = 0.25;

/// Prior flag byte in the file: the prior is the training ratio.
const PRIOR_FLAG_EMPIRICAL: u8 = 0;
/// Prior flag byte in the file: the prior is the stored value.
const PRIOR_FLAG_FIXED: u8 = 1;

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
    /// A model file that is shorter than its contents say.
    #[error("model file is truncated: needs {expected} bytes, found {found}")]
    Truncated {
        /// Bytes needed.
        expected: usize,
        /// Bytes present.
        found: usize,
    },
    /// A model file with extra bytes after its checksum.
    #[error("model file has {extra} unexpected bytes after its end")]
    TrailingBytes {
        /// Bytes past the end.
        extra: usize,
    },
    /// Not a ripley model file.
    #[error("not a ripley colour model: magic bytes are {found:?}, expected {expected:?}")]
    BadMagic {
        /// What the file starts with.
        found: [u8; 8],
        /// [`MODEL_MAGIC`].
        expected: [u8; 8],
    },
    /// A model file of another format version.
    #[error("model file format version {found} is not supported (this build reads {supported})")]
    UnsupportedVersion {
        /// Version in the file.
        found: u16,
        /// [`MODEL_FORMAT_VERSION`].
        supported: u16,
    },
    /// Checksum mismatch: the file was damaged.
    #[error("model file is corrupt: CRC-32 stored {stored:#010x}, computed {computed:#010x}")]
    Checksum {
        /// CRC in the file.
        stored: u32,
        /// CRC of the bytes read.
        computed: u32,
    },
    /// A field whose value cannot be right (the checksum matched, so it was written so).
    #[error("model file is invalid: {0}")]
    Invalid(String),
    /// Reading or writing the file failed.
    #[error("{action} model file {path}: {source}")]
    Io {
        /// "reading" or "writing".
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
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

/// The path of a model's sidecar file, `MODEL<suffix>`: the ROC sweep beside the model
/// as `left-hand.rcm.roc.csv` and `left-hand.rcm.roc.png`.
pub fn sidecar(model: &Path, suffix: &str) -> PathBuf {
    let mut s = model.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// File name of the model of `class` for `camera`: `<camera>-<class>.rcm`, e.g.
/// `left-hand.rcm`; the models live in `config/models/`. One model per class and per
/// camera, because the two cameras have different colour tunings (seed 5.1).
pub fn model_file_name(camera: CameraId, class: ColourClass) -> String {
    format!(
        "{}-{}.{MODEL_FILE_EXTENSION}",
        camera.as_str(),
        class.as_str()
    )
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

    /// Serialises the model. Format version 1, little-endian:
    ///
    /// | bytes | field |
    /// | --- | --- |
    /// | 8 | magic `RIPLEYCM` |
    /// | 2 | format version (u16) |
    /// | 2 | bins per channel (u16) |
    /// | 4 | smoothing passes (u32) |
    /// | 8 | alpha (f64) |
    /// | 1 | prior kind: 0 empirical, 1 fixed |
    /// | 8 | fixed foreground prior (f64; 0 when empirical) |
    /// | 4+12n | foreground histogram: n (u32), then n × (cell u32, count u64), cells increasing, counts non-zero |
    /// | 4+12m | background histogram, the same way |
    /// | 4 | CRC-32 (IEEE) of all bytes before it |
    ///
    /// Histograms are stored sparse: a short training leaves most cells empty.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(&MODEL_MAGIC);
        out.extend_from_slice(&MODEL_FORMAT_VERSION.to_le_bytes());
        // bins ≤ 256 by construction
        out.extend_from_slice(&(self.bins() as u16).to_le_bytes());
        out.extend_from_slice(&self.smoothing_passes.to_le_bytes());
        out.extend_from_slice(&self.alpha.to_le_bytes());
        let (flag, value) = match self.prior {
            Prior::Empirical => (PRIOR_FLAG_EMPIRICAL, 0.0),
            Prior::Foreground(p) => (PRIOR_FLAG_FIXED, p),
        };
        out.push(flag);
        out.extend_from_slice(&value.to_le_bytes());
        for h in [&self.foreground, &self.background] {
            let nonzero: Vec<(usize, u64)> = h
                .counts
                .iter()
                .enumerate()
                .filter(|(_, c)| **c != 0)
                .map(|(i, c)| (i, *c))
                .collect();
            out.extend_from_slice(&(nonzero.len() as u32).to_le_bytes());
            for (i, c) in nonzero {
                out.extend_from_slice(&(i as u32).to_le_bytes());
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    /// Parses and checks a model file's bytes (see [`Self::to_bytes`]).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ColourModelError> {
        let mut r = Reader { bytes, pos: 0 };
        let magic: [u8; 8] = r.array()?;
        if magic != MODEL_MAGIC {
            return Err(ColourModelError::BadMagic {
                found: magic,
                expected: MODEL_MAGIC,
            });
        }
        let version = u16::from_le_bytes(r.array()?);
        if version != MODEL_FORMAT_VERSION {
            return Err(ColourModelError::UnsupportedVersion {
                found: version,
                supported: MODEL_FORMAT_VERSION,
            });
        }
        let bins = u16::from_le_bytes(r.array()?);
        let passes = u32::from_le_bytes(r.array()?);
        let alpha = f64::from_le_bytes(r.array()?);
        let [flag] = r.array()?;
        let prior_value = f64::from_le_bytes(r.array()?);
        let fg_len = r.sparse_len()?;
        let fg_entries = r.take(fg_len * SPARSE_ENTRY_BYTES)?;
        let bg_len = r.sparse_len()?;
        let bg_entries = r.take(bg_len * SPARSE_ENTRY_BYTES)?;
        let body_end = r.pos;
        let stored = u32::from_le_bytes(r.array()?);
        if r.pos < bytes.len() {
            return Err(ColourModelError::TrailingBytes {
                extra: bytes.len() - r.pos,
            });
        }
        let computed = crc32fast::hash(&bytes[..body_end]);
        if stored != computed {
            return Err(ColourModelError::Checksum { stored, computed });
        }
        // the bytes are as written: now check the values make sense
        let invalid = |what: String| ColourModelError::Invalid(what);
        let foreground = sparse_histogram(u32::from(bins), fg_entries)
            .map_err(|e| invalid(format!("foreground histogram: {e}")))?;
        let background = sparse_histogram(u32::from(bins), bg_entries)
            .map_err(|e| invalid(format!("background histogram: {e}")))?;
        let mut model = Self::from_histograms(foreground, background)?;
        model.smoothing_passes = passes;
        model.set_alpha(alpha).map_err(|e| invalid(e.to_string()))?;
        let prior = match flag {
            PRIOR_FLAG_EMPIRICAL => Prior::Empirical,
            PRIOR_FLAG_FIXED => Prior::Foreground(prior_value),
            other => return Err(invalid(format!("unknown prior kind {other}"))),
        };
        model.set_prior(prior).map_err(|e| invalid(e.to_string()))?;
        Ok(model)
    }

    /// Writes the model atomically: to a temporary file beside `path`, then renamed
    /// over it, so a reader never sees half a model.
    pub fn save(&self, path: &Path) -> Result<(), ColourModelError> {
        let io = |source| ColourModelError::Io {
            action: "writing",
            path: path.to_path_buf(),
            source,
        };
        let file_name = path
            .file_name()
            .ok_or_else(|| io(std::io::Error::other("the path names no file")))?;
        // same directory, so the rename stays on one file system and is atomic
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(file_name);
        tmp_name.push(format!(".tmp{}", std::process::id()));
        let tmp = path.with_file_name(tmp_name);
        let written = std::fs::File::create(&tmp).and_then(|mut f| {
            f.write_all(&self.to_bytes())?;
            f.sync_all()
        });
        if let Err(e) = written.and_then(|()| std::fs::rename(&tmp, path)) {
            // best effort: the temporary file is useless now
            let _ = std::fs::remove_file(&tmp);
            return Err(io(e));
        }
        Ok(())
    }

    /// Reads and checks a model file.
    pub fn load(path: &Path) -> Result<Self, ColourModelError> {
        let bytes = std::fs::read(path).map_err(|source| ColourModelError::Io {
            action: "reading",
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes)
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

/// Bytes of one sparse histogram entry: cell (u32) and count (u64).
const SPARSE_ENTRY_BYTES: usize = 12;

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], ColourModelError> {
        let end = self.pos.saturating_add(n);
        match self.bytes.get(self.pos..end) {
            Some(s) => {
                self.pos = end;
                Ok(s)
            }
            // the checksum's 4 bytes are still to come after whatever is missing
            None => Err(ColourModelError::Truncated {
                expected: end.saturating_add(4),
                found: self.bytes.len(),
            }),
        }
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], ColourModelError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    fn sparse_len(&mut self) -> Result<usize, ColourModelError> {
        Ok(u32::from_le_bytes(self.array()?) as usize)
    }
}

fn sparse_histogram(bins: u32, entries: &[u8]) -> Result<ColourHistogram, String> {
    let mut h = ColourHistogram::new(bins).map_err(|e| e.to_string())?;
    let mut previous: Option<usize> = None;
    for entry in entries.chunks_exact(SPARSE_ENTRY_BYTES) {
        let (cell, count) = entry.split_at(4);
        let cell = u32::from_le_bytes(cell.try_into().map_err(|_| "short entry")?) as usize;
        let count = u64::from_le_bytes(count.try_into().map_err(|_| "short entry")?);
        if previous.is_some_and(|p| cell <= p) {
            return Err(format!("cells out of order at cell {cell}"));
        }
        match h.counts.get_mut(cell) {
            Some(slot) => *slot = count,
            None => {
                return Err(format!("cell {cell} is outside {} cells", h.cell_count()));
            }
        }
        previous = Some(cell);
    }
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn two_colour_model() -> ColourModel {
        let mut m = ColourModel::new(32).unwrap();
        for _ in 0..100 {
            m.add_pixel(200, 120, 100, true);
            m.add_pixel(20, 40, 160, false);
        }
        m
    }

    #[test]
    fn separates_trained_colours_and_ties_go_to_background() {
        let m = two_colour_model();
        let t = m.decision_table();
        assert!(t.is_foreground(200, 120, 100));
        assert!(!t.is_foreground(20, 40, 160));
        // a colour far from both sees only alpha in both classes: a tie, so background
        assert!(!t.is_foreground(0, 255, 0));
    }

    #[test]
    fn smoothing_spreads_mass_to_neighbours_and_loses_it_at_the_border() {
        let mut h = ColourHistogram::new(4).unwrap();
        h.add(0, 0, 0); // corner cell
        let s = h.smoothed(1);
        // corner keeps 0.5³, each axis neighbour gets 0.25·0.5·0.5
        assert_eq!(s[0], 0.125);
        assert_eq!(s[1], 0.0625);
        assert_eq!(s[4], 0.0625);
        assert_eq!(s[16], 0.0625);
        let total: f64 = s.iter().sum();
        assert!((total - 0.75f64.powi(3)).abs() < 1e-12);
        // inside the cube the kernel keeps the mass
        let mut inner = ColourHistogram::new(8).unwrap();
        inner.add(128, 128, 128);
        let t: f64 = inner.smoothed(1).iter().sum();
        assert!((t - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rectangles_train_their_pixels_only() {
        let (w, h) = (10u32, 6u32);
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        for y in 0..h {
            for x in 0..w {
                let i = ((y * w + x) * 3) as usize;
                rgb[i] = if x < 5 { 220 } else { 10 };
            }
        }
        let mut m = ColourModel::new(32).unwrap();
        let fg = PixelBox {
            x: 0,
            y: 0,
            width: 5,
            height: 6,
        };
        let bg = PixelBox {
            x: 5,
            y: 2,
            width: 5,
            height: 2,
        };
        m.train_rects(w, h, &rgb, &[fg], &[bg]).unwrap();
        assert_eq!(m.foreground().total(), 30);
        assert_eq!(m.background().total(), 10);
        assert_eq!(m.foreground().counts()[m.foreground().index(220, 0, 0)], 30);
        let outside = PixelBox {
            x: 8,
            y: 0,
            width: 5,
            height: 1,
        };
        let err = m.train_rects(w, h, &rgb, &[outside], &[]).unwrap_err();
        assert!(
            err.to_string().contains("not inside the 10x6 frame"),
            "{err}"
        );
    }

    #[test]
    fn centre_rect_is_centred() {
        let r = centre_rect(720, 480, 0.5);
        assert_eq!((r.x, r.y, r.width, r.height), (180, 120, 360, 240));
    }

    #[test]
    fn masked_training_checks_sizes() {
        let mut m = ColourModel::new(32).unwrap();
        let err = m.train_masked(2, 2, &[0; 12], &[true; 3]).unwrap_err();
        assert!(err.to_string().contains("needs 4 values, found 3"), "{err}");
        let err = m.train_masked(2, 2, &[0; 11], &[true; 4]).unwrap_err();
        assert!(
            err.to_string().contains("needs 12 bytes, found 11"),
            "{err}"
        );
        m.train_masked(2, 1, &[1, 2, 3, 200, 100, 90], &[false, true])
            .unwrap();
        assert_eq!(m.foreground().total(), 1);
        assert_eq!(m.background().total(), 1);
    }

    #[test]
    fn file_round_trip_keeps_everything() {
        let mut m = two_colour_model();
        m.set_smoothing_passes(3);
        m.set_alpha(0.25).unwrap();
        m.set_prior(Prior::Foreground(0.3)).unwrap();
        let back = ColourModel::from_bytes(&m.to_bytes()).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.decision_table(), m.decision_table());
    }

    #[test]
    fn save_and_load_through_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir
            .path()
            .join(model_file_name(CameraId::Left, ColourClass::Hand));
        assert!(path.ends_with("left-hand.rcm"));
        let m = two_colour_model();
        m.save(&path).unwrap();
        assert_eq!(ColourModel::load(&path).unwrap(), m);
        let missing = ColourModel::load(&dir.path().join("none.rcm")).unwrap_err();
        assert!(missing.to_string().contains("none.rcm"), "{missing}");
    }

    #[test]
    fn truncated_file_is_refused_at_every_length() {
        let bytes = two_colour_model().to_bytes();
        for len in 0..bytes.len() {
            let err = ColourModel::from_bytes(&bytes[..len]).unwrap_err();
            assert!(
                matches!(err, ColourModelError::Truncated { found, .. } if found == len),
                "length {len}: {err}"
            );
        }
    }

    #[test]
    fn corrupt_file_is_refused_by_its_checksum() {
        let mut bytes = two_colour_model().to_bytes();
        let last_count = bytes.len() - 6;
        bytes[last_count] ^= 0x10;
        let err = ColourModel::from_bytes(&bytes).unwrap_err();
        assert!(matches!(err, ColourModelError::Checksum { .. }), "{err}");
        assert!(err.to_string().contains("corrupt"));
    }

    #[test]
    fn wrong_magic_and_version_are_named() {
        let good = two_colour_model().to_bytes();
        let mut magic = good.clone();
        magic[0] = b'X';
        let err = ColourModel::from_bytes(&magic).unwrap_err();
        assert!(
            err.to_string().contains("not a ripley colour model"),
            "{err}"
        );
        let mut version = good.clone();
        version[8] = 9;
        let err = ColourModel::from_bytes(&version).unwrap_err();
        assert!(
            matches!(
                err,
                ColourModelError::UnsupportedVersion {
                    found: 9,
                    supported: 1
                }
            ),
            "{err}"
        );
        let mut trailing = good;
        trailing.push(0);
        let err = ColourModel::from_bytes(&trailing).unwrap_err();
        assert!(
            matches!(err, ColourModelError::TrailingBytes { extra: 1 }),
            "{err}"
        );
    }

    #[test]
    fn invalid_values_behind_a_good_checksum_are_named() {
        let mut m = two_colour_model();
        m.set_prior(Prior::Foreground(0.5)).unwrap();
        let mut bytes = m.to_bytes();
        // prior value lives at 8+2+2+4+8+1 = 25
        bytes[25..33].copy_from_slice(&1.5f64.to_le_bytes());
        let n = bytes.len() - 4;
        let crc = crc32fast::hash(&bytes[..n]);
        bytes[n..].copy_from_slice(&crc.to_le_bytes());
        let err = ColourModel::from_bytes(&bytes).unwrap_err();
        assert!(
            err.to_string().contains("prior must be strictly between"),
            "{err}"
        );
    }

    #[test]
    fn bad_settings_are_refused() {
        let mut m = ColourModel::new(32).unwrap();
        assert!(m.set_prior(Prior::Foreground(0.0)).is_err());
        assert!(m.set_alpha(f64::NAN).is_err());
        assert!(ColourModel::new(24).is_err());
    }

    /// A small histogram pair from a seed, for the properties.
    fn sparse_model(bins: u32, pixels: &[(u8, u8, u8, bool)]) -> ColourModel {
        let mut m = ColourModel::new(bins).unwrap();
        for &(r, g, b, fg) in pixels {
            m.add_pixel(r, g, b, fg);
        }
        m
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        /// Every cell of the table is the Bayes rule applied to the histograms it came
        /// from, computed here independently (direct sums, no smoothing).
        #[test]
        fn table_agrees_with_its_histograms(
            pixels in prop::collection::vec((any::<u8>(), any::<u8>(), any::<u8>(), any::<bool>()), 1..300),
            alpha in 0.01f64..4.0,
            prior in 0.05f64..0.95,
        ) {
            let mut m = sparse_model(16, &pixels);
            m.set_smoothing_passes(0);
            m.set_alpha(alpha).unwrap();
            m.set_prior(Prior::Foreground(prior)).unwrap();
            let t = m.decision_table();
            let cells = 16f64 * 16.0 * 16.0;
            let nf = m.foreground().total() as f64;
            let nb = m.background().total() as f64;
            for &(r, g, b, _) in &pixels {
                let i = t.index(r, g, b);
                let pf = (m.foreground().counts()[i] as f64 + alpha) / (nf + alpha * cells);
                let pb = (m.background().counts()[i] as f64 + alpha) / (nb + alpha * cells);
                prop_assert_eq!(t.is_foreground(r, g, b), pf * prior > pb * (1.0 - prior));
            }
        }

        /// With smoothing, a colour seen only as foreground is foreground and one seen
        /// only as background is background, whatever the smoothing amount, when the
        /// two colours are far apart and the prior is even.
        #[test]
        fn pure_cells_keep_their_class_under_smoothing(
            passes in 0u32..6,
            n in 5usize..200,
        ) {
            let mut pixels = vec![(230u8, 140u8, 120u8, true); n];
            pixels.extend(std::iter::repeat_n((10u8, 30u8, 200u8, false), n));
            let mut m = sparse_model(32, &pixels);
            m.set_smoothing_passes(passes);
            let t = m.decision_table();
            prop_assert!(t.is_foreground(230, 140, 120));
            prop_assert!(!t.is_foreground(10, 30, 200));
        }

        /// Any model survives the file format unchanged.
        #[test]
        fn any_model_round_trips(
            pixels in prop::collection::vec((any::<u8>(), any::<u8>(), any::<u8>(), any::<bool>()), 0..200),
            passes in 0u32..10,
        ) {
            let mut m = sparse_model(8, &pixels);
            m.set_smoothing_passes(passes);
            prop_assert_eq!(ColourModel::from_bytes(&m.to_bytes()).unwrap(), m);
        }
    }
}
