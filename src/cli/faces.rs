//! `ripley faces`: the faces found in every image of a folder, with the detector's
//! cost. One line per image (`<name> faces=K` and each box as `x,y,w,h@score`); the
//! last line is exactly `faces images=N with_face=M ms_per_frame=X`, X the mean
//! detection time per image on one thread (decoding is not timed).

use super::segment::{list_frames, load_frame};
use anyhow::Context;
use regex::Regex;
use ripley::frame::{CameraId, Frame, SessionTime};
use ripley::vision::face::{FaceConfig, FaceDetector};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `ripley faces`.
#[derive(clap::Args, Debug)]
pub struct FacesArgs {
    /// Folder of images (PNG, PPM or JPEG), read in file-name order.
    #[arg(long)]
    pub images: PathBuf,
    /// Only images whose file stem matches this regular expression.
    #[arg(long)]
    pub select: Option<String>,
    /// The smallest face looked for, pixels (≥ 20 × --downscale).
    #[arg(long, default_value_t = 20)]
    pub min_face: u32,
    /// Shrink each image this many times before looking (the pipeline's `faces.downscale`).
    #[arg(long, default_value_t = 1)]
    pub downscale: u32,
}

/// Runs `ripley faces`.
pub fn run(args: FacesArgs) -> anyhow::Result<()> {
    let select = args
        .select
        .as_deref()
        .map(Regex::new)
        .transpose()
        .context("bad --select pattern")?;
    let config = FaceConfig {
        min_face_px: args.min_face,
        downscale: args.downscale,
        ..FaceConfig::default()
    };
    let mut detector = FaceDetector::new(config).context("cannot make the face detector")?;
    let mut paths = list_frames(&args.images)?;
    if let Some(select) = &select {
        paths.retain(|p| {
            p.file_stem()
                .and_then(|s| s.to_str())
                .is_some_and(|s| select.is_match(s))
        });
        anyhow::ensure!(
            !paths.is_empty(),
            "no image in {} matches --select {}",
            args.images.display(),
            select
        );
    }
    let (mut with_face, mut detect_s) = (0usize, 0.0f64);
    for path in &paths {
        let image = load_frame(path)?;
        let frame = Frame::new(
            CameraId::Left,
            0,
            SessionTime(0.0),
            image.width,
            image.height,
            image.rgb,
        )
        .with_context(|| format!("reading {}", image.name))?;
        let started = Instant::now();
        let faces = detector.detect(&frame);
        detect_s += started.elapsed().as_secs_f64();
        with_face += usize::from(!faces.is_empty());
        let boxes: Vec<String> = faces
            .iter()
            .map(|f| {
                format!(
                    "{:.0},{:.0},{:.0},{:.0}@{:.2}",
                    f.x, f.y, f.width, f.height, f.score
                )
            })
            .collect();
        println!("{} faces={} {}", image.name, faces.len(), boxes.join(" "));
    }
    println!(
        "faces images={} with_face={} ms_per_frame={:.2}",
        paths.len(),
        with_face,
        detect_s * 1e3 / paths.len() as f64
    );
    Ok(())
}
