//! The `.rcm` model file: a small versioned binary format (see
//! [`ColourModel::to_bytes`]), checked on load and written atomically.

use super::{ColourClass, ColourHistogram, ColourModel, ColourModelError, Prior};
use crate::frame::CameraId;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// File name extension of model files ("ripley colour model").
pub const MODEL_FILE_EXTENSION: &str = "rcm";

/// First bytes of every model file.
pub const MODEL_MAGIC: [u8; 8] = *b"RIPLEYCM";
/// The model file format this code writes and reads.
pub const MODEL_FORMAT_VERSION: u16 = 1;

/// Prior flag byte in the file: the prior is the training ratio.
const PRIOR_FLAG_EMPIRICAL: u8 = 0;
/// Prior flag byte in the file: the prior is the stored value.
const PRIOR_FLAG_FIXED: u8 = 1;

/// Bytes of one sparse histogram entry: cell (u32) and count (u64).
const SPARSE_ENTRY_BYTES: usize = 12;

/// A model file that cannot be read, written or trusted.
#[derive(Debug, Error)]
pub enum ModelFileError {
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
    /// A histogram's cells not in increasing order (the checksum matched, so it was
    /// written so).
    #[error("model file is invalid: {histogram} histogram: cells out of order at cell {cell}")]
    CellsOutOfOrder {
        /// `foreground` or `background`.
        histogram: &'static str,
        /// The first cell out of order.
        cell: usize,
    },
    /// A histogram cell past the end of the colour cube.
    #[error("model file is invalid: {histogram} histogram: cell {cell} is outside {cells} cells")]
    CellOutside {
        /// `foreground` or `background`.
        histogram: &'static str,
        /// The cell.
        cell: usize,
        /// Cells of the cube (`bins³`).
        cells: usize,
    },
    /// A prior kind byte other than empirical (0) or fixed (1).
    #[error("model file is invalid: unknown prior kind {0}")]
    UnknownPriorKind(u8),
    /// A setting the model refuses (bins, alpha, prior).
    #[error("model file is invalid: {0}")]
    BadSetting(#[source] Box<ColourModelError>),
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

impl ColourModel {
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
        Ok(parse(bytes)?)
    }

    /// Writes the model atomically: to a temporary file beside `path`, then renamed
    /// over it, so a reader never sees half a model.
    pub fn save(&self, path: &Path) -> Result<(), ColourModelError> {
        let io = |source| ModelFileError::Io {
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
            return Err(io(e).into());
        }
        Ok(())
    }

    /// Reads and checks a model file.
    pub fn load(path: &Path) -> Result<Self, ColourModelError> {
        let bytes = std::fs::read(path).map_err(|source| ModelFileError::Io {
            action: "reading",
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes)
    }
}

fn parse(bytes: &[u8]) -> Result<ColourModel, ModelFileError> {
    let mut r = Reader { bytes, pos: 0 };
    let magic: [u8; 8] = r.array()?;
    if magic != MODEL_MAGIC {
        return Err(ModelFileError::BadMagic {
            found: magic,
            expected: MODEL_MAGIC,
        });
    }
    let version = u16::from_le_bytes(r.array()?);
    if version != MODEL_FORMAT_VERSION {
        return Err(ModelFileError::UnsupportedVersion {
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
        return Err(ModelFileError::TrailingBytes {
            extra: bytes.len() - r.pos,
        });
    }
    let computed = crc32fast::hash(&bytes[..body_end]);
    if stored != computed {
        return Err(ModelFileError::Checksum { stored, computed });
    }
    // the bytes are as written: now check the values make sense
    let refused = |e: ColourModelError| ModelFileError::BadSetting(Box::new(e));
    let foreground = sparse_histogram(u32::from(bins), "foreground", fg_entries)?;
    let background = sparse_histogram(u32::from(bins), "background", bg_entries)?;
    let mut model = ColourModel::from_histograms(foreground, background).map_err(refused)?;
    model.smoothing_passes = passes;
    model.set_alpha(alpha).map_err(refused)?;
    let prior = match flag {
        PRIOR_FLAG_EMPIRICAL => Prior::Empirical,
        PRIOR_FLAG_FIXED => Prior::Foreground(prior_value),
        other => return Err(ModelFileError::UnknownPriorKind(other)),
    };
    model.set_prior(prior).map_err(refused)?;
    Ok(model)
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], ModelFileError> {
        let end = self.pos.saturating_add(n);
        match self.bytes.get(self.pos..end) {
            Some(s) => {
                self.pos = end;
                Ok(s)
            }
            // the checksum's 4 bytes are still to come after whatever is missing
            None => Err(ModelFileError::Truncated {
                expected: end.saturating_add(4),
                found: self.bytes.len(),
            }),
        }
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], ModelFileError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    fn sparse_len(&mut self) -> Result<usize, ModelFileError> {
        Ok(u32::from_le_bytes(self.array()?) as usize)
    }
}

/// A histogram from its sparse entries (`entries` holds whole entries: the reader took
/// a multiple of [`SPARSE_ENTRY_BYTES`]).
fn sparse_histogram(
    bins: u32,
    histogram: &'static str,
    entries: &[u8],
) -> Result<ColourHistogram, ModelFileError> {
    let mut h = ColourHistogram::new(bins).map_err(|e| ModelFileError::BadSetting(Box::new(e)))?;
    let mut previous: Option<usize> = None;
    let mut r = Reader {
        bytes: entries,
        pos: 0,
    };
    while r.pos < entries.len() {
        let cell = u32::from_le_bytes(r.array()?) as usize;
        let count = u64::from_le_bytes(r.array()?);
        if previous.is_some_and(|p| cell <= p) {
            return Err(ModelFileError::CellsOutOfOrder { histogram, cell });
        }
        let cells = h.cell_count();
        match h.counts.get_mut(cell) {
            Some(slot) => *slot = count,
            None => {
                return Err(ModelFileError::CellOutside {
                    histogram,
                    cell,
                    cells,
                });
            }
        }
        previous = Some(cell);
    }
    Ok(h)
}
