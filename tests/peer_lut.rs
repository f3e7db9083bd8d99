//! Our decision table equals the OpenCV peer's byte for byte for the same histograms.
//!
//! The fixture (`tests/fixtures/peer_lut/`, made by its `make.py` from three HGR1
//! images) holds the two histograms and the tables the peer dumped with `--dump-lut`
//! for four (smoothing, prior) settings, including one (2 passes, p = 0.3) where
//! unseen cells are decided by the two denominators alone.

use ripley::vision::colour_model::{ColourHistogram, ColourModel, Prior};
use std::path::Path;

const FIXTURE: &str = "tests/fixtures/peer_lut";
const CELLS: usize = 32 * 32 * 32;

fn histogram(name: &str) -> ColourHistogram {
    let text = std::fs::read_to_string(Path::new(FIXTURE).join(name)).unwrap();
    let mut counts = vec![0u64; CELLS];
    for line in text.lines() {
        let (cell, count) = line.split_once(' ').unwrap();
        counts[cell.parse::<usize>().unwrap()] = count.parse().unwrap();
    }
    ColourHistogram::from_counts(32, counts).unwrap()
}

fn peer_table(file: &str) -> Vec<u8> {
    let packed = std::fs::read(Path::new(FIXTURE).join(file)).unwrap();
    assert_eq!(packed.len(), CELLS / 8);
    (0..CELLS).map(|i| (packed[i / 8] >> (i % 8)) & 1).collect()
}

#[test]
fn tables_equal_the_peer_dump_for_every_setting() {
    let model = ColourModel::from_histograms(histogram("fg.txt"), histogram("bg.txt")).unwrap();
    let settings = [
        (0, Prior::Empirical, "lut_s0_emp.bits"),
        (1, Prior::Empirical, "lut_s1_emp.bits"),
        (2, Prior::Foreground(0.3), "lut_s2_0.3.bits"),
        (4, Prior::Foreground(0.05), "lut_s4_0.05.bits"),
    ];
    for (passes, prior, file) in settings {
        let mut m = model.clone();
        m.set_smoothing_passes(passes);
        m.set_prior(prior).unwrap();
        let ours = m.decision_table();
        let theirs = peer_table(file);
        let differing = ours
            .cells()
            .iter()
            .zip(&theirs)
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differing, 0, "{file}: {differing} cells differ");
        assert!(
            ours.foreground_cells() > 0,
            "{file}: a table with foreground"
        );
    }
}
