//! Every command of README's Commands table, and every `curl`/`websocat` example in the
//! README, run as a user would: the real binary, on tiny inputs, from a working
//! directory that is not the repository. Each must exit 0 and do what the table says.
//! The table and the examples are read from README.md itself, so a command or an
//! example added there without a check here fails, and a stub cannot ship.

use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

const README: &str = include_str!("../README.md");

/// Longest wait for a server to get ready.
const READY_TIMEOUT: Duration = Duration::from_secs(40);

/// The commands whose checks ran, by their README key (`train --live` apart from `train`).
static CHECKED: Mutex<BTreeSet<String>> = Mutex::new(BTreeSet::new());

fn checked(key: &str) {
    CHECKED
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .insert(key.to_string());
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn shipped(path: &str) -> PathBuf {
    root().join(path)
}

/// The rows of README's Commands table: (key, usage).
fn readme_commands() -> Vec<(String, String)> {
    let section = README
        .split("\n## Commands\n")
        .nth(1)
        .and_then(|rest| rest.split("\n## ").next())
        .expect("README has a Commands section");
    section
        .lines()
        .filter_map(|line| {
            let usage = line.strip_prefix("| `ripley ")?.split('`').next()?;
            let name = usage.split_whitespace().next()?;
            let key = if name == "train" && usage.contains("--live") {
                "train --live".to_string()
            } else {
                name.to_string()
            };
            Some((key, usage.to_string()))
        })
        .collect()
}

/// `ripley ARGS` in `cwd`, with `env` set.
fn ripley_in(cwd: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ripley"))
        .current_dir(cwd)
        .args(args)
        .envs(env.iter().copied())
        .stdin(Stdio::null())
        .output()
        .expect("ripley runs")
}

/// The stdout of a run that must succeed.
fn ok(cwd: &Path, args: &[&str]) -> String {
    let out = ripley_in(cwd, args, &[]);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "ripley {} failed:\n{stdout}\n{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

fn path_str(path: &Path) -> &str {
    path.to_str().expect("a UTF-8 path")
}

fn files_in(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .count()
}

/// Every `--flag` of every README row is one the command takes.
#[test]
fn every_flag_in_the_table_is_accepted_by_its_command() {
    let rows = readme_commands();
    assert!(rows.len() >= 9, "{rows:?}");
    for (_, usage) in rows {
        // The command and its subcommand, if any: the words before the first flag.
        let mut args: Vec<&str> = usage
            .split_whitespace()
            .take_while(|w| !w.starts_with(['-', '[', '(']))
            .collect();
        let name = args.join(" ");
        args.push("--help");
        let help = ok(&root(), &args);
        for flag in usage
            .split(|c: char| c.is_whitespace() || "[]()|".contains(c))
            .filter(|w| w.starts_with("--"))
        {
            assert!(
                help.contains(flag),
                "README's `ripley {usage}`: `ripley {name}` has no {flag}:\n{help}"
            );
        }
    }
}

/// render → train → eval → segment, simulate → ask --db, record: the commands that need no server.
#[test]
fn offline_commands_do_what_the_table_says() {
    let work = tempfile::tempdir().expect("work dir");
    let cwd = work.path();
    let touch = shipped("config/scenarios/touch.toml");

    // render: frames and ground-truth masks, laid out for train/eval.
    let stdout = ok(
        cwd,
        &[
            "render",
            "--scenario",
            path_str(&touch),
            "--out",
            "render",
            "--frames",
            "6",
        ],
    );
    assert!(stdout.contains("rendered 6 stereo frames"), "{stdout}");
    for eye in ["left", "right"] {
        for sub in ["images", "masks-hand", "masks-objects", "classes"] {
            assert_eq!(
                files_in(&cwd.join("render").join(eye).join(sub)),
                6,
                "{eye}/{sub}"
            );
        }
    }
    let truth = std::fs::read_to_string(cwd.join("render/truth.jsonl")).expect("truth");
    assert_eq!(truth.lines().count(), 6);
    checked("render");

    // train: a model, its ROC as CSV and PNG.
    std::fs::create_dir(cwd.join("models")).expect("models dir");
    let stdout = ok(
        cwd,
        &[
            "train",
            "--images",
            "render/left/images",
            "--masks",
            "render/left/masks-hand",
            "--out",
            "models/left-hand.rcm",
            "--fpr-max",
            "0.05",
        ],
    );
    assert!(stdout.contains("chosen: passes="), "{stdout}");
    for file in [
        "left-hand.rcm",
        "left-hand.rcm.roc.csv",
        "left-hand.rcm.roc.png",
    ] {
        assert!(cwd.join("models").join(file).is_file(), "{file}");
    }
    checked("train");

    // eval: the final mask's and the raw decision's figures.
    let stdout = ok(
        cwd,
        &[
            "eval",
            "--model",
            "models/left-hand.rcm",
            "--images",
            "render/left/images",
            "--masks",
            "render/left/masks-hand",
        ],
    );
    let overall = stdout
        .lines()
        .find(|l| l.starts_with("overall tpr="))
        .unwrap_or_else(|| panic!("no overall line:\n{stdout}"));
    for figure in ["fpr=", "precision=", "f1=", "iou="] {
        assert!(overall.contains(figure), "{overall}");
    }
    checked("eval");

    // segment: regions and ellipses as JSON, with a trained model and a shipped one.
    for model in [
        cwd.join("models/left-hand.rcm"),
        shipped("config/models/left-hand.rcm"),
    ] {
        let stdout = ok(
            cwd,
            &[
                "segment",
                "--model",
                path_str(&model),
                "--frames",
                "render/left/images",
                "--out",
                "regions.json",
                "--repeat",
                "1",
            ],
        );
        let last = stdout.lines().last().unwrap_or_default();
        assert!(last.starts_with("ms_per_frame="), "{stdout}");
        let report: Value =
            serde_json::from_str(&std::fs::read_to_string(cwd.join("regions.json")).expect("json"))
                .expect("regions JSON");
        let frames = report["frames"].as_array().expect("frames");
        assert_eq!(frames.len(), 6);
        let hand = frames
            .iter()
            .flat_map(|f| f["regions"].as_array().into_iter().flatten())
            .find(|r| r["ellipse"]["major"].as_f64().is_some_and(|m| m > 10.0));
        assert!(hand.is_some(), "{} found no hand region", model.display());
    }
    checked("segment");

    // simulate: events as JSON lines, scored against the scenario.
    let stdout = ok(
        cwd,
        &[
            "simulate",
            "--scenario",
            path_str(&touch),
            "--db",
            "sim.sqlite3",
            "--events-out",
            "events.jsonl",
        ],
    );
    let score = stdout.lines().last().unwrap_or_default();
    assert!(score.starts_with("events precision="), "{stdout}");
    let figure = |name: &str| -> f64 {
        score
            .split_whitespace()
            .find_map(|w| w.strip_prefix(name))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no {name} in {score}"))
    };
    assert!(
        figure("precision=") > 0.99 && figure("recall=") > 0.99,
        "{score}"
    );
    let events = std::fs::read_to_string(cwd.join("events.jsonl")).expect("events");
    assert!(
        events.lines().any(|l| l.contains("\"touch_start\"")),
        "{events}"
    );
    checked("simulate");

    // ask --db: the answer sentence, or the whole reply.
    let question = "when did my hand touch the red one";
    let sentence = ok(cwd, &["ask", "--db", "sim.sqlite3", question]);
    assert!(sentence.trim().len() > 10, "{sentence}");
    let reply: Value = serde_json::from_str(&ok(
        cwd,
        &["ask", "--db", "sim.sqlite3", "--json", question],
    ))
    .expect("JSON reply");
    assert_eq!(reply["answer"].as_str(), Some(sentence.trim()));
    assert!(
        reply["matches"].as_array().is_some_and(|m| !m.is_empty()),
        "{reply}"
    );
    checked("ask");

    // scenarios generate: valid episode files, the same text for the same seed.
    let generate = |out: &str| {
        ok(
            cwd,
            &[
                "scenarios",
                "generate",
                "--seed",
                "1000000",
                "--count",
                "2",
                "--out",
                out,
            ],
        )
    };
    let stdout = generate("episodes");
    assert!(stdout.contains("generated 2 episodes"), "{stdout}");
    assert_eq!(files_in(&cwd.join("episodes")), 2);
    generate("again");
    for seed in ["1000000", "1000001"] {
        let file = format!("episode-{seed}.toml");
        let text = std::fs::read_to_string(cwd.join("episodes").join(&file)).expect("episode");
        ripley::camera::synthetic::Scenario::parse(&text, &file).expect("a valid scenario");
        let again = std::fs::read_to_string(cwd.join("again").join(&file)).expect("episode");
        assert_eq!(text, again);
    }

    // scenarios truth: the geometry's events as [[expect]] entries, which the scenario
    // takes back (touch.toml's red ball is touched 3.47 – 5.07 s by its geometry).
    let stdout = ok(
        cwd,
        &[
            "scenarios",
            "truth",
            path_str(&touch),
            "--kinds",
            "touch_start,touch_end",
        ],
    );
    assert!(
        stdout.contains("t = 3.47\nkind = \"touch_start\"\nobject = \"red\""),
        "{stdout}"
    );
    assert!(
        stdout.contains("t = 5.07\nkind = \"touch_end\"\nobject = \"red\""),
        "{stdout}"
    );
    assert_eq!(stdout.matches("[[expect]]").count(), 2, "{stdout}");
    let scene = std::fs::read_to_string(&touch).expect("touch.toml");
    let without: String = scene.split("[[expect]]").next().unwrap_or_default().into();
    let retold = ripley::camera::synthetic::Scenario::parse(&(without + &stdout), "retold")
        .expect("the printed entries are a scenario's [[expect]]");
    assert_eq!(retold.expect.len(), 2);
    checked("scenarios");

    // evaluate: the pipeline on them, the table, the summary line last.
    let stdout = ok(
        cwd,
        &["evaluate", "--episodes", "episodes", "--seeds", "test"],
    );
    let last = stdout.lines().last().unwrap_or_default();
    let figures = ripley::evaluation::summary_figures(last);
    assert!(last.starts_with("episodes=2 precision="), "{stdout}");
    for key in ripley::evaluation::SUMMARY_KEYS {
        assert!(figures.contains_key(key), "no {key} in {last}");
    }
    assert!(stdout.contains("| touch_start |"), "{stdout}");
    let out = ripley_in(
        cwd,
        &["evaluate", "--episodes", "episodes", "--seeds", "dev"],
        &[],
    );
    assert!(
        !out.status.success(),
        "no dev episodes there, yet it succeeded"
    );
    checked("evaluate");

    // record: both cameras of the config (the synthetic world), playable as a replay.
    let config = shipped("config/default.toml");
    let stdout = ok(
        cwd,
        &[
            "record",
            "--config",
            path_str(&config),
            "--out",
            "rec",
            "--seconds",
            "1",
        ],
    );
    assert!(stdout.contains("right frames"), "{stdout}");
    let replay = ripley::camera::replay::Replay::open(
        &cwd.join("rec"),
        ripley::camera::replay::ReplayOptions {
            speed: ripley::camera::replay::ReplaySpeed::Fast,
            pair_tolerance: ripley::pipeline::pairing::PairTolerance::Fixed(
                ripley::units::Seconds(0.02),
            ),
        },
    )
    .expect("the recording replays");
    // Every frame of both eyes: 1 s of the 15-fps demo.
    let stats = replay.stats();
    assert!(stats.pairs >= 14, "{stats:?}");
    assert_eq!(
        (stats.unpaired_left, stats.unpaired_right),
        (0, 0),
        "{stats:?}"
    );
    // The config is loaded as `serve` loads it: overrides and checks apply.
    let out = ripley_in(
        cwd,
        &[
            "record",
            "--config",
            path_str(&config),
            "--out",
            "rec2",
            "--seconds",
            "1",
        ],
        &[("RIPLEY__CAMERAS__SYNTHETIC__NOISE_SIGMA", "500")],
    );
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("cameras.synthetic.noise_sigma"), "{stderr}");
    checked("record");

    // calibrate: tests/calibration.rs runs it, the default build's refusal and, with
    // `--features opencv` (.ci/run), the real calibration of the OpenCV sample pairs;
    // tests/live_calibration.rs runs `calibrate --live` on a scenario with board views.
    // faces: tests/faces_real.rs runs it on the benchmark's portraits and checks its lines.
    assert_all_checked(&["serve", "train --live", "calibrate", "faces"]);
}

/// Fails unless every README command other than those `elsewhere` has been checked
/// by this test.
fn assert_all_checked(elsewhere: &[&str]) {
    let done = CHECKED.lock().unwrap_or_else(|p| p.into_inner()).clone();
    for (key, usage) in readme_commands() {
        if !elsewhere.contains(&key.as_str()) {
            assert!(
                done.contains(&key),
                "README's `ripley {usage}` has no check"
            );
        }
    }
}

/// A `ripley serve` child, killed when dropped.
struct Served {
    child: Child,
    base: String,
    log: PathBuf,
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

impl Served {
    /// `ripley serve ARGS` in `cwd`, listening on a free port given through the
    /// environment (so `args` can be as bare as a user types them).
    async fn start(cwd: &Path, args: &[&str]) -> Served {
        let port = free_port();
        let log = cwd.join(format!("serve-{port}.log"));
        let child = Command::new(env!("CARGO_BIN_EXE_ripley"))
            .current_dir(cwd)
            .arg("serve")
            .args(args)
            .env("RIPLEY__SERVER__BIND", format!("127.0.0.1:{port}"))
            .env_remove("RIPLEY_MODELS_DIR")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).expect("log file"))
            .spawn()
            .expect("ripley serve starts");
        let served = Served {
            child,
            base: format!("http://127.0.0.1:{port}"),
            log,
        };
        let client = reqwest::Client::new();
        let began = Instant::now();
        loop {
            let ready = client
                .get(format!("{}/v1/ready", served.base))
                .send()
                .await
                .is_ok_and(|r| r.status().is_success());
            if ready {
                return served;
            }
            assert!(
                began.elapsed() < READY_TIMEOUT,
                "serve {args:?} did not get ready; log:\n{}",
                served.log_text()
            );
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }

    /// Waits until the scene holds a green object.
    async fn wait_for_green(&self, client: &reqwest::Client) {
        let began = Instant::now();
        loop {
            let scene: Option<Value> =
                match client.get(format!("{}/v1/scene", self.base)).send().await {
                    Ok(response) => response.json().await.ok(),
                    Err(_) => None,
                };
            let green = scene
                .as_ref()
                .and_then(|s| s["objects"].as_array())
                .is_some_and(|objects| objects.iter().any(|o| o["colour"] == "green"));
            if green {
                return;
            }
            assert!(
                began.elapsed() < READY_TIMEOUT,
                "no green object in the scene; last {scene:?}; log:\n{}",
                self.log_text()
            );
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

/// One shell line of a README example: the words, as `sh` would split them (single
/// quotes only, as the README writes them), and the here-string after `<<<`.
#[derive(Debug, Clone)]
struct ShellLine {
    text: String,
    words: Vec<String>,
    stdin: Option<String>,
}

/// The `curl` and `websocat` lines of the README's `sh` blocks: continuation lines
/// joined, trailing comments dropped.
fn readme_examples() -> Vec<ShellLine> {
    let mut lines = Vec::new();
    let mut in_sh = false;
    let mut pending = String::new();
    for line in README.lines() {
        if line.starts_with("```") {
            in_sh = line.trim() == "```sh";
            continue;
        }
        if !in_sh {
            continue;
        }
        let code = strip_comment(line);
        if let Some(head) = code.trim_end().strip_suffix('\\') {
            pending.push_str(head);
            pending.push(' ');
            continue;
        }
        pending.push_str(code.trim_end());
        let joined = std::mem::take(&mut pending);
        let joined = joined.trim();
        if joined.starts_with("curl ") || joined.starts_with("websocat ") {
            lines.push(split_shell(joined));
        }
    }
    lines
}

/// `line` without a `#` comment that starts outside quotes after a space.
fn strip_comment(line: &str) -> &str {
    let mut quoted = false;
    let mut previous = ' ';
    for (i, c) in line.char_indices() {
        match c {
            '\'' => quoted = !quoted,
            '#' if !quoted && previous.is_whitespace() => return &line[..i],
            _ => {}
        }
        previous = c;
    }
    line
}

fn split_shell(text: &str) -> ShellLine {
    let (command, stdin) = match text.split_once("<<<") {
        Some((command, rest)) => (command, Some(split_words(rest).concat())),
        None => (text, None),
    };
    ShellLine {
        text: text.to_string(),
        words: split_words(command),
        stdin,
    }
}

fn split_words(text: &str) -> Vec<String> {
    let mut words = Vec::new();
    let mut word = String::new();
    let (mut quoted, mut in_word) = (false, false);
    for c in text.chars() {
        match c {
            '\'' => {
                quoted = !quoted;
                in_word = true;
            }
            c if c.is_whitespace() && !quoted => {
                if in_word {
                    words.push(std::mem::take(&mut word));
                }
                in_word = false;
            }
            c => {
                word.push(c);
                in_word = true;
            }
        }
    }
    if in_word {
        words.push(word);
    }
    words
}

const README_ADDRESS: &str = "localhost:8080";

/// What a curl line asks.
struct CurlRequest {
    url: String,
    headers: Vec<(String, String)>,
    body: Option<String>,
    output: Option<PathBuf>,
    /// `-X`: the method, when it is not curl's default.
    method: Option<reqwest::Method>,
}

fn curl_request(words: &[String], address: &str, cwd: &Path) -> CurlRequest {
    let mut request = CurlRequest {
        url: String::new(),
        headers: Vec::new(),
        body: None,
        output: None,
        method: None,
    };
    let mut words = words.iter().skip(1);
    while let Some(word) = words.next() {
        let mut value = || words.next().cloned().unwrap_or_default();
        match word.as_str() {
            "-s" => {}
            "-H" => {
                let header = value();
                let (name, v) = header.split_once(':').expect("a header is name: value");
                request.headers.push((name.trim().into(), v.trim().into()));
            }
            "-d" => request.body = Some(value()),
            "-X" => {
                let method = value();
                let method = reqwest::Method::from_bytes(method.as_bytes())
                    .unwrap_or_else(|_| panic!("curl -X {method} is not an HTTP method"));
                request.method = Some(method);
            }
            "-o" => request.output = Some(cwd.join(value())),
            other if other.starts_with('-') => panic!("curl option {other} is not understood here"),
            url => request.url = format!("http://{}", url.replacen(README_ADDRESS, address, 1)),
        }
    }
    request
}

/// Does what the curl line does, with reqwest; the JSON (or PNG bytes) of a 2xx answer.
async fn perform(client: &reqwest::Client, request: &CurlRequest, line: &str) -> Vec<u8> {
    // curl's default: POST with a body, GET without; `-X` overrides it.
    let method = request.method.clone().unwrap_or(match request.body {
        Some(_) => reqwest::Method::POST,
        None => reqwest::Method::GET,
    });
    let mut builder = client.request(method, &request.url);
    if let Some(body) = &request.body {
        builder = builder.body(body.clone());
    }
    for (name, value) in &request.headers {
        builder = builder.header(name, value);
    }
    let response = builder
        .send()
        .await
        .unwrap_or_else(|e| panic!("{line}: {e}"));
    let status = response.status();
    let bytes = response.bytes().await.expect("body").to_vec();
    assert!(
        status.is_success(),
        "{line}: {status} {}",
        String::from_utf8_lossy(&bytes)
    );
    bytes
}

/// What each README example must give: the checks of what its comment promises.
fn check_answer(request: &CurlRequest, bytes: &[u8], line: &str) {
    let path = request
        .url
        .split("/v1/")
        .nth(1)
        .unwrap_or_default()
        .split('?')
        .next()
        .unwrap_or_default();
    if path.ends_with(".png") {
        assert!(bytes.starts_with(b"\x89PNG"), "{line}: not a PNG");
        return;
    }
    let json: Value = serde_json::from_slice(bytes).unwrap_or_else(|e| panic!("{line}: {e}"));
    let required: &[&str] = match path {
        "ask" | "query" => &["answer", "matches", "understood"],
        "events" => &["events"],
        "scene" => &["objects", "hands"],
        "imagine" => &["object"],
        "head" => &["t_s", "head"],
        p if p.ends_with("/samples") => &["added", "status"],
        p if p.ends_with("/retrain") => &["retrain", "sweep"],
        other => panic!("{line}: no check for /v1/{other}"),
    };
    for key in required {
        assert!(json.get(key).is_some(), "{line}: no {key:?} in {json}");
    }
}

/// The websocat example with tokio-tungstenite: subscribe, then the server's answer.
async fn websocket_example(line: &ShellLine, address: &str) {
    let url = line
        .words
        .get(1)
        .map(|u| u.replacen(README_ADDRESS, address, 1))
        .expect("a ws:// address");
    let (mut socket, _) = tokio_tungstenite::connect_async(url.as_str())
        .await
        .unwrap_or_else(|e| panic!("{}: {e}", line.text));
    let message = line.stdin.clone().expect("a message after <<<");
    socket
        .send(tokio_tungstenite::tungstenite::Message::Text(
            message.into(),
        ))
        .await
        .expect("send");
    let reply = tokio::time::timeout(Duration::from_secs(10), socket.next())
        .await
        .expect("an answer within 10 s")
        .expect("a message")
        .expect("a good message");
    let reply: Value = serde_json::from_str(reply.to_text().expect("text")).expect("JSON");
    assert_eq!(reply["type"], "subscribed", "{}: {reply}", line.text);
}

fn copy_shipped_models(to: &Path) {
    std::fs::create_dir_all(to).expect("models dir");
    for entry in std::fs::read_dir(shipped("config/models")).expect("shipped models") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "rcm") {
            std::fs::copy(&path, to.join(path.file_name().expect("name"))).expect("copy");
        }
    }
}

/// `serve` with the README's curl and websocat lines, `ask --url` and `train --live`.
#[tokio::test(flavor = "multi_thread")]
async fn serve_answers_every_readme_example() {
    let work = tempfile::tempdir().expect("work dir");
    let cwd = work.path().to_path_buf();
    copy_shipped_models(&cwd.join("models"));
    let served = Served::start(&cwd, &["--data-dir", "data", "--models-dir", "models"]).await;
    let address = served.base.trim_start_matches("http://").to_string();
    let client = reqwest::Client::new();
    // The examples ask about the demo's objects: wait until the green one is in view.
    served.wait_for_green(&client).await;

    let examples = readme_examples();
    assert!(examples.len() >= 9, "{examples:?}");
    let curl_installed = Command::new("curl").arg("--version").output().is_ok();
    if !curl_installed {
        println!("curl is not installed: the README's curl lines run through reqwest only");
    }
    println!("websocat lines run through tokio-tungstenite");
    for line in &examples {
        if line.words[0] == "websocat" {
            websocket_example(line, &address).await;
            continue;
        }
        let request = curl_request(&line.words, &address, &cwd);
        let bytes = perform(&client, &request, &line.text).await;
        check_answer(&request, &bytes, &line.text);
        if curl_installed {
            let literal = line.text.replace(README_ADDRESS, &address);
            let out = Command::new("sh")
                .current_dir(&cwd)
                .args(["-c", &format!("{literal} --fail")])
                .output()
                .expect("sh runs");
            assert!(
                out.status.success(),
                "{literal}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
    }
    // The retrain example saves into the models folder given on the command line.
    assert!(cwd.join("models/left-hand.rcm.roc.png").is_file());
    assert!(cwd.join("roc.png").is_file());

    let out = ripley_in(
        &cwd,
        &[
            "ask",
            "--url",
            &served.base,
            "when did my hand touch the green one",
        ],
        &[],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!String::from_utf8_lossy(&out.stdout).trim().is_empty());

    let base = served.base.clone();
    let cwd_for_training = cwd.clone();
    let stdout = tokio::task::spawn_blocking(move || {
        ok(
            &cwd_for_training,
            &[
                "train",
                "--live",
                "--class",
                "hand",
                "--camera",
                "left",
                "--seconds",
                "1",
                "--url",
                &base,
                "--fpr-max",
                "0.05",
                "--pause",
                "0",
            ],
        )
    })
    .await
    .expect("train task");
    assert!(stdout.contains("chosen: passes="), "{stdout}");
    checked("train --live");
    checked("serve");
}

/// README's first command from a folder that holds nothing: the demo scenario and the
/// colour models come from the binary itself.
#[tokio::test(flavor = "multi_thread")]
async fn bare_serve_works_from_any_directory() {
    let work = tempfile::tempdir().expect("work dir");
    let served = Served::start(work.path(), &[]).await;
    let scene: Value = reqwest::get(format!("{}/v1/scene", served.base))
        .await
        .expect("scene")
        .json()
        .await
        .expect("scene JSON");
    assert!(scene.get("objects").is_some(), "{scene}");
    let log = served.log_text();
    assert!(log.contains("the models built into ripley"), "{log}");
    assert!(log.contains("the demo scenario built into ripley"), "{log}");
    assert!(
        work.path().join("data").is_dir(),
        "the store goes under ./data"
    );
}

/// A named models folder that is not there: the error names it and every place a
/// search would look.
#[test]
fn a_missing_models_folder_names_every_place_looked() {
    let work = tempfile::tempdir().expect("work dir");
    let out = ripley_in(
        work.path(),
        &[
            "simulate",
            "--scenario",
            path_str(&shipped("config/scenarios/touch.toml")),
            "--events-out",
            "e.jsonl",
        ],
        &[("RIPLEY__MODELS__DIR", "no-such-models")],
    );
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("models.dir = no-such-models"), "{stderr}");
    let cwd = work.path().canonicalize().expect("cwd");
    let exe_dir = Path::new(env!("CARGO_BIN_EXE_ripley"))
        .parent()
        .expect("exe dir");
    for place in [
        cwd.join("config/models"),
        exe_dir
            .parent()
            .expect("prefix")
            .join("share/ripley/models"),
        exe_dir.join("models"),
    ] {
        assert!(
            stderr.contains(&place.display().to_string()),
            "{place:?} not in {stderr}"
        );
    }
}
