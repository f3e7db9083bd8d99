//! What several commands share: loading the config, logging, the async runtime.

use anyhow::Context;
use ripley::config::{Config, LogFormat};
use std::path::Path;

/// The config file `path`, or the built-in defaults (both with `RIPLEY__…` overrides).
pub fn load_config(path: Option<&Path>) -> anyhow::Result<Config> {
    Ok(match path {
        Some(p) => Config::load(p)?,
        None => Config::defaults_with_env()?,
    })
}

/// Installs the `tracing` subscriber: text or JSON lines on stderr; `RUST_LOG` wins
/// over the config's filter.
pub fn init_logging(config: &Config) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&config.logging.filter));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    // A second install (tests calling commands twice) is not an error worth failing on.
    let _ = match config.logging.format {
        LogFormat::Json => builder.json().try_init(),
        LogFormat::Text => builder.try_init(),
    };
}

/// A multi-threaded runtime sized to the machine.
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}
