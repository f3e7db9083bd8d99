//! What a test needs from outside the repository: the project's `shared/` folder
//! cloned beside it (`../shared`: real datasets, the OpenCV peer), or Python modules.
//! On a bare clone such a test is skipped with one line on stderr naming what is
//! missing and how to get it; under CI (`CI=true`) the same message fails the test.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

/// How to get `../shared` when it is missing.
const SHARED_HINT: &str =
    "clone the project's shared/ folder beside the repository, see README \"Run the tests\"";

/// Whether missing requirements fail (CI) rather than skip.
fn required() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// Skips (one line on stderr) or, under CI, fails `test` for `problem`.
fn unmet(test: &str, problem: &str, hint: &str) {
    if required() {
        panic!("{test} cannot run under CI=true: {problem} ({hint})");
    }
    // Straight to stderr, not eprintln!: the harness captures the print macros of
    // passing tests, and a skip must be seen.
    let _ = writeln!(std::io::stderr(), "SKIP {test}: {problem} ({hint})");
}

/// `../shared/<relative>` beside the repository when it exists; `None` (the test is
/// skipped) when it does not.
pub fn require_shared(test: &str, relative: &str) -> Option<PathBuf> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("shared")
        .join(relative);
    if path.exists() {
        return Some(path);
    }
    unmet(
        test,
        &format!("../shared/{relative} not found"),
        SHARED_HINT,
    );
    None
}

/// Whether `python3` runs and imports every one of `modules`; `false` (the test is
/// skipped) when it cannot, with `install` as the hint.
#[must_use]
pub fn require_python_modules(test: &str, modules: &[&str], install: &str) -> bool {
    let import = format!("import {}", modules.join(", "));
    let problem = match Command::new("python3").args(["-c", &import]).output() {
        Ok(out) if out.status.success() => return true,
        Ok(out) => {
            let stderr = String::from_utf8_lossy(&out.stderr);
            let reason = stderr.lines().last().unwrap_or_default().trim().to_owned();
            format!("python3 cannot {import}: {reason}")
        }
        Err(e) => format!("python3 does not run: {e}"),
    };
    unmet(test, &problem, install);
    false
}
