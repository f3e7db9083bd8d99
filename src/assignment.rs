//! Gated optimal assignment: the one-to-one pairing of rows with columns of least total
//! cost, where a pair outside its gate is never made and leaving a row or a column
//! unpaired has a price of its own. The stereo matcher (left items × right items) and
//! the trackers (measurements × tracks, in the 2-D objecter and the 3-D situation
//! model) all pair through [`assign`].
//!
//! The problem is solved exactly by Kuhn–Munkres on a square matrix padded with one
//! "unpaired" place per row and per column:
//!
//! ```text
//!               columns            one per row
//! rows        [ pair costs    |  unpaired_row on the diagonal  ]
//! one per col [ unpaired_col  |  0                             ]
//!               on the diagonal
//! ```
//!
//! Every other padding cell, and every pair outside the gate, gets a weight above the
//! cost of leaving everything unpaired, so no optimum uses it; the solver therefore
//! always has an answer, whatever the shape and however many pairs are gated out.

use pathfinding::prelude::{Matrix, kuhn_munkres_min};

/// Costs are compared as integers (Kuhn–Munkres needs a totally ordered weight): this
/// many units per unit of cost keeps six decimals, far finer than any gate needs.
const COST_SCALE: f64 = 1e6;

/// The largest weight of one cell, so that the solver's sums of a few thousand cells
/// stay far from `i64::MAX`. Costs above `MAX_WEIGHT / COST_SCALE` (about a million)
/// all weigh the same.
const MAX_WEIGHT: i64 = 1 << 40;

/// The prices of one assignment problem, in the units of its pair costs (finite and
/// non-negative; anything else is read as 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gate {
    /// Pairs costing more than this are never made.
    pub max_cost: f64,
    /// What leaving a row out of every pair costs.
    pub unpaired_row: f64,
    /// What leaving a column out of every pair costs.
    pub unpaired_column: f64,
}

/// The pairs made and what is left over.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Assignment {
    /// `(row, column, cost)`, by increasing row.
    pub pairs: Vec<(usize, usize, f64)>,
    /// Rows in no pair, increasing.
    pub unpaired_rows: Vec<usize>,
    /// Columns in no pair, increasing.
    pub unpaired_columns: Vec<usize>,
}

/// The assignment of `rows` rows to `columns` columns of least total cost: the pairs'
/// costs plus the prices of what is left unpaired.
///
/// `cost(row, column)` is the pair's cost, or `None` when the pair is outside its gate;
/// a cost above `gate.max_cost`, negative or not finite is outside the gate too. Ties
/// between equally good assignments fall the same way for the same input.
pub fn assign(
    rows: usize,
    columns: usize,
    cost: impl Fn(usize, usize) -> Option<f64>,
    gate: &Gate,
) -> Assignment {
    let gated: Vec<Option<f64>> = (0..rows)
        .flat_map(|row| (0..columns).map(move |column| (row, column)))
        .map(|(row, column)| {
            cost(row, column).filter(|c| c.is_finite() && *c >= 0.0 && *c <= gate.max_cost)
        })
        .collect();
    let pair_cost = |row: usize, column: usize| gated[row * columns + column];
    let size = rows + columns;
    let mut assignment = Assignment::default();
    let mut column_paired = vec![false; columns];
    if size > 0 {
        let unpaired_row = weight(gate.unpaired_row);
        let unpaired_column = weight(gate.unpaired_column);
        // Above the cost of leaving everything unpaired (a feasible assignment whose
        // every weight is in range), so no optimum contains a forbidden cell.
        let forbidden = unpaired_row
            .saturating_mul(rows as i64)
            .saturating_add(unpaired_column.saturating_mul(columns as i64))
            .saturating_add(1);
        let weights = Matrix::from_fn(size, size, |(i, j)| {
            match (i.checked_sub(rows), j.checked_sub(columns)) {
                (None, None) => pair_cost(i, j).map_or(forbidden, weight),
                (None, Some(own)) if own == i => unpaired_row,
                (Some(own), None) if own == j => unpaired_column,
                (Some(_), Some(_)) => 0,
                _ => forbidden,
            }
        });
        let (_, chosen) = kuhn_munkres_min(&weights);
        for (row, &column) in chosen.iter().enumerate().take(rows) {
            match (column < columns).then(|| pair_cost(row, column)).flatten() {
                Some(c) => {
                    assignment.pairs.push((row, column, c));
                    column_paired[column] = true;
                }
                None => assignment.unpaired_rows.push(row),
            }
        }
    }
    assignment.unpaired_columns = (0..columns).filter(|&c| !column_paired[c]).collect();
    assignment
}

/// A cost as the solver's integer weight.
fn weight(cost: f64) -> i64 {
    let scaled = (cost * COST_SCALE).round();
    if scaled.is_finite() && scaled > 0.0 {
        (scaled as i64).min(MAX_WEIGHT)
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::situation::track::TRACKING_GATE as TRACKING;
    use proptest::prelude::*;

    /// The stereo matcher's prices: an item left alone costs half the gate.
    const STEREO: Gate = Gate {
        max_cost: 10.0,
        unpaired_row: 5.0,
        unpaired_column: 5.0,
    };

    fn pairs(a: &Assignment) -> Vec<(usize, usize)> {
        a.pairs.iter().map(|&(r, c, _)| (r, c)).collect()
    }

    fn table(costs: &[&[f64]]) -> impl Fn(usize, usize) -> Option<f64> {
        move |r, c| Some(costs[r][c])
    }

    #[test]
    fn the_optimum_is_not_the_greedy_choice() {
        // Greedy on row 0 would take column 0 (0.1) and force row 1 to 0.9; the optimum
        // pairs 0→1 and 1→0 for 0.2 + 0.2.
        let a = assign(2, 2, table(&[&[0.1, 0.2], &[0.2, 0.9]]), &TRACKING);
        assert_eq!(pairs(&a), vec![(0, 1), (1, 0)]);
        assert_eq!(a.pairs[0].2, 0.2);
        assert!(a.unpaired_rows.is_empty() && a.unpaired_columns.is_empty());
    }

    #[test]
    fn rectangular_problems_leave_the_surplus_unpaired() {
        // More rows than columns: the cheaper rows win the columns.
        let a = assign(
            3,
            2,
            table(&[&[0.9, 0.8], &[0.1, 0.7], &[0.6, 0.2]]),
            &TRACKING,
        );
        assert_eq!(pairs(&a), vec![(1, 0), (2, 1)]);
        assert_eq!(a.unpaired_rows, vec![0]);
        assert!(a.unpaired_columns.is_empty());
        // More columns than rows.
        let a = assign(1, 3, table(&[&[0.5, 0.3, 0.4]]), &TRACKING);
        assert_eq!(pairs(&a), vec![(0, 1)]);
        assert_eq!(a.unpaired_columns, vec![0, 2]);
    }

    #[test]
    fn gated_pairs_are_never_made() {
        let a = assign(3, 2, |r, c| (r == c).then_some(0.5), &TRACKING);
        assert_eq!(pairs(&a), vec![(0, 0), (1, 1)]);
        assert_eq!(a.unpaired_rows, vec![2]);
        // Above the gate, negative or not a number: outside the gate.
        let a = assign(1, 3, table(&[&[1.5, -0.1, f64::NAN]]), &TRACKING);
        assert!(a.pairs.is_empty());
        assert_eq!(
            (a.unpaired_rows, a.unpaired_columns),
            (vec![0], vec![0, 1, 2])
        );
    }

    #[test]
    fn everything_gated_or_empty_pairs_nothing() {
        for (rows, columns) in [(2, 2), (3, 1), (1, 4)] {
            let a = assign(rows, columns, |_, _| None, &STEREO);
            assert!(a.pairs.is_empty());
            assert_eq!(a.unpaired_rows, (0..rows).collect::<Vec<_>>());
            assert_eq!(a.unpaired_columns, (0..columns).collect::<Vec<_>>());
        }
        assert_eq!(
            assign(0, 3, |_, _| Some(0.0), &TRACKING).unpaired_columns,
            vec![0, 1, 2]
        );
        assert_eq!(
            assign(3, 0, |_, _| Some(0.0), &TRACKING).unpaired_rows,
            vec![0, 1, 2]
        );
        assert_eq!(
            assign(0, 0, |_, _| Some(0.0), &TRACKING),
            Assignment::default()
        );
    }

    #[test]
    fn leaving_a_row_unpaired_costs_its_price() {
        // Tracking: one free pair plus one row left over (≈ 1.0) beats two pairs at
        // 0.99 each...
        let a = assign(2, 2, table(&[&[0.99, 0.0], &[2.0, 0.99]]), &TRACKING);
        assert_eq!(pairs(&a), vec![(0, 1)]);
        // ...but two pairs at 0.4 each (0.8) beat one free pair and one row left over.
        let a = assign(2, 2, table(&[&[0.4, 0.0], &[2.0, 0.4]]), &TRACKING);
        assert_eq!(pairs(&a), vec![(0, 0), (1, 1)]);
        // Stereo: a pair is made only when it costs less than leaving both alone
        // (5 + 5), even inside the gate.
        let a = assign(1, 1, table(&[&[9.0]]), &STEREO);
        assert_eq!(pairs(&a), vec![(0, 0)]);
        let a = assign(2, 2, table(&[&[1.0, 9.5], &[9.5, 9.9]]), &STEREO);
        assert_eq!(pairs(&a), vec![(0, 0), (1, 1)]);
        let stereo_leaves = Gate {
            unpaired_row: 2.0,
            unpaired_column: 2.0,
            ..STEREO
        };
        let a = assign(1, 1, table(&[&[9.0]]), &stereo_leaves);
        assert!(a.pairs.is_empty());
    }

    /// The least total cost over every partial matching, by exhaustion.
    fn brute_force(costs: &[Vec<Option<f64>>], columns: usize, gate: &Gate) -> f64 {
        fn go(row: usize, costs: &[Vec<Option<f64>>], used: &mut Vec<bool>, gate: &Gate) -> f64 {
            if row == costs.len() {
                let left = used.iter().filter(|u| !**u).count();
                return left as f64 * gate.unpaired_column;
            }
            let mut best = gate.unpaired_row + go(row + 1, costs, used, gate);
            for column in 0..used.len() {
                if let Some(c) = costs[row][column].filter(|c| *c <= gate.max_cost)
                    && !used[column]
                {
                    used[column] = true;
                    best = best.min(c + go(row + 1, costs, used, gate));
                    used[column] = false;
                }
            }
            best
        }
        go(0, costs, &mut vec![false; columns], gate)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// Whatever the shape, the gating and the prices, the assignment's total is
        /// the least one, every row and column is accounted for exactly once, and no
        /// pair outside the gate is made.
        #[test]
        fn the_total_is_the_least_possible(
            rows in 0usize..5,
            columns in 0usize..5,
            cells in prop::collection::vec(prop::option::weighted(0.7, 0.0f64..12.0), 25),
            unpaired_row in 0.0f64..8.0,
            unpaired_column in 0.0f64..8.0,
        ) {
            let gate = Gate { max_cost: 10.0, unpaired_row, unpaired_column };
            let costs: Vec<Vec<Option<f64>>> = (0..rows)
                .map(|r| (0..columns).map(|c| cells[r * 5 + c]).collect())
                .collect();
            let a = assign(rows, columns, |r, c| costs[r][c], &gate);
            let total = a.pairs.iter().map(|p| p.2).sum::<f64>()
                + a.unpaired_rows.len() as f64 * unpaired_row
                + a.unpaired_columns.len() as f64 * unpaired_column;
            let best = brute_force(&costs, columns, &gate);
            prop_assert!((total - best).abs() < 1e-4, "total {} best {}", total, best);
            let mut seen_rows: Vec<usize> = a.pairs.iter().map(|p| p.0).chain(a.unpaired_rows.iter().copied()).collect();
            let mut seen_columns: Vec<usize> = a.pairs.iter().map(|p| p.1).chain(a.unpaired_columns.iter().copied()).collect();
            seen_rows.sort_unstable();
            seen_columns.sort_unstable();
            prop_assert_eq!(seen_rows, (0..rows).collect::<Vec<_>>());
            prop_assert_eq!(seen_columns, (0..columns).collect::<Vec<_>>());
            for &(r, c, cost) in &a.pairs {
                prop_assert_eq!(costs[r][c], Some(cost));
                prop_assert!(cost <= gate.max_cost);
            }
        }
    }
}
