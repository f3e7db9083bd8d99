//! The colour decision table: one byte per quantised RGB cell, 1 = foreground.
//!
//! It is what a trained colour model compiles to and all the segmenter reads per
//! pixel. Cells are indexed `(r >> s) << 2b | (g >> s) << b | (b >> s)` with `b` bits a
//! channel and `s = 8 − b`; for the default 32 bins that is the peer's
//! `(R>>3)<<10 | (G>>3)<<5 | (B>>3)`, so tables can be compared byte for byte.

use thiserror::Error;

#[derive(Debug, Error, PartialEq, Eq)]
pub enum DecisionTableError {
    #[error("bins per channel must be a power of two from 2 to 256, got {0}")]
    BadBins(u32),
    #[error("decision table for {bins} bins a channel needs {expected} cells, found {found}")]
    WrongSize {
        bins: u32,
        expected: usize,
        found: usize,
    },
}

/// A quantised RGB → {background, foreground} table.
#[derive(Clone, PartialEq, Eq)]
pub struct DecisionTable {
    bits: u32,
    cells: Vec<u8>,
}

impl DecisionTable {
    /// Bits a channel for `bins` bins (a power of two, 2..=256).
    pub fn bits_for_bins(bins: u32) -> Result<u32, DecisionTableError> {
        if !(2..=256).contains(&bins) || !bins.is_power_of_two() {
            return Err(DecisionTableError::BadBins(bins));
        }
        Ok(bins.trailing_zeros())
    }

    /// Builds a table from cells (`bins³` of them, non-zero = foreground).
    pub fn from_cells(bins: u32, cells: Vec<u8>) -> Result<Self, DecisionTableError> {
        let bits = Self::bits_for_bins(bins)?;
        let expected = 1usize << (3 * bits);
        if cells.len() != expected {
            return Err(DecisionTableError::WrongSize {
                bins,
                expected,
                found: cells.len(),
            });
        }
        let cells = cells.into_iter().map(|c| u8::from(c != 0)).collect();
        Ok(Self { bits, cells })
    }

    /// A table where `is_fg(r_bin, g_bin, b_bin)` decides each cell.
    pub fn from_fn(
        bins: u32,
        mut is_fg: impl FnMut(u32, u32, u32) -> bool,
    ) -> Result<Self, DecisionTableError> {
        let bits = Self::bits_for_bins(bins)?;
        let n = 1u32 << bits;
        let mut cells = Vec::with_capacity(1usize << (3 * bits));
        for r in 0..n {
            for g in 0..n {
                for b in 0..n {
                    cells.push(u8::from(is_fg(r, g, b)));
                }
            }
        }
        Ok(Self { bits, cells })
    }

    pub fn bins(&self) -> u32 {
        1 << self.bits
    }

    pub fn bits(&self) -> u32 {
        self.bits
    }

    /// The cell index of a colour.
    #[inline(always)]
    pub fn index(&self, r: u8, g: u8, b: u8) -> usize {
        let s = 8 - self.bits;
        ((r as usize >> s) << (2 * self.bits))
            | ((g as usize >> s) << self.bits)
            | (b as usize >> s)
    }

    #[inline(always)]
    pub fn is_foreground(&self, r: u8, g: u8, b: u8) -> bool {
        self.cells[self.index(r, g, b)] != 0
    }

    /// The raw cells (0/1), in index order.
    pub fn cells(&self) -> &[u8] {
        &self.cells
    }

    pub fn foreground_cells(&self) -> usize {
        self.cells.iter().filter(|&&c| c != 0).count()
    }
}

impl std::fmt::Debug for DecisionTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DecisionTable")
            .field("bins", &self.bins())
            .field("foreground_cells", &self.foreground_cells())
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_matches_peer_convention_for_32_bins() {
        let t = DecisionTable::from_fn(32, |_, _, _| false).unwrap();
        assert_eq!(t.index(0xff, 0, 0), 31 << 10);
        assert_eq!(t.index(8, 16, 24), (1 << 10) | (2 << 5) | 3);
    }

    #[test]
    fn rejects_bad_bins_and_sizes() {
        assert_eq!(
            DecisionTable::bits_for_bins(24),
            Err(DecisionTableError::BadBins(24))
        );
        assert!(matches!(
            DecisionTable::from_cells(32, vec![0; 100]),
            Err(DecisionTableError::WrongSize {
                expected: 32768,
                found: 100,
                ..
            })
        ));
    }
}
