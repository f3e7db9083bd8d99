//! Labelled colour data on disk: image + mask pairs in two folders, paired by file
//! stem, and the UCI skin pixel list (`B G R label`, label 1 = skin).
//!
//! Every failure names the file it is about.

use regex::Regex;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// File name extensions read as images or masks (case-insensitive).
pub const IMAGE_EXTENSIONS: [&str; 4] = ["png", "jpg", "jpeg", "bmp"];
/// UCI label of a skin pixel.
pub const UCI_SKIN_LABEL: u8 = 1;
/// UCI label of a non-skin pixel.
pub const UCI_NON_SKIN_LABEL: u8 = 2;

/// Errors of reading datasets.
#[derive(Debug, Error)]
pub enum DatasetError {
    /// A folder could not be listed.
    #[error("cannot list folder {path}: {source}")]
    ListDir {
        /// The folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// An image without a mask or a mask without an image.
    #[error("{path} has no {missing} with the same stem in {folder}")]
    MissingPair {
        /// The file that has no partner.
        path: PathBuf,
        /// "mask" or "image".
        missing: &'static str,
        /// Where the partner was looked for.
        folder: PathBuf,
    },
    /// Two files of one folder share a stem.
    #[error("{first} and {second} have the same stem")]
    DuplicateStem {
        /// One file.
        first: PathBuf,
        /// The other.
        second: PathBuf,
    },
    /// No pairs (after selection).
    #[error("no image/mask pairs found in {images} and {masks}{filter}")]
    Empty {
        /// Image folder.
        images: PathBuf,
        /// Mask folder.
        masks: PathBuf,
        /// Describes the selection, if any.
        filter: String,
    },
    /// An image that cannot be decoded.
    #[error("cannot read image {path}: {source}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: image::ImageError,
    },
    /// Image and mask of different sizes.
    #[error("mask {mask} is {mask_w}x{mask_h} but its image {image} is {image_w}x{image_h}")]
    SizeMismatch {
        /// The image file.
        image: PathBuf,
        /// The mask file.
        mask: PathBuf,
        /// Image width.
        image_w: u32,
        /// Image height.
        image_h: u32,
        /// Mask width.
        mask_w: u32,
        /// Mask height.
        mask_h: u32,
    },
    /// A file that cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A malformed line of a pixel list.
    #[error("{path}:{line}: {problem}")]
    PixelLine {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        problem: String,
    },
    /// A `--split-by` pattern without a capture group matching a stem.
    #[error("stem {stem} does not match the group pattern {pattern}")]
    NoGroup {
        /// The file stem.
        stem: String,
        /// The pattern.
        pattern: String,
    },
}

/// An image file and its mask file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PairPaths {
    /// The common file stem.
    pub stem: String,
    /// The image.
    pub image: PathBuf,
    /// The mask.
    pub mask: PathBuf,
}

/// A decoded image with its per-pixel truth.
#[derive(Clone, Debug)]
pub struct LabelledImage {
    /// The file stem.
    pub stem: String,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Row-major RGB8.
    pub rgb: Vec<u8>,
    /// Row-major truth, `true` = foreground.
    pub mask: Vec<bool>,
}

/// A labelled pixel of a pixel list.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LabelledPixel {
    /// Red.
    pub r: u8,
    /// Green.
    pub g: u8,
    /// Blue.
    pub b: u8,
    /// Skin (foreground)?
    pub is_foreground: bool,
}

fn image_files(dir: &Path) -> Result<BTreeMap<String, PathBuf>, DatasetError> {
    let list_err = |source| DatasetError::ListDir {
        path: dir.to_path_buf(),
        source,
    };
    let mut files = BTreeMap::new();
    for entry in std::fs::read_dir(dir).map_err(list_err)? {
        let path = entry.map_err(list_err)?.path();
        let is_image = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()));
        let stem = path.file_stem().and_then(|s| s.to_str()).map(str::to_owned);
        if let (true, Some(stem)) = (is_image && path.is_file(), stem)
            && let Some(first) = files.insert(stem, path.clone())
        {
            return Err(DatasetError::DuplicateStem {
                first,
                second: path,
            });
        }
    }
    Ok(files)
}

/// Pairs the images of `images` with the masks of `masks` by file stem, sorted by
/// stem; with `select`, only stems it matches. Any unpaired file is an error.
pub fn find_pairs(
    images: &Path,
    masks: &Path,
    select: Option<&Regex>,
) -> Result<Vec<PairPaths>, DatasetError> {
    let keep = |stem: &str| select.is_none_or(|re| re.is_match(stem));
    let image_files = image_files(images)?;
    let mut mask_files = image_files_filtered(masks, &keep)?;
    let mut pairs = Vec::new();
    for (stem, image) in image_files.into_iter().filter(|(s, _)| keep(s)) {
        match mask_files.remove(&stem) {
            Some(mask) => pairs.push(PairPaths { stem, image, mask }),
            None => {
                return Err(DatasetError::MissingPair {
                    path: image,
                    missing: "mask",
                    folder: masks.to_path_buf(),
                });
            }
        }
    }
    if let Some((_, mask)) = mask_files.into_iter().next() {
        return Err(DatasetError::MissingPair {
            path: mask,
            missing: "image",
            folder: images.to_path_buf(),
        });
    }
    if pairs.is_empty() {
        return Err(DatasetError::Empty {
            images: images.to_path_buf(),
            masks: masks.to_path_buf(),
            filter: select
                .map(|re| format!(" with stems matching {re}"))
                .unwrap_or_default(),
        });
    }
    Ok(pairs)
}

fn image_files_filtered(
    dir: &Path,
    keep: &dyn Fn(&str) -> bool,
) -> Result<BTreeMap<String, PathBuf>, DatasetError> {
    let mut files = image_files(dir)?;
    files.retain(|stem, _| keep(stem));
    Ok(files)
}

fn decode(path: &Path) -> Result<image::DynamicImage, DatasetError> {
    image::ImageReader::open(path)
        .map_err(|source| DatasetError::Read {
            path: path.to_path_buf(),
            source,
        })?
        .with_guessed_format()
        .map_err(|source| DatasetError::Read {
            path: path.to_path_buf(),
            source,
        })?
        .decode()
        .map_err(|source| DatasetError::Decode {
            path: path.to_path_buf(),
            source,
        })
}

/// Decodes a pair. Mask pixels that are non-zero (any channel, as luma) are
/// foreground, or, with `invert_masks`, the zero ones (HGR1 marks skin black).
pub fn load_pair(pair: &PairPaths, invert_masks: bool) -> Result<LabelledImage, DatasetError> {
    let image = decode(&pair.image)?.to_rgb8();
    let mask = decode(&pair.mask)?.to_luma8();
    if image.dimensions() != mask.dimensions() {
        return Err(DatasetError::SizeMismatch {
            image: pair.image.clone(),
            mask: pair.mask.clone(),
            image_w: image.width(),
            image_h: image.height(),
            mask_w: mask.width(),
            mask_h: mask.height(),
        });
    }
    let (width, height) = image.dimensions();
    let mask = mask
        .into_raw()
        .into_iter()
        .map(|v| (v != 0) != invert_masks)
        .collect();
    Ok(LabelledImage {
        stem: pair.stem.clone(),
        width,
        height,
        rgb: image.into_raw(),
        mask,
    })
}

/// Reads a UCI skin pixel list: one `B G R label` line each (tabs or spaces, CRLF or
/// LF), label 1 = skin, 2 = non-skin. Blank lines are skipped.
pub fn load_uci_pixels(path: &Path) -> Result<Vec<LabelledPixel>, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|source| DatasetError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mut pixels = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line_err = |problem: String| DatasetError::PixelLine {
            path: path.to_path_buf(),
            line: n + 1,
            problem,
        };
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        let [b, g, r, label] = fields[..] else {
            return Err(line_err(format!(
                "expected 4 fields (B G R label), found {}",
                fields.len()
            )));
        };
        let byte = |name: &str, v: &str| {
            v.parse::<u8>()
                .map_err(|_| line_err(format!("{name} must be 0..=255, found {v:?}")))
        };
        let (b, g, r) = (byte("B", b)?, byte("G", g)?, byte("R", r)?);
        let is_foreground = match label.parse::<u8>() {
            Ok(UCI_SKIN_LABEL) => true,
            Ok(UCI_NON_SKIN_LABEL) => false,
            _ => {
                return Err(line_err(format!(
                    "label must be {UCI_SKIN_LABEL} (skin) or {UCI_NON_SKIN_LABEL} (non-skin), found {label:?}"
                )));
            }
        };
        pixels.push(LabelledPixel {
            r,
            g,
            b,
            is_foreground,
        });
    }
    Ok(pixels)
}

/// Splits pairs into (train, held out) with whole groups on one side: the group of a
/// stem is the first capture group of `group_pattern` (e.g. `_(id\d+)_` for HGR1's
/// subjects), or the whole stem when there is no pattern. Groups are sorted and about
/// `holdout_fraction` of them, evenly spaced, are held out (at least one of each side
/// when there are two or more groups). Deterministic: no random state.
pub fn split_by_group(
    pairs: &[PairPaths],
    group_pattern: Option<&Regex>,
    holdout_fraction: f64,
) -> Result<(Vec<PairPaths>, Vec<PairPaths>), DatasetError> {
    let mut group_of = Vec::with_capacity(pairs.len());
    for p in pairs {
        let group = match group_pattern {
            None => p.stem.clone(),
            Some(re) => re
                .captures(&p.stem)
                .and_then(|c| c.get(1).or_else(|| c.get(0)))
                .map(|m| m.as_str().to_owned())
                .ok_or_else(|| DatasetError::NoGroup {
                    stem: p.stem.clone(),
                    pattern: re.to_string(),
                })?,
        };
        group_of.push(group);
    }
    let mut groups: Vec<&String> = group_of.iter().collect();
    groups.sort();
    groups.dedup();
    let n = groups.len();
    let wanted = (holdout_fraction.clamp(0.0, 1.0) * n as f64).round() as usize;
    let held_count = if n >= 2 {
        wanted.clamp(1, n - 1)
    } else {
        wanted.min(n)
    };
    // evenly spaced picks: group i is held out when ⌊(i+1)·k/n⌋ steps up
    let held: Vec<&String> = (0..n)
        .filter(|&i| (i + 1) * held_count / n > i * held_count / n)
        .map(|i| groups[i])
        .collect();
    let (mut train, mut test) = (Vec::new(), Vec::new());
    for (p, g) in pairs.iter().zip(&group_of) {
        if held.contains(&g) {
            test.push(p.clone());
        } else {
            train.push(p.clone());
        }
    }
    Ok((train, test))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_png(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 3]) {
        image::RgbImage::from_fn(w, h, |x, y| image::Rgb(f(x, y)))
            .save(path)
            .unwrap();
    }

    fn write_mask(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> bool) {
        image::GrayImage::from_fn(w, h, |x, y| image::Luma([if f(x, y) { 255 } else { 0 }]))
            .save(path)
            .unwrap();
    }

    fn folders() -> (tempfile::TempDir, PathBuf, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let (i, m) = (dir.path().join("images"), dir.path().join("masks"));
        std::fs::create_dir(&i).unwrap();
        std::fs::create_dir(&m).unwrap();
        (dir, i, m)
    }

    #[test]
    fn pairs_by_stem_across_extensions_and_reads_masks_both_ways() {
        let (_d, i, m) = folders();
        write_png(&i.join("a.PNG"), 4, 2, |x, _| [x as u8 * 60, 0, 0]);
        write_mask(&m.join("a.bmp"), 4, 2, |x, _| x < 1);
        std::fs::write(i.join("notes.txt"), "ignored").unwrap();
        let pairs = find_pairs(&i, &m, None).unwrap();
        assert_eq!(pairs.len(), 1);
        assert_eq!(pairs[0].stem, "a");
        let img = load_pair(&pairs[0], false).unwrap();
        assert_eq!((img.width, img.height), (4, 2));
        assert_eq!(img.mask.iter().filter(|&&v| v).count(), 2);
        assert_eq!(&img.rgb[3..6], &[60, 0, 0]);
        let inverted = load_pair(&pairs[0], true).unwrap();
        assert_eq!(inverted.mask.iter().filter(|&&v| v).count(), 6);
    }

    #[test]
    fn unpaired_files_and_size_mismatches_name_the_file() {
        let (_d, i, m) = folders();
        write_png(&i.join("a.png"), 4, 2, |_, _| [0, 0, 0]);
        let err = find_pairs(&i, &m, None).unwrap_err();
        assert!(err.to_string().contains("a.png has no mask"), "{err}");
        write_mask(&m.join("a.png"), 3, 2, |_, _| true);
        write_mask(&m.join("b.png"), 3, 2, |_, _| true);
        let err = find_pairs(&i, &m, None).unwrap_err();
        assert!(err.to_string().contains("b.png has no image"), "{err}");
        std::fs::remove_file(m.join("b.png")).unwrap();
        let pairs = find_pairs(&i, &m, None).unwrap();
        let err = load_pair(&pairs[0], false).unwrap_err();
        assert!(err.to_string().contains("is 3x2 but its image"), "{err}");
        std::fs::write(i.join("a.png"), b"not a png").unwrap();
        let err = load_pair(&pairs[0], false).unwrap_err();
        assert!(err.to_string().contains("a.png"), "{err}");
    }

    #[test]
    fn selection_and_empty_results() {
        let (_d, i, m) = folders();
        for s in ["x_id01_1", "x_id02_1"] {
            write_png(&i.join(format!("{s}.png")), 1, 1, |_, _| [0, 0, 0]);
            write_mask(&m.join(format!("{s}.png")), 1, 1, |_, _| true);
        }
        let re = Regex::new("id02").unwrap();
        let pairs = find_pairs(&i, &m, Some(&re)).unwrap();
        assert_eq!(pairs.len(), 1);
        let none = Regex::new("id09").unwrap();
        let err = find_pairs(&i, &m, Some(&none)).unwrap_err();
        assert!(err.to_string().contains("matching id09"), "{err}");
    }

    #[test]
    fn group_split_keeps_each_group_on_one_side() {
        let pairs: Vec<PairPaths> = (1..=10)
            .flat_map(|subject| {
                (0..3).map(move |g| PairPaths {
                    stem: format!("{g}_P_hgr1_id{subject:02}_1"),
                    image: PathBuf::new(),
                    mask: PathBuf::new(),
                })
            })
            .collect();
        let re = Regex::new(r"_(id\d+)_").unwrap();
        let (train, test) = split_by_group(&pairs, Some(&re), 0.3).unwrap();
        assert_eq!(test.len(), 9);
        assert_eq!(train.len(), 21);
        let subject = |p: &PairPaths| p.stem[9..13].to_owned();
        for t in &test {
            assert!(train.iter().all(|r| subject(r) != subject(t)));
        }
        let bad = Regex::new("nomatch(x)").unwrap();
        assert!(split_by_group(&pairs, Some(&bad), 0.3).is_err());
    }

    #[test]
    fn uci_lines_parse_and_bad_lines_are_located() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("uci.txt");
        std::fs::write(&p, "74\t85\t123\t1\r\n\r\n10 20 30 2\n").unwrap();
        let px = load_uci_pixels(&p).unwrap();
        assert_eq!(
            px,
            vec![
                LabelledPixel {
                    r: 123,
                    g: 85,
                    b: 74,
                    is_foreground: true
                },
                LabelledPixel {
                    r: 30,
                    g: 20,
                    b: 10,
                    is_foreground: false
                },
            ]
        );
        std::fs::write(&p, "1 2 3 1\n1 2 300 1\n").unwrap();
        let err = load_uci_pixels(&p).unwrap_err();
        assert!(
            err.to_string().contains("uci.txt:2: R must be 0..=255"),
            "{err}"
        );
        std::fs::write(&p, "1 2 3 7\n").unwrap();
        assert!(
            load_uci_pixels(&p)
                .unwrap_err()
                .to_string()
                .contains("label must be")
        );
    }
}
