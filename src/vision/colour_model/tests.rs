use super::*;
use crate::frame::CameraId;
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
            matches!(err, ColourModelError::File(ModelFileError::Truncated { found, .. }) if found == len),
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
    assert!(
        matches!(err, ColourModelError::File(ModelFileError::Checksum { .. })),
        "{err}"
    );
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
            ColourModelError::File(ModelFileError::UnsupportedVersion {
                found: 9,
                supported: 1
            })
        ),
        "{err}"
    );
    let mut trailing = good;
    trailing.push(0);
    let err = ColourModel::from_bytes(&trailing).unwrap_err();
    assert!(
        matches!(
            err,
            ColourModelError::File(ModelFileError::TrailingBytes { extra: 1 })
        ),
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
    reseal(&mut bytes);
    let err = ColourModel::from_bytes(&bytes).unwrap_err();
    assert!(
        err.to_string().contains("prior must be strictly between"),
        "{err}"
    );
    assert!(
        matches!(&err, ColourModelError::File(ModelFileError::BadSetting(e))
            if matches!(**e, ColourModelError::BadPrior(p) if p == 1.5)),
        "{err:?}"
    );
}

/// Rewrites the checksum after `bytes` were changed, as a file written so would have it.
fn reseal(bytes: &mut [u8]) {
    let n = bytes.len() - 4;
    let crc = crc32fast::hash(&bytes[..n]);
    bytes[n..].copy_from_slice(&crc.to_le_bytes());
}

#[test]
fn histogram_cells_behind_a_good_checksum_are_checked() {
    let mut m = ColourModel::new(32).unwrap();
    m.add_pixel(0, 0, 0, true);
    m.add_pixel(255, 255, 255, true);
    let good = m.to_bytes();
    // Foreground entries start after the header (33 bytes) and their count (4).
    let first_cell = 37;
    let second_cell = first_cell + 12;
    let cells = 32 * 32 * 32;

    let mut swapped = good.clone();
    let (a, b) = (
        good[first_cell..first_cell + 4].to_vec(),
        good[second_cell..second_cell + 4].to_vec(),
    );
    swapped[first_cell..first_cell + 4].copy_from_slice(&b);
    swapped[second_cell..second_cell + 4].copy_from_slice(&a);
    reseal(&mut swapped);
    let err = ColourModel::from_bytes(&swapped).unwrap_err();
    assert!(
        matches!(
            err,
            ColourModelError::File(ModelFileError::CellsOutOfOrder {
                histogram: "foreground",
                cell: 0
            })
        ),
        "{err:?}"
    );

    let mut outside = good;
    outside[second_cell..second_cell + 4].copy_from_slice(&(cells as u32).to_le_bytes());
    reseal(&mut outside);
    let err = ColourModel::from_bytes(&outside).unwrap_err();
    assert!(
        matches!(err, ColourModelError::File(ModelFileError::CellOutside { histogram: "foreground", cell, cells: c }) if cell == cells && c == cells),
        "{err:?}"
    );
    assert!(err.to_string().contains("outside 32768 cells"), "{err}");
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
