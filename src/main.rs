//! The `ripley` binary: parses the command line, runs one command, maps errors to an
//! exit code. `anyhow` lives here and in `cli/`, nowhere in the library.

mod cli;

use clap::Parser;

/// glibc's malloc arenas the process may use unless `RIPLEY_MALLOC_ARENAS` says
/// otherwise (`0`: glibc's own default, eight a core).
///
/// glibc gives a thread that finds the arenas busy an arena of its own and seldom
/// returns their memory: under waves of concurrent API requests RSS grew and stayed.
/// One arena kept it lowest in four runs of the remedies measured — glibc as it
/// comes, one, two and four arenas, and mimalloc, which held the most
/// (docs/RELIABILITY.md, "Memory").
const MALLOC_ARENAS: i32 = 1;

/// Limits glibc's arenas before any thread but this one runs.
fn limit_malloc_arenas() -> Result<(), String> {
    let arenas = match std::env::var("RIPLEY_MALLOC_ARENAS") {
        Ok(value) => value
            .parse::<i32>()
            .ok()
            .filter(|n| *n >= 0)
            .ok_or_else(|| format!("RIPLEY_MALLOC_ARENAS = {value:?}: not a count of arenas"))?,
        Err(_) => MALLOC_ARENAS,
    };
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    if arenas > 0 {
        // SAFETY: mallopt takes any parameter and value; it returns 0 when it refuses.
        if unsafe { libc::mallopt(libc::M_ARENA_MAX, arenas) } == 0 {
            return Err(format!("glibc refused to limit its arenas to {arenas}"));
        }
    }
    let _ = arenas;
    Ok(())
}

/// The error and its causes on one line. Library errors often repeat their source in
/// their own message (`"cameras: {0}"`); a cause already said at the end of the line
/// is not said twice.
fn one_line(error: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in error.chain() {
        let text = cause.to_string();
        if line.ends_with(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

fn main() -> std::process::ExitCode {
    if let Err(e) = limit_malloc_arenas() {
        eprintln!("error: {e}");
        return std::process::ExitCode::FAILURE;
    }
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::one_line;

    #[derive(Debug, thiserror::Error)]
    #[error("camera left: unplugged")]
    struct Unplugged;

    #[derive(Debug, thiserror::Error)]
    #[error("cameras: {0}")]
    struct Cameras(#[from] Unplugged);

    #[test]
    fn a_cause_repeated_by_its_wrapper_is_said_once() {
        let error = anyhow::Error::from(Cameras(Unplugged)).context("cannot start the pipeline");
        assert_eq!(
            one_line(&error),
            "cannot start the pipeline: cameras: camera left: unplugged"
        );
    }

    #[test]
    fn causes_not_in_their_wrapper_are_all_said() {
        let error = anyhow::Error::from(Unplugged).context("cannot start the pipeline");
        assert_eq!(
            one_line(&error),
            "cannot start the pipeline: camera left: unplugged"
        );
    }
}
