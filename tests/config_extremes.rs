//! Every numeric config key fed extreme values (0, negative, NaN, ±inf, 1e308, the
//! largest integer): the config is refused with a message naming the key, or taken,
//! and then the pipeline built from it runs a scenario without a panic.

use proptest::prelude::*;
use ripley::config::Config;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A dotted key path and whether its default is an integer.
#[derive(Clone, Debug)]
struct NumericKey {
    path: Vec<String>,
    integer: bool,
}

fn numeric_keys(value: &toml::Value, prefix: &mut Vec<String>, out: &mut Vec<NumericKey>) {
    match value {
        toml::Value::Table(table) => {
            for (k, v) in table {
                prefix.push(k.clone());
                numeric_keys(v, prefix, out);
                prefix.pop();
            }
        }
        toml::Value::Integer(_) | toml::Value::Float(_) => out.push(NumericKey {
            path: prefix.clone(),
            integer: matches!(value, toml::Value::Integer(_)),
        }),
        // Arrays of numbers (rig positions, colours) are checked element-wise too.
        toml::Value::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                if matches!(item, toml::Value::Integer(_) | toml::Value::Float(_)) {
                    prefix.push(format!("[{i}]"));
                    out.push(NumericKey {
                        path: prefix.clone(),
                        integer: matches!(item, toml::Value::Integer(_)),
                    });
                    prefix.pop();
                }
            }
        }
        _ => {}
    }
}

fn defaults() -> toml::Value {
    toml::Value::try_from(Config::default()).expect("the defaults serialise")
}

fn all_keys() -> Vec<NumericKey> {
    let mut keys = Vec::new();
    numeric_keys(&defaults(), &mut Vec::new(), &mut keys);
    keys
}

fn extremes(integer: bool) -> Vec<toml::Value> {
    let floats = [0.0, -1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e308];
    let mut values: Vec<toml::Value> = floats.into_iter().map(toml::Value::Float).collect();
    if integer {
        values.extend([0, -1, i64::MAX].map(toml::Value::Integer));
    }
    values
}

/// The defaults with `key` set to `value`, as a config file's text.
fn with_value(key: &NumericKey, value: &toml::Value) -> String {
    let mut root = defaults();
    let mut at = &mut root;
    let (last, parents) = key.path.split_last().expect("a key");
    for part in parents {
        at = at.get_mut(part.as_str()).expect("the key's table");
    }
    match last.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
        Some(index) => {
            let index: usize = index.parse().expect("an index");
            at.as_array_mut().expect("an array")[index] = value.clone();
        }
        None => {
            at.as_table_mut()
                .expect("a table")
                .insert(last.clone(), value.clone());
        }
    }
    toml::to_string(&root).expect("the config serialises")
}

/// How the config loader answers a value: a clean refusal's message, or the config.
fn load(text: &str) -> Result<Config, String> {
    let path = Path::new("extreme.toml");
    Config::parse(path, text, Vec::<(String, String)>::new()).map_err(|e| e.to_string())
}

/// The name a refusal must carry: the key itself (an array element's key).
fn key_name(key: &NumericKey) -> &str {
    key.path
        .iter()
        .rev()
        .find(|p| !p.starts_with('['))
        .expect("a named key")
}

/// Whether `message` names the key: by name, or by the line of `text` it is set on
/// (the loader's type errors give the file and line).
fn names_key(message: &str, key: &NumericKey, text: &str) -> bool {
    let name = key_name(key);
    message.contains(name)
        || text.lines().enumerate().any(|(i, line)| {
            line.starts_with(&format!("{name} ="))
                && message.contains(&format!(", line {}:", i + 1))
        })
}

#[test]
fn every_numeric_key_refuses_extremes_by_name_or_takes_them_without_a_panic() {
    let keys = all_keys();
    assert!(keys.len() > 50, "only {} numeric keys found", keys.len());
    let mut problems = Vec::new();
    for key in &keys {
        for value in extremes(key.integer) {
            let text = with_value(key, &value);
            match catch_unwind(AssertUnwindSafe(|| load(&text))) {
                Err(_) => problems.push(format!("{} = {value}: panicked", key.path.join("."))),
                Ok(Err(message)) if !names_key(&message, key, &text) => problems.push(format!(
                    "{} = {value}: refused without naming the key: {message}",
                    key.path.join(".")
                )),
                Ok(_) => {}
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// Every (key, extreme) the loader takes.
fn accepted() -> Vec<(String, Config)> {
    let mut taken = Vec::new();
    for key in all_keys() {
        for value in extremes(key.integer) {
            if let Ok(config) = load(&with_value(&key, &value)) {
                taken.push((format!("{} = {value}", key.path.join(".")), config));
            }
        }
    }
    taken
}

const SCENARIO: &str = "config/scenarios/touch.toml";

/// Longest a short scenario may take with any accepted value.
const BOUNDED: Duration = Duration::from_secs(60);

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    #[test]
    fn a_taken_extreme_value_runs_a_scenario_without_a_panic(pick in any::<prop::sample::Index>()) {
        let taken = accepted();
        let (what, config) = &taken[pick.index(taken.len())];
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        let mut config = config.clone();
        config.models.dir = config.models.dir.as_ref().map(|dir| root.join(dir));
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("x.sqlite3");
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        let run = runtime.block_on(async {
            tokio::time::timeout(
                BOUNDED,
                tokio::spawn(async move {
                    ripley::simulation::simulate(&config, &root.join(SCENARIO), &db, chrono::Utc::now())
                        .await
                        .map(|run| run.events.len())
                }),
            )
            .await
        });
        match run {
            Err(_) => prop_assert!(false, "{what}: the run did not end within {BOUNDED:?}"),
            Ok(Err(panic)) => prop_assert!(false, "{what}: panicked: {panic}"),
            // A clean error (a stage given up on, the store refusing) is a bounded answer.
            Ok(Ok(_)) => {}
        }
    }
}
