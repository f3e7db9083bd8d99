//! `ripley train --live`: the seed's trainmodel (2.2) against a running service. The
//! person holds the hand (or an object) in the middle of the view while the service
//! samples it for N seconds, takes it away while the background is sampled for N
//! seconds; the service retrains, tunes by an ROC sweep and swaps the model into the
//! running segmenter. All over the HTTP API (`/v1/training/...`), so it works the same
//! against a service on another machine.

use super::progress;
use super::train::chosen_line;
use anyhow::{Context, bail};
use reqwest::{Client, Method, RequestBuilder, StatusCode};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The service's address when none is given: `ripley serve`'s default bind.
pub const DEFAULT_URL: &str = "http://127.0.0.1:8080";
/// Longest a request to the service may take.
const REQUEST_TIMEOUT: Duration = Duration::from_secs(30);

/// `ripley train --live` options.
#[derive(clap::Args, Debug)]
pub struct LiveArgs {
    /// Train from a running service's live view (the seed's trainmodel), instead of
    /// image and mask files.
    #[arg(long)]
    pub live: bool,
    /// The model class to train (`hand` or `objects`).
    #[arg(long, default_value = "hand", requires = "live")]
    pub class: String,
    /// The camera whose model is trained (`left` or `right`: each eye has its own).
    #[arg(long, default_value = "left", requires = "live")]
    pub camera: String,
    /// Seconds of foreground sampling, then as many of background.
    #[arg(long, default_value_t = 5.0, requires = "live")]
    pub seconds: f64,
    /// The service.
    #[arg(long, default_value = DEFAULT_URL, requires = "live")]
    pub url: String,
    /// Bearer token of the service (needed off loopback).
    #[arg(
        long,
        env = "RIPLEY_API_TOKEN",
        hide_env_values = true,
        requires = "live"
    )]
    pub token: Option<String>,
    /// Samples a second (each takes the camera's newest frame).
    #[arg(long, default_value_t = 4.0, requires = "live")]
    pub rate: f64,
    /// Seconds to get ready before each phase.
    #[arg(long, default_value_t = 3.0, requires = "live")]
    pub pause: f64,
    /// Also write the model and its ROC into the service's models directory.
    #[arg(long, requires = "live")]
    pub save: bool,
    /// Add the counts of the model in use to the samples' (default: from the samples alone).
    #[arg(long, requires = "live")]
    pub merge: bool,
    /// Keep the samples the service already holds for this class (default: start afresh).
    #[arg(long, requires = "live")]
    pub keep_samples: bool,
    /// Download the ROC plot to this file.
    #[arg(long, requires = "live")]
    pub roc_out: Option<PathBuf>,
}

/// A client of one class's training routes.
struct Service {
    client: Client,
    base: String,
    token: Option<String>,
}

impl Service {
    fn request(&self, method: Method, path: &str) -> RequestBuilder {
        let r = self.client.request(method, format!("{}{path}", self.base));
        match &self.token {
            Some(t) => r.bearer_auth(t),
            None => r,
        }
    }

    /// Sends `request` and returns the JSON body of a success, or the service's error
    /// message.
    async fn json(&self, what: &str, request: RequestBuilder) -> anyhow::Result<Value> {
        let response = request
            .send()
            .await
            .with_context(|| format!("{what}: cannot reach the service at {}", self.base))?;
        let status = response.status();
        let body: Value = response
            .json()
            .await
            .with_context(|| format!("{what}: the service answered {status} without JSON"))?;
        if !status.is_success() {
            let message = body["error"]["message"].as_str().unwrap_or("no message");
            bail!("{what}: the service answered {status}: {message}");
        }
        Ok(body)
    }

    async fn bytes(&self, what: &str, request: RequestBuilder) -> anyhow::Result<Vec<u8>> {
        let response = request
            .send()
            .await
            .with_context(|| format!("{what}: cannot reach the service at {}", self.base))?;
        let status = response.status();
        if status != StatusCode::OK {
            bail!("{what}: the service answered {status}");
        }
        Ok(response
            .bytes()
            .await
            .with_context(|| what.to_string())?
            .to_vec())
    }
}

fn check(args: &LiveArgs) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        bail!("--seconds must be positive, got {}", args.seconds);
    }
    if !(args.rate.is_finite() && args.rate > 0.0 && args.rate <= 30.0) {
        bail!(
            "--rate must be in (0, 30] samples a second, got {}",
            args.rate
        );
    }
    if !(args.pause.is_finite() && args.pause >= 0.0) {
        bail!("--pause must be 0 or more seconds, got {}", args.pause);
    }
    Ok(())
}

/// The V4L2 controls in force on `camera`, in words, from `/v1/health`.
fn controls_line(camera: &str, health: &Value) -> String {
    let controls = health["cameras"]
        .as_array()
        .and_then(|eyes| eyes.iter().find(|eye| eye["camera"] == camera))
        .and_then(|eye| eye["controls"].as_array());
    match controls {
        None => format!("controls in force on the {camera} camera: not reported by the service"),
        Some(controls) if controls.is_empty() => format!(
            "controls in force on the {camera} camera: none set (the camera's own, automatic settings)"
        ),
        Some(controls) => {
            let listed: Vec<String> = controls
                .iter()
                .map(|c| {
                    let name = c["name"].as_str().unwrap_or("?");
                    let asked = c["asked"].as_i64().unwrap_or_default();
                    match c["read_back"].as_i64() {
                        Some(held) if held == asked => format!("{name}={asked}"),
                        Some(held) => format!("{name}={asked} (the camera holds {held})"),
                        None => format!("{name}={asked} (not read back)"),
                    }
                })
                .collect();
            format!(
                "controls in force on the {camera} camera: {}",
                listed.join(", ")
            )
        }
    }
}

/// What to hold in the middle of the view, in words.
fn subject(class: &str) -> &'static str {
    if class == "hand" {
        "your hand"
    } else {
        "an object"
    }
}

async fn countdown(seconds: f64) {
    if seconds > 0.0 {
        tokio::time::sleep(Duration::from_secs_f64(seconds)).await;
    }
}

/// Samples `label` at `rate` for `seconds`; returns the samples taken.
async fn sample_phase(
    service: &Service,
    path: &str,
    label: &str,
    seconds: f64,
    rate: f64,
) -> anyhow::Result<u64> {
    let steps = (seconds * rate).ceil().max(1.0) as usize;
    let interval = Duration::from_secs_f64(1.0 / rate);
    let bar = progress::bar(steps, label);
    let start = Instant::now();
    let mut last_seq = None;
    let mut distinct = 0u64;
    for step in 0..steps {
        let reply = service
            .json(
                &format!("sampling {label}"),
                service
                    .request(Method::POST, &format!("{path}/samples"))
                    .json(&json!({ "label": label })),
            )
            .await?;
        let seq = reply["frame_seq"].as_u64();
        if seq != last_seq {
            distinct += 1;
            last_seq = seq;
        }
        bar.inc(1);
        // Paced from the start, so slow requests do not stretch the phase.
        let next = interval.mul_f64((step + 1) as f64);
        if let Some(wait) = next.checked_sub(start.elapsed()) {
            tokio::time::sleep(wait).await;
        }
    }
    bar.finish_and_clear();
    Ok(distinct)
}

/// Runs `ripley train --live`.
pub fn run(args: LiveArgs, fpr_max: Option<f64>) -> anyhow::Result<()> {
    check(&args)?;
    let client = Client::builder()
        .timeout(REQUEST_TIMEOUT)
        .build()
        .context("cannot build the HTTP client")?;
    let service = Service {
        client,
        base: args.url.trim_end_matches('/').to_string(),
        token: args.token.clone(),
    };
    super::common::runtime()?.block_on(async move {
        let path = format!("/v1/training/{}/{}", args.camera, args.class);
        let what = format!("{}-{}", args.camera, args.class);
        // Fails early, with the service's words, on a wrong camera, class or address.
        service
            .json("checking the service", service.request(Method::GET, &path))
            .await?;
        let health = service
            .json("reading the service's health", service.request(Method::GET, "/v1/health"))
            .await?;
        // The model learns the colours these controls give; say which they were.
        println!("{}", controls_line(&args.camera, &health));
        if !args.keep_samples {
            service
                .json(
                    "clearing old samples",
                    service.request(Method::DELETE, &format!("{path}/samples")),
                )
                .await?;
        }
        println!(
            "Place {} in the middle of the {} view and keep it there; sampling starts in {:.0} s.",
            subject(&args.class),
            args.camera,
            args.pause
        );
        countdown(args.pause).await;
        let fg = sample_phase(&service, &path, "foreground", args.seconds, args.rate).await?;
        println!(
            "foreground: {fg} frames. Now take it away (leave the table as it is); background sampling starts in {:.0} s.",
            args.pause
        );
        countdown(args.pause).await;
        let bg = sample_phase(&service, &path, "background", args.seconds, args.rate).await?;
        println!("background: {bg} frames. Retraining {what}…");
        let mut body = json!({ "merge": args.merge, "save": args.save });
        if let Some(cap) = fpr_max {
            body["fpr_max"] = json!(cap);
        }
        let reply = service
            .json(
                "retraining",
                service
                    .request(Method::POST, &format!("{path}/retrain"))
                    .json(&body),
            )
            .await?;
        let retrain = &reply["retrain"];
        let c = &retrain["chosen"];
        let figure = |k: &str| c[k].as_f64().unwrap_or(f64::NAN);
        println!(
            "{}",
            chosen_line(
                c["passes"].as_u64().unwrap_or(0),
                figure("prior_fg"),
                [figure("tpr"), figure("fpr"), figure("precision"), figure("f1"), figure("iou")],
            )
        );
        println!("{what} is in use on {} (no restart needed)", service.base);
        let roc_path = retrain["roc_png"].as_str().unwrap_or_default();
        let roc_url = format!("{}{roc_path}", service.base);
        match retrain["saved"]["model"].as_str() {
            Some(model) => println!(
                "saved on the service: {model}; ROC {}",
                retrain["saved"]["roc_png"].as_str().unwrap_or_default()
            ),
            None => println!("not saved (pass --save to keep it); ROC at {roc_url}"),
        }
        if let Some(out) = &args.roc_out {
            let png = service
                .bytes("downloading the ROC", service.request(Method::GET, roc_path))
                .await?;
            std::fs::write(out, png).with_context(|| format!("writing {}", out.display()))?;
            println!("ROC saved to {}", out.display());
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_controls_line_names_each_control_and_what_the_camera_holds() {
        let health = json!({ "cameras": [
            { "camera": "left", "controls": [
                { "name": "exposure_auto", "asked": 1, "read_back": 1 },
                { "name": "exposure_absolute", "asked": 250, "read_back": 248 },
                { "name": "gain", "asked": 0, "read_back": null },
            ] },
            { "camera": "right", "controls": [] },
        ] });
        assert_eq!(
            controls_line("left", &health),
            "controls in force on the left camera: exposure_auto=1, exposure_absolute=250 (the camera holds 248), gain=0 (not read back)"
        );
        assert_eq!(
            controls_line("right", &health),
            "controls in force on the right camera: none set (the camera's own, automatic settings)"
        );
        assert!(controls_line("left", &json!({})).contains("not reported"));
    }
}
