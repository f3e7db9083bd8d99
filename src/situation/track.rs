//! What the 2-D objecter and the 3-D situation model share: a gated optimal assignment
//! of measurements to tracks, and the hysteresis that decides when a track is
//! confirmed and when it is given up.

use pathfinding::prelude::{Matrix, kuhn_munkres};

/// Costs are scaled to integers for Kuhn–Munkres (it needs a totally ordered weight):
/// a normalised cost of 1.0 becomes this many units, far finer than any gate needs.
const COST_SCALE: f64 = 1_000_000.0;

/// The weight of leaving a measurement unmatched: worse than any gated pair (whose
/// normalised cost is at most 1.0), so a pair inside its gate is always preferred.
const UNMATCHED_WEIGHT: i64 = -(COST_SCALE as i64) - 1;

/// The weight of a pair outside its gate. Each row has its own "unmatched" column, so
/// an assignment without any forbidden pair always exists and the solver never needs
/// one; the value only has to be far below every real weight without overflowing a sum.
const FORBIDDEN_WEIGHT: i64 = -(1_i64 << 40);

/// Optimal one-to-one assignment of `rows` measurements to `columns` tracks.
///
/// `cost(row, column)` returns the pair's normalised cost in `0.0..=1.0` (1.0 at the
/// gate), or `None` when the pair is outside its gate. Costs outside that range or not
/// finite are treated as outside the gate. Returns the matched `(row, column)` pairs,
/// sorted by row; rows and columns that appear in no pair are unmatched.
pub fn assign(
    rows: usize,
    columns: usize,
    cost: impl Fn(usize, usize) -> Option<f64>,
) -> Vec<(usize, usize)> {
    if rows == 0 || columns == 0 {
        return Vec::new();
    }
    // Columns: the real tracks, then one private "unmatched" column per row.
    let width = columns + rows;
    let mut weights = Vec::with_capacity(rows * width);
    for row in 0..rows {
        for column in 0..columns {
            let weight = match cost(row, column) {
                Some(c) if c.is_finite() && (0.0..=1.0).contains(&c) => {
                    -((c * COST_SCALE).round() as i64)
                }
                _ => FORBIDDEN_WEIGHT,
            };
            weights.push(weight);
        }
        for own in 0..rows {
            weights.push(if own == row {
                UNMATCHED_WEIGHT
            } else {
                FORBIDDEN_WEIGHT
            });
        }
    }
    let Ok(matrix) = Matrix::from_vec(rows, width, weights) else {
        // Unreachable: the vector was built with exactly rows × width entries.
        return Vec::new();
    };
    let (_, assignment) = kuhn_munkres(&matrix);
    assignment
        .into_iter()
        .enumerate()
        .filter(|&(row, column)| column < columns && cost_is_gated(&matrix, row, column))
        .collect()
}

fn cost_is_gated(matrix: &Matrix<i64>, row: usize, column: usize) -> bool {
    matrix
        .get((row, column))
        .is_some_and(|&w| w > FORBIDDEN_WEIGHT)
}

/// Confirmation and hold counts of one kind of track.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Hysteresis {
    /// Consecutive frames a new track must be matched before it is confirmed.
    pub confirm_frames: u32,
    /// Consecutive frames a confirmed track may go unmatched before it is dropped.
    pub hold_frames: u32,
}

/// The life of one track: confirmed after `confirm_frames` consecutive hits, dropped
/// after more than `hold_frames` consecutive misses. A track that misses before it is
/// confirmed is dropped at once, so a region that shows for a frame or two never
/// appears; a confirmed one that flickers for up to `hold_frames` never disappears.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TrackLife {
    consecutive_hits: u32,
    consecutive_misses: u32,
    confirmed: bool,
}

impl TrackLife {
    /// A track born from one measurement (its first hit).
    pub fn born(rules: Hysteresis) -> Self {
        let mut life = Self {
            consecutive_hits: 0,
            consecutive_misses: 0,
            confirmed: false,
        };
        life.hit(rules);
        life
    }

    /// A track that is confirmed from the start (e.g. one taken over from another).
    pub fn confirmed() -> Self {
        Self {
            consecutive_hits: 1,
            consecutive_misses: 0,
            confirmed: true,
        }
    }

    /// The track was matched this frame.
    pub fn hit(&mut self, rules: Hysteresis) {
        self.consecutive_hits = self.consecutive_hits.saturating_add(1);
        self.consecutive_misses = 0;
        if self.consecutive_hits >= rules.confirm_frames {
            self.confirmed = true;
        }
    }

    /// The track was not matched this frame.
    pub fn miss(&mut self) {
        self.consecutive_misses = self.consecutive_misses.saturating_add(1);
        self.consecutive_hits = 0;
    }

    /// The track went unmatched for a known, blameless reason (it is hidden): its
    /// misses so far do not count towards the hold.
    pub fn excuse(&mut self) {
        self.consecutive_misses = 0;
    }

    /// Whether the track has been confirmed (it is reported).
    pub fn is_confirmed(&self) -> bool {
        self.confirmed
    }

    /// Consecutive frames without a match (0 when matched this frame).
    pub fn misses(&self) -> u32 {
        self.consecutive_misses
    }

    /// Whether the track should be given up now.
    pub fn is_expired(&self, rules: Hysteresis) -> bool {
        if self.confirmed {
            self.consecutive_misses > rules.hold_frames
        } else {
            self.consecutive_misses > 0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assignment_is_optimal_not_greedy() {
        // Greedy on row 0 would take column 0 (0.1) and force row 1 to 0.9; the optimum
        // pairs 0→1 and 1→0 for 0.2 + 0.2.
        let costs = [[0.1, 0.2], [0.2, 0.9]];
        let pairs = assign(2, 2, |r, c| Some(costs[r][c]));
        assert_eq!(pairs, vec![(0, 1), (1, 0)]);
    }

    #[test]
    fn gated_pairs_stay_unmatched() {
        let pairs = assign(3, 2, |r, c| if r == c { Some(0.5) } else { None });
        assert_eq!(pairs, vec![(0, 0), (1, 1)]);
        assert!(assign(2, 2, |_, _| None).is_empty());
        assert!(assign(2, 2, |_, _| Some(f64::NAN)).is_empty());
        assert!(assign(0, 3, |_, _| Some(0.0)).is_empty());
        assert!(assign(3, 0, |_, _| Some(0.0)).is_empty());
    }

    #[test]
    fn leaving_a_row_unmatched_costs_just_over_the_gate() {
        // One free pair plus one unmatched row (≈ 1.0) beats two pairs at 0.99 each.
        let costs = [[0.99, 0.0], [2.0, 0.99]];
        let pairs = assign(2, 2, |r, c| Some(costs[r][c]));
        assert_eq!(pairs, vec![(0, 1)]);
        // But two pairs at 0.4 each (0.8) beat one free pair and one unmatched row.
        let costs = [[0.4, 0.0], [2.0, 0.4]];
        let pairs = assign(2, 2, |r, c| Some(costs[r][c]));
        assert_eq!(pairs, vec![(0, 0), (1, 1)]);
    }

    #[test]
    fn hysteresis_confirms_and_holds() {
        let rules = Hysteresis {
            confirm_frames: 3,
            hold_frames: 2,
        };
        let mut life = TrackLife::born(rules);
        assert!(!life.is_confirmed());
        life.hit(rules);
        assert!(!life.is_confirmed());
        life.hit(rules);
        assert!(life.is_confirmed());
        life.miss();
        life.miss();
        assert!(!life.is_expired(rules));
        life.miss();
        assert!(life.is_expired(rules));

        let mut flicker = TrackLife::born(rules);
        flicker.miss();
        assert!(
            flicker.is_expired(rules),
            "a tentative track dies on its first miss"
        );
    }
}
