//! `ripley render --scenario FILE --out DIR [--frames N]`: draws a scenario's stereo
//! frames with their ground truth, laid out so `ripley train --images DIR/left/images
//! --masks DIR/left/masks-hand` can use them directly (images and masks pair by file
//! stem; mask non-zero = foreground):
//!
//! ```text
//! DIR/{left,right}/images/NNNN.png         the camera's frame
//! DIR/{left,right}/masks-hand/NNNN.png     255 where the hand is
//! DIR/{left,right}/masks-objects/NNNN.png  255 where any object is
//! DIR/{left,right}/classes/NNNN.png        0 table, 1 hand, 2 + i object i
//! DIR/truth.jsonl                          per frame: time, hand tip and wrist, objects
//! DIR/events.json                          the ground-truth events of the geometry
//! ```

use super::common::load_config;
use anyhow::{Context, bail};
use ripley::camera::synthetic::truth::scenario_truth;
use ripley::camera::synthetic::{RenderedView, Scenario, SyntheticWorld};
use ripley::frame::CameraId;
use ripley::geometry::Rig;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Arguments of `ripley render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// The scenario file (TOML).
    #[arg(long)]
    pub scenario: PathBuf,
    /// The folder to write into (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Render only this many frames, spread evenly over the scenario (default: all).
    #[arg(long)]
    pub frames: Option<u64>,
    /// A config file (with `RIPLEY__…` overrides): its `[rig]` and `[cameras.synthetic]`
    /// are drawn.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// One line of `truth.jsonl`.
#[derive(serde::Serialize)]
struct TruthLine<'a> {
    frame: u64,
    stem: &'a str,
    t_s: f64,
    hand: Option<HandLine>,
    objects: Vec<ObjectLine<'a>>,
}

#[derive(serde::Serialize)]
struct HandLine {
    tip: [f64; 3],
    wrist: [f64; 3],
}

#[derive(serde::Serialize)]
struct ObjectLine<'a> {
    name: &'a str,
    class: u8,
    centre: [f64; 3],
    held: bool,
}

/// The frame indices to draw: all, or `n` spread evenly from the first to the last.
pub fn frame_selection(total: u64, n: Option<u64>) -> Vec<u64> {
    match n {
        None => (0..total).collect(),
        Some(n) if n >= total => (0..total).collect(),
        Some(0) => Vec::new(),
        Some(1) => vec![0],
        Some(n) => (0..n)
            .map(|k| ((k as f64) * (total - 1) as f64 / (n - 1) as f64).round() as u64)
            .collect(),
    }
}

fn write_png(
    path: &Path,
    bytes: &[u8],
    width: u32,
    height: u32,
    colour: image::ExtendedColorType,
) -> anyhow::Result<()> {
    image::save_buffer(path, bytes, width, height, colour)
        .with_context(|| format!("cannot write {}", path.display()))
}

fn write_eye(dir: &Path, stem: &str, view: &RenderedView) -> anyhow::Result<()> {
    let (w, h) = (view.frame.width, view.frame.height);
    let png = format!("{stem}.png");
    write_png(
        &dir.join("images").join(&png),
        view.frame.pixels(),
        w,
        h,
        image::ExtendedColorType::Rgb8,
    )?;
    write_png(
        &dir.join("masks-hand").join(&png),
        &view.hand_mask(),
        w,
        h,
        image::ExtendedColorType::L8,
    )?;
    write_png(
        &dir.join("masks-objects").join(&png),
        &view.objects_mask(),
        w,
        h,
        image::ExtendedColorType::L8,
    )?;
    write_png(
        &dir.join("classes").join(&png),
        &view.classes,
        w,
        h,
        image::ExtendedColorType::L8,
    )?;
    Ok(())
}

/// Runs the command.
pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let scenario = Arc::new(Scenario::load(&args.scenario)?);
    let config = load_config(args.config.as_deref())?;
    let synthetic = &config.cameras.synthetic;
    synthetic.validate()?;
    let ideal = Rig::from_config(&config.rig)?;
    let rig = scenario.world_rig(&ideal);

    let frames = frame_selection(scenario.frame_count(), args.frames);
    if frames.is_empty() {
        bail!("--frames 0 renders nothing");
    }
    for camera in CameraId::BOTH {
        for sub in ["images", "masks-hand", "masks-objects", "classes"] {
            let dir = args.out.join(camera.as_str()).join(sub);
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
    }
    let truth_path = args.out.join("truth.jsonl");
    let mut truth = std::io::BufWriter::new(
        std::fs::File::create(&truth_path)
            .with_context(|| format!("cannot create {}", truth_path.display()))?,
    );

    let mut world = SyntheticWorld::new(Arc::clone(&scenario), rig.clone(), synthetic);
    let progress = indicatif::ProgressBar::new(frames.len() as u64);
    for &index in &frames {
        let view = world.render(index)?;
        let stem = format!("{index:04}");
        for camera in CameraId::BOTH {
            write_eye(&args.out.join(camera.as_str()), &stem, view.eye(camera))?;
        }
        let line = TruthLine {
            frame: index,
            stem: &stem,
            t_s: view.state.t.0,
            hand: view.state.hand.map(|h| HandLine {
                tip: [h.tip.x, h.tip.y, h.tip.z],
                wrist: [h.wrist.x, h.wrist.y, h.wrist.z],
            }),
            objects: scenario
                .objects
                .iter()
                .zip(&view.state.objects)
                .enumerate()
                .map(|(i, (o, p))| ObjectLine {
                    name: &o.name,
                    class: ripley::camera::synthetic::object_class(i),
                    centre: [p.centre.x, p.centre.y, p.centre.z],
                    held: p.held_by.is_some(),
                })
                .collect(),
        };
        serde_json::to_writer(&mut truth, &line)?;
        truth.write_all(b"\n")?;
        progress.inc(1);
    }
    progress.finish_and_clear();
    truth.flush()?;

    let events = scenario_truth(&scenario, &ideal);
    let events_path = args.out.join("events.json");
    std::fs::write(&events_path, serde_json::to_string_pretty(&events)?)
        .with_context(|| format!("cannot write {}", events_path.display()))?;
    println!(
        "rendered {} stereo frames of '{}' into {} ({} ground-truth events)",
        frames.len(),
        scenario.name,
        args.out.display(),
        events.len()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_spread_over_the_whole_scenario() {
        assert_eq!(frame_selection(181, Some(5)), vec![0, 45, 90, 135, 180]);
        assert_eq!(frame_selection(3, None), vec![0, 1, 2]);
        assert_eq!(frame_selection(3, Some(10)), vec![0, 1, 2]);
        assert_eq!(frame_selection(100, Some(1)), vec![0]);
    }
}
