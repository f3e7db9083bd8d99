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

fn main() -> std::process::ExitCode {
    if let Err(e) = limit_malloc_arenas() {
        eprintln!("error: {e}");
        return std::process::ExitCode::FAILURE;
    }
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
