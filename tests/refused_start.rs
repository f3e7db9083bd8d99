//! A start that is refused writes nothing to the store: a damaged store file is left
//! byte for byte as it was, with a message that names it and the way to recover, and
//! a refused exposure (off loopback without a token) does not create a session, and
//! neither does a camera size whose frames cannot fit `pipeline.memory_budget_mb`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn serve(data_dir: &Path, bind: &str) -> Output {
    serve_with_env(data_dir, bind, &[])
}

fn serve_with_env(data_dir: &Path, bind: &str, env: &[(&str, &str)]) -> Output {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    Command::new(env!("CARGO_BIN_EXE_ripley"))
        .current_dir(&root)
        .args([
            "serve",
            "--scenario",
            "config/scenarios/demo.toml",
            "--bind",
            bind,
        ])
        .arg("--data-dir")
        .arg(data_dir)
        .env_remove("RIPLEY_API_TOKEN")
        .envs(env.iter().copied())
        .stdin(Stdio::null())
        .output()
        .expect("ripley serve runs")
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

/// A store file with one session, made through the library.
fn a_store_with_a_session(data_dir: &Path) -> PathBuf {
    use ripley::memory::store::{Store, StoreConfig};
    let config = StoreConfig {
        data_dir: data_dir.to_path_buf(),
        ..StoreConfig::default()
    };
    let path = config.path();
    let store = Store::open(config, chrono::Utc::now()).unwrap();
    drop(store);
    path
}

#[test]
fn a_camera_size_beyond_the_memory_budget_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let out = serve_with_env(
        &data,
        &format!("127.0.0.1:{}", free_port()),
        &[
            ("RIPLEY__RIG__WIDTH", "8192"),
            ("RIPLEY__RIG__HEIGHT", "8192"),
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("rig.width x rig.height = 8192x8192")
            && stderr.contains("needs 19.6 GiB for the frames in flight")
            && stderr.contains("pipeline.memory_budget_mb = 1024 holds at most"),
        "{stderr}"
    );
    assert!(!data.exists(), "a store was made for a refused start");
}

#[test]
fn the_budget_is_checked_for_the_source_the_command_line_chooses() {
    // 3000x3000 fits the budget for a replay's buffers, not for the renderer's that
    // `--scenario` puts in its place.
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let out = serve_with_env(
        &data,
        &format!("127.0.0.1:{}", free_port()),
        &[
            ("RIPLEY__CAMERAS__SOURCE", "replay"),
            ("RIPLEY__CAMERAS__REPLAY__DIR", "no-such-recording"),
            ("RIPLEY__RIG__WIDTH", "3000"),
            ("RIPLEY__RIG__HEIGHT", "3000"),
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("rig.width x rig.height = 3000x3000")
            && stderr.contains("the command line"),
        "{stderr}"
    );
    assert!(!data.exists(), "a store was made for a refused start");
}

#[test]
fn a_refused_exposure_writes_no_session() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let path = a_store_with_a_session(&data);
    let before = std::fs::read(&path).unwrap();
    let out = serve(&data, &format!("0.0.0.0:{}", free_port()));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("without a bearer token"), "{stderr}");
    assert_eq!(
        std::fs::read(&path).unwrap(),
        before,
        "the store was written to"
    );
    assert!(
        !path.with_extension("sqlite3-wal").exists(),
        "a WAL was left"
    );
}

#[test]
fn a_store_with_a_garbage_page_is_refused_and_left_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let path = a_store_with_a_session(&data);
    // Enough rows for many pages, written by SQLite itself.
    {
        let conn = rusqlite::Connection::open(&path).unwrap();
        conn.execute_batch(
            "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 3000) \
             INSERT INTO moments (at_unix, session, t_s, moment_json) \
             SELECT i, 1, i, printf('{\"t\": %d, \"pad\": \"%0100d\"}', i, i) FROM n; \
             PRAGMA wal_checkpoint(TRUNCATE);",
        )
        .unwrap();
    }
    let mut bytes = std::fs::read(&path).unwrap();
    let page = 4096;
    let middle = bytes.len() / page / 2 * page;
    for (i, b) in bytes[middle..middle + page].iter_mut().enumerate() {
        *b = (i * 151 % 251) as u8;
    }
    std::fs::write(&path, &bytes).unwrap();
    let out = serve(&data, &format!("127.0.0.1:{}", free_port()));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("is damaged"), "{stderr}");
    assert!(stderr.contains(".recover"), "{stderr}");
    assert!(stderr.contains(&path.display().to_string()), "{stderr}");
    assert_eq!(
        std::fs::read(&path).unwrap(),
        bytes,
        "the store was written to"
    );
}
