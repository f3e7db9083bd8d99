//! The fixed skin threshold users know: Chai & Ngan's YCrCb box
//! (133 ≤ Cr ≤ 173, 77 ≤ Cb ≤ 127), as a [`DecisionTable`] so that it runs through the
//! same segmenter and evaluation as a trained model.

use crate::vision::decision_table::{DecisionTable, DecisionTableError};
use std::ops::RangeInclusive;

/// Cr range of skin (Chai & Ngan 1999).
pub const SKIN_CR: RangeInclusive<f64> = 133.0..=173.0;
/// Cb range of skin (Chai & Ngan 1999).
pub const SKIN_CB: RangeInclusive<f64> = 77.0..=127.0;
/// Bins for an exact table: one cell a colour, so no quantisation blurs the box.
pub const EXACT_BINS: u32 = 256;

/// ITU-R BT.601 luma weights.
const LUMA_R: f64 = 0.299;
const LUMA_G: f64 = 0.587;
const LUMA_B: f64 = 0.114;
/// BT.601 chroma scale factors for 8-bit YCrCb (as in OpenCV's RGB2YCrCb).
const CR_SCALE: f64 = 0.713;
const CB_SCALE: f64 = 0.564;
/// Chroma offset of 8-bit YCrCb.
const CHROMA_OFFSET: f64 = 128.0;

/// (Cr, Cb) of an sRGB colour.
pub fn cr_cb(r: f64, g: f64, b: f64) -> (f64, f64) {
    let y = LUMA_R * r + LUMA_G * g + LUMA_B * b;
    (
        (r - y) * CR_SCALE + CHROMA_OFFSET,
        (b - y) * CB_SCALE + CHROMA_OFFSET,
    )
}

/// Whether an 8-bit colour is skin by the fixed threshold.
pub fn is_skin(r: u8, g: u8, b: u8) -> bool {
    let (cr, cb) = cr_cb(f64::from(r), f64::from(g), f64::from(b));
    SKIN_CR.contains(&cr) && SKIN_CB.contains(&cb)
}

/// The threshold as a table of `bins` bins a channel, each cell decided at the centre
/// of its colour cube ([`EXACT_BINS`] gives the per-pixel rule exactly).
pub fn skin_table(bins: u32) -> Result<DecisionTable, DecisionTableError> {
    let bits = DecisionTable::bits_for_bins(bins)?;
    let cell = f64::from(1u32 << (8 - bits));
    let centre = |bin: u32| f64::from(bin) * cell + (cell - 1.0) / 2.0;
    DecisionTable::from_fn(bins, |r, g, b| {
        let (cr, cb) = cr_cb(centre(r), centre(g), centre(b));
        SKIN_CR.contains(&cr) && SKIN_CB.contains(&cb)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn typical_skin_is_skin_and_blue_or_grey_is_not() {
        assert!(is_skin(224, 172, 140));
        assert!(is_skin(198, 134, 66));
        assert!(!is_skin(40, 60, 200));
        assert!(!is_skin(128, 128, 128));
    }

    #[test]
    fn exact_table_is_the_per_pixel_rule() {
        let t = skin_table(EXACT_BINS).unwrap();
        for &(r, g, b) in &[(224, 172, 140), (40, 60, 200), (200, 120, 110), (255, 0, 0)] {
            assert_eq!(t.is_foreground(r, g, b), is_skin(r, g, b), "{r},{g},{b}");
        }
        let coarse = skin_table(32).unwrap();
        assert!(coarse.is_foreground(224, 172, 140));
        assert!(skin_table(24).is_err());
    }
}
