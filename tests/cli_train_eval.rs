//! `ripley train` and `ripley eval` end to end on a small synthetic dataset: a
//! skin-coloured hand shape on a blue table, with noise, written as PNG pairs.

use std::path::Path;
use std::process::Command;

const W: u32 = 80;
const H: u32 = 60;

fn write_dataset(dir: &Path, n: u32) {
    let (images, masks) = (dir.join("images"), dir.join("masks"));
    std::fs::create_dir_all(&images).unwrap();
    std::fs::create_dir_all(&masks).unwrap();
    for k in 0..n {
        // a 30x25 hand rectangle whose position moves from image to image
        let (x0, y0) = (5 + 7 * k, 4 + 5 * k);
        let inside = |x: u32, y: u32| (x0..x0 + 30).contains(&x) && (y0..y0 + 25).contains(&y);
        let noise = |x: u32, y: u32| ((x * 31 + y * 17 + k * 7) % 13) as u8;
        let img = image::RgbImage::from_fn(W, H, |x, y| {
            let n = noise(x, y);
            if inside(x, y) {
                image::Rgb([200 + n, 140 + n, 110 + n])
            } else {
                image::Rgb([30 + n, 50 + n, 150 + n])
            }
        });
        img.save(images.join(format!("s{k}.png"))).unwrap();
        let mask = image::GrayImage::from_fn(W, H, |x, y| {
            image::Luma([if inside(x, y) { 255 } else { 0 }])
        });
        mask.save(masks.join(format!("s{k}.png"))).unwrap();
    }
}

fn ripley(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_ripley"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn train_writes_model_csv_and_plot_and_eval_ends_with_the_overall_line() {
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path(), 4);
    let images = dir.path().join("images");
    let masks = dir.path().join("masks");
    let model = dir.path().join("left-hand.rcm");
    let (ok, stdout, stderr) = ripley(&[
        "train",
        "--images",
        images.to_str().unwrap(),
        "--masks",
        masks.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
    ]);
    assert!(ok, "train failed: {stderr}");
    assert!(stdout.contains("chosen: passes="), "{stdout}");
    assert!(model.exists());
    let csv = std::fs::read_to_string(dir.path().join("left-hand.rcm.roc.csv")).unwrap();
    assert!(csv.lines().count() > 10);
    let png = image::open(dir.path().join("left-hand.rcm.roc.png")).unwrap();
    assert!(png.width() > 100);

    let (ok, stdout, stderr) = ripley(&[
        "eval",
        "--model",
        model.to_str().unwrap(),
        "--images",
        images.to_str().unwrap(),
        "--masks",
        masks.to_str().unwrap(),
    ]);
    assert!(ok, "eval failed: {stderr}");
    let last = stdout.lines().last().unwrap();
    let re = regex::Regex::new(
        r"^overall tpr=(\d\.\d{4}) fpr=(\d\.\d{4}) precision=(\d\.\d{4}) f1=(\d\.\d{4}) iou=(\d\.\d{4})$",
    )
    .unwrap();
    let caps = re
        .captures(last)
        .unwrap_or_else(|| panic!("last line: {last}"));
    let f1: f64 = caps[4].parse().unwrap();
    // the colours separate cleanly; only block edges of the final mask cost pixels
    assert!(f1 > 0.9, "{stdout}");
    assert!(
        stdout.lines().any(|l| l.starts_with("s0 final tpr=")),
        "{stdout}"
    );

    // the baseline runs too, and a corrupt model is refused by name
    let (ok, _, _) = ripley(&[
        "eval",
        "--baseline-ycrcb",
        "--images",
        images.to_str().unwrap(),
        "--masks",
        masks.to_str().unwrap(),
    ]);
    assert!(ok);
    std::fs::write(&model, b"RIPLEYCM garbage").unwrap();
    let (ok, _, stderr) = ripley(&[
        "eval",
        "--model",
        model.to_str().unwrap(),
        "--images",
        images.to_str().unwrap(),
        "--masks",
        masks.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(stderr.contains("model file"), "{stderr}");
}
