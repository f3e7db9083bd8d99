//! Raw TOML → validated configuration, with every error naming the file, the key and
//! the line (ripgrep's way: parse everything up front, before any actor starts).
//!
//! Layers, later wins: the built-in defaults (each section's `Default`), the file,
//! then environment variables `RIPLEY__SECTION__KEY=value` (nested tables by more
//! `__`; the value is read as a TOML value — `0.1`, `true`, `"text"`, `[1, 2]` — and
//! as a plain string when it does not parse as one).
//!
//! Relative paths: a path key's relative value in the file is taken from the file's
//! folder (so a config works from any working directory); a value from the
//! environment stays relative to the working directory, as on a command line.

use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The environment prefix for overrides.
pub const ENV_PREFIX: &str = "RIPLEY__";

#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("config {path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config {path}, line {line}: {message}")]
    Invalid {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("config {path}: {message}")]
    InvalidNoLine { path: PathBuf, message: String },
    #[error("environment variable {var}: {message}")]
    Env { var: String, message: String },
}

/// The 1-based line of a byte offset in `text`.
pub fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> ConfigError {
    let message = e.message().trim().to_string();
    match e.span() {
        Some(span) => ConfigError::Invalid {
            path: path.to_path_buf(),
            line: line_of(text, span.start),
            message,
        },
        None => ConfigError::InvalidNoLine {
            path: path.to_path_buf(),
            message,
        },
    }
}

/// Parses `text` (from `path`, for messages) into `T`, then applies the environment
/// overrides found in `env` (pairs of name and value). The values of `path_keys`
/// (dotted, e.g. `models.dir`) that are relative paths in `text` are joined to the
/// folder of `path`; those from `env` are left as given.
pub fn parse_layered<T: DeserializeOwned>(
    path: &Path,
    text: &str,
    env: impl IntoIterator<Item = (String, String)>,
    path_keys: &[&str],
) -> Result<T, ConfigError> {
    // First on the text itself, so that an error in the file gets its line.
    toml::from_str::<T>(text).map_err(|e| toml_error(path, text, &e))?;
    let mut table: toml::Table = toml::from_str(text).map_err(|e| toml_error(path, text, &e))?;
    let folder = path.parent().unwrap_or(Path::new(""));
    for key in path_keys {
        resolve_path(&mut table, key, folder);
    }
    let mut overridden = Vec::new();
    for (var, value) in env {
        let Some(rest) = var.strip_prefix(ENV_PREFIX) else {
            continue;
        };
        let keys: Vec<String> = rest.split("__").map(|k| k.to_ascii_lowercase()).collect();
        if keys.iter().any(|k| k.is_empty()) {
            return Err(ConfigError::Env {
                var,
                message: "empty key between '__' separators".into(),
            });
        }
        let parsed = parse_env_value(&value);
        set_path(&mut table, &keys, parsed).map_err(|message| ConfigError::Env {
            var: var.clone(),
            message,
        })?;
        overridden.push(var);
    }
    toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| {
            let after = if overridden.is_empty() {
                String::new()
            } else {
                format!(" (after environment overrides {})", overridden.join(", "))
            };
            ConfigError::InvalidNoLine {
                path: path.to_path_buf(),
                message: format!("{}{after}", e.message().trim()),
            }
        })
}

/// Joins the relative path at dotted `key` of `table`, if it is a non-empty string,
/// to `folder`.
fn resolve_path(table: &mut toml::Table, key: &str, folder: &Path) {
    let mut keys = key.split('.').peekable();
    let mut current = table;
    while let Some(k) = keys.next() {
        if keys.peek().is_none() {
            if let Some(toml::Value::String(value)) = current.get_mut(k) {
                let relative = Path::new(value.as_str());
                if !value.is_empty() && relative.is_relative() {
                    *value = folder.join(relative).to_string_lossy().into_owned();
                }
            }
            return;
        }
        match current.get_mut(k) {
            Some(toml::Value::Table(inner)) => current = inner,
            _ => return,
        }
    }
}

/// Reads and parses a config file with the process environment's overrides; relative
/// paths at `path_keys` in the file are taken from its folder.
pub fn load_layered<T: DeserializeOwned>(
    path: &Path,
    path_keys: &[&str],
) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_layered(path, &text, std::env::vars(), path_keys)
}

fn parse_env_value(raw: &str) -> toml::Value {
    let doc = format!("v = {raw}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

fn set_path(table: &mut toml::Table, keys: &[String], value: toml::Value) -> Result<(), String> {
    let (last, parents) = keys.split_last().ok_or("no key")?;
    let mut t = table;
    for k in parents {
        let entry = t
            .entry(k.clone())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| format!("'{k}' is not a table in the config"))?;
    }
    t.insert(last.clone(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize, PartialEq, Default)]
    #[serde(deny_unknown_fields, default)]
    struct Section {
        speed: f64,
        name: String,
    }

    #[derive(Debug, Deserialize, PartialEq, Default)]
    #[serde(deny_unknown_fields, default)]
    struct Cfg {
        section: Section,
    }

    fn p() -> &'static Path {
        Path::new("test.toml")
    }

    #[test]
    fn typo_is_an_error_with_line() {
        let e = parse_layered::<Cfg>(p(), "[section]\nspeed = 1.0\nnmae = \"x\"\n", vec![], &[])
            .unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("config test.toml, line 3:"), "{s}");
        assert!(s.contains("nmae"), "{s}");
    }

    #[test]
    fn wrong_type_names_line() {
        let e =
            parse_layered::<Cfg>(p(), "[section]\n\nspeed = \"fast\"\n", vec![], &[]).unwrap_err();
        assert!(e.to_string().contains("line 3"), "{e}");
    }

    #[test]
    fn env_overrides_win_and_are_typed() {
        let env = vec![
            ("RIPLEY__SECTION__SPEED".to_string(), "2.5".to_string()),
            (
                "RIPLEY__SECTION__NAME".to_string(),
                "plain words".to_string(),
            ),
            ("OTHER".to_string(), "x".to_string()),
        ];
        let c: Cfg = parse_layered(p(), "[section]\nspeed = 1.0\n", env, &[]).unwrap();
        assert_eq!(
            c.section,
            Section {
                speed: 2.5,
                name: "plain words".into()
            }
        );
    }

    #[test]
    fn env_typo_is_an_error_naming_the_variable() {
        let env = vec![("RIPLEY__SECTION__SPED".to_string(), "2".to_string())];
        let e = parse_layered::<Cfg>(p(), "", env, &[]).unwrap_err();
        assert!(e.to_string().contains("RIPLEY__SECTION__SPED"), "{e}");
    }

    #[test]
    fn relative_paths_in_a_file_are_taken_from_its_folder_not_from_the_environment() {
        let text = "[section]\nname = \"models\"\n";
        let path = Path::new("/etc/ripley/ripley.toml");
        let c: Cfg = parse_layered(path, text, vec![], &["section.name"]).unwrap();
        assert_eq!(c.section.name, "/etc/ripley/models");
        for (value, expected) in [("/abs/models", "/abs/models"), ("", "")] {
            let text = format!("[section]\nname = {value:?}\n");
            let c: Cfg = parse_layered(path, &text, vec![], &["section.name"]).unwrap();
            assert_eq!(c.section.name, expected);
        }
        let env = vec![("RIPLEY__SECTION__NAME".to_string(), "mine".to_string())];
        let c: Cfg = parse_layered(path, text, env, &["section.name"]).unwrap();
        assert_eq!(c.section.name, "mine");
        // A file beside the working directory's: the path stays relative.
        let c: Cfg =
            parse_layered(Path::new("ripley.toml"), text, vec![], &["section.name"]).unwrap();
        assert_eq!(c.section.name, "models");
        // Keys that are absent or not strings are left alone.
        let c: Cfg = parse_layered(
            path,
            "[section]\nspeed = 2.0\n",
            vec![],
            &["section.name", "section.speed", "other.key"],
        )
        .unwrap();
        assert_eq!(
            c.section,
            Section {
                speed: 2.0,
                name: String::new()
            }
        );
    }
}
