//! What the campaign's examples share: their flags, and a real `ripley serve` child on
//! the demo scenario with its RSS.
#![allow(dead_code)] // each example uses its own part

use anyhow::{Context, bail};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `--name value` pairs of the command line, the binary's path taken out of them
/// (`--ripley PATH`; by default the `ripley` built beside the example).
pub struct Flags {
    /// The `ripley` binary to run.
    pub ripley: PathBuf,
    pairs: Vec<(String, String)>,
}

impl Flags {
    /// Reads the command line.
    pub fn parse() -> anyhow::Result<Flags> {
        let mut flags = Flags {
            ripley: std::env::current_exe()?
                .parent()
                .and_then(Path::parent)
                .context("the example runs from target/<profile>/examples")?
                .join("ripley"),
            pairs: Vec::new(),
        };
        let mut args = std::env::args().skip(1);
        while let Some(flag) = args.next() {
            let value = args
                .next()
                .with_context(|| format!("{flag} needs a value"))?;
            if flag == "--ripley" {
                flags.ripley = value.into();
            } else {
                flags.pairs.push((flag, value));
            }
        }
        Ok(flags)
    }

    /// The count given as `--name`, or `default`; any other flag is an error.
    pub fn count(&self, name: &str, default: usize, known: &[&str]) -> anyhow::Result<usize> {
        if let Some((unknown, _)) = self
            .pairs
            .iter()
            .find(|(flag, _)| !known.contains(&flag.as_str()))
        {
            bail!("unknown option {unknown}; known: {known:?} and --ripley");
        }
        match self.pairs.iter().rev().find(|(flag, _)| flag == name) {
            Some((_, value)) => value
                .parse()
                .with_context(|| format!("{name} {value}: not a count")),
            None => Ok(default),
        }
    }
}

/// A `ripley serve` child on the demo scenario, killed (SIGKILL) when dropped.
pub struct Server {
    child: Child,
    /// Where it listens.
    pub addr: SocketAddr,
}

impl Server {
    /// Starts `ripley` on `data_dir` with `env`, and waits until `/v1/health` answers
    /// 200 (with `token` as the bearer, if any).
    pub async fn start(
        ripley: &Path,
        data_dir: &Path,
        env: &[(&str, &str)],
        token: Option<&str>,
    ) -> anyhow::Result<Server> {
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let addr: SocketAddr = ([127, 0, 0, 1], port).into();
        let child = Command::new(ripley)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args([
                "serve",
                "--scenario",
                "config/scenarios/demo.toml",
                "--bind",
            ])
            .arg(addr.to_string())
            .arg("--data-dir")
            .arg(data_dir)
            .env("RUST_LOG", "warn")
            .env_remove("RIPLEY_API_TOKEN")
            .envs(env.iter().copied())
            .envs(token.map(|t| ("RIPLEY_API_TOKEN", t)))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .with_context(|| format!("{} serve", ripley.display()))?;
        let server = Server { child, addr };
        let began = Instant::now();
        while server.get_status("/v1/health", token).await != Some(200) {
            if began.elapsed() > Duration::from_secs(30) {
                bail!("ripley serve did not come up in 30 s");
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        Ok(server)
    }

    /// `http://ADDR`.
    pub fn base(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// The status of GET `path` (`None`: no answer).
    pub async fn get_status(&self, path: &str, token: Option<&str>) -> Option<u16> {
        let mut request = reqwest::Client::new().get(format!("{}{path}", self.base()));
        if let Some(token) = token {
            request = request.bearer_auth(token);
        }
        Some(request.send().await.ok()?.status().as_u16())
    }

    /// The server's resident set (VmRSS), MiB.
    pub fn rss_mib(&self) -> anyhow::Result<f64> {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id()))?;
        let kib: f64 = status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.split_whitespace().next())
            .context("no VmRSS line")?
            .parse()?;
        Ok(kib / 1024.0)
    }

    /// Whether the process still runs.
    pub fn alive(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// SIGKILL, and reap it.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.kill();
    }
}
