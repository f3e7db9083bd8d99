//! The face detector on real photographs: the ten portraits of
//! `../shared/data/egohands-hof-bench30` (images 21–30, 384×216, a hand over or near
//! each face; see its SOURCE.md) through `ripley faces`, as a user runs it. Skipped on
//! a clone without `../shared` (required under CI).

mod common;

use common::requirements::require_shared;
use common::run_ok;
use std::process::Command;

/// Measured 9 of 10 with the shipped model (the figure; 29 is missed). It was 8
/// while the grey levels were BT.601's: the model takes image's `to_luma8`, Rec. 709.
const WITH_FACE_FLOOR: usize = 9;

#[test]
fn the_portraits_of_the_benchmark_have_faces_found_in_them() {
    let Some(set) = require_shared("faces_real", "data/egohands-hof-bench30") else {
        return;
    };
    let out = run_ok(
        Command::new(env!("CARGO_BIN_EXE_ripley"))
            .arg("faces")
            .arg("--images")
            .arg(set.join("rgb"))
            .args(["--select", "^(2[1-9]|30)$"]),
    );
    eprintln!("{out}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(
        lines.len(),
        11,
        "one line per portrait and the summary:\n{out}"
    );
    for (line, n) in lines.iter().zip(21..=30) {
        assert!(line.starts_with(&format!("{n}.jpg faces=")), "{line}");
    }
    let last = lines[10];
    let fields: Vec<&str> = last.split(' ').collect();
    assert_eq!(fields.len(), 4, "{last}");
    assert_eq!(fields[0], "faces");
    assert_eq!(fields[1], "images=10");
    let with_face: usize = fields[2]
        .strip_prefix("with_face=")
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("bad with_face in {last}"));
    let ms: f64 = fields[3]
        .strip_prefix("ms_per_frame=")
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("bad ms_per_frame in {last}"));
    assert!(ms > 0.0, "{last}");
    let counted = lines[..10]
        .iter()
        .filter(|l| !l.contains("faces=0"))
        .count();
    assert_eq!(counted, with_face, "the summary counts the lines:\n{out}");
    assert!(
        with_face >= WITH_FACE_FLOOR,
        "faces found in {with_face} of 10 portraits (floor {WITH_FACE_FLOOR}):\n{out}"
    );
}
