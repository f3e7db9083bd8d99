//! `ripley calibrate` (feature `opencv`):
//! * against the peer — OpenCV's own `findChessboardCorners` / `cornerSubPix` /
//!   `calibrateCamera` / `stereoCalibrate` from Python (`calibration/opencv_peer.py`)
//!   on the 13 real pairs of `../shared/data/opencv-stereo-chessboard`: intrinsics
//!   within 0.5 %, baseline within 1 % and 0.5°, RMS at most 0.05 px above the peer's;
//! * a view without a board is rejected by name, and the rest still calibrate;
//! * a corrupt calibration file is refused, naming the key;
//! * `--table` on boards rendered through a known pinhole pair at a known pose on the
//!   table: the head's pose comes back.
//!
//! The real images and the Python peer are skipped without them, required under CI
//! (CI=true). Without the feature, only the test that the command names how to get it
//! runs.

#[cfg(feature = "opencv")]
mod common;

use std::process::Command;

fn ripley() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ripley"))
}

#[cfg(not(feature = "opencv"))]
#[test]
fn without_the_feature_the_command_names_how_to_get_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = ripley()
        .args(["calibrate", "--board", "9x6", "--square-mm", "25"])
        .arg("--left")
        .arg(dir.path())
        .arg("--right")
        .arg(dir.path())
        .arg("--out")
        .arg(dir.path().join("c.toml"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    for needle in [
        "apt install libopencv-dev clang libclang-dev",
        "cargo build --features opencv",
    ] {
        assert!(stderr.contains(needle), "{needle} not in {stderr}");
    }
}

/// `ripley simulate` with `[rig] calibration` naming `calibration`; its output.
fn simulate_with_calibration(dir: &std::path::Path, calibration: &str) -> std::process::Output {
    let file = dir.join("stereo.toml");
    std::fs::write(&file, calibration).unwrap();
    let config = dir.join("ripley.toml");
    std::fs::write(&config, "[rig]\ncalibration = \"stereo.toml\"\n").unwrap();
    ripley()
        .arg("simulate")
        .arg("--config")
        .arg(&config)
        .args(["--scenario", "config/scenarios/touch.toml"])
        .arg("--db")
        .arg(dir.join("run.sqlite3"))
        .arg("--events-out")
        .arg(dir.join("events.jsonl"))
        .output()
        .unwrap()
}

/// A calibration of the default rig's 720×480 eyes (an ideal pair, written as
/// `ripley calibrate` writes it).
fn default_rig_calibration() -> ripley::calibration::Calibration {
    use ripley::calibration::{Board, Calibration, MeasuredEye, MeasuredPair};
    let eye = MeasuredEye::pinhole(469.1, 359.5, 239.5);
    let measured = MeasuredPair {
        image_width: 720,
        image_height: 480,
        board: Board {
            columns: 9,
            rows: 6,
            square_m: 0.025,
        },
        pairs: 10,
        left: eye,
        right: eye,
        rotation: nalgebra::Rotation3::identity(),
        translation_m: nalgebra::Vector3::new(-0.12, 0.0, 0.0),
        rms_px: 0.25,
    };
    Calibration::rectified(&measured, 469.1)
}

/// A calibration file that cannot be read, is damaged, or is of another image size
/// stops the start, naming the file and what is wrong; a good one runs.
#[test]
fn the_pipeline_refuses_a_bad_calibration_file_naming_the_problem() {
    let good = default_rig_calibration().to_toml().unwrap();
    let cases = [
        (
            "format = \"ripley-calibration-1\"\n".to_string(),
            "missing field",
        ),
        (
            good.replace("image_width = 720", "image_width = 640"),
            "640x480",
        ),
        (
            good.replacen("[1.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]", 1),
            "rectification",
        ),
        (good.replace("fy = 469.1", "fy = 0.0"), "left.fy"),
    ];
    for (text, needle) in cases {
        let dir = tempfile::tempdir().unwrap();
        let out = simulate_with_calibration(dir.path(), &text);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{needle}: started with a bad file");
        assert!(
            stderr.contains("rig.calibration") && stderr.contains("stereo.toml"),
            "{needle}: the error names neither key nor file: {stderr}"
        );
        assert!(stderr.contains(needle), "{needle} not in {stderr}");
    }
    let dir = tempfile::tempdir().unwrap();
    let out = simulate_with_calibration(dir.path(), &good);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "a good calibration file refused: {stderr}"
    );
}

#[cfg(feature = "opencv")]
mod with_opencv {
    use super::common::requirements::{require_python_modules, require_shared};
    use super::common::run_ok;
    use super::ripley;
    use nalgebra::{Matrix3, Rotation3, Vector3};
    use ripley::calibration::{Board, Calibration, MeasuredEye, MeasuredPair};
    use serde_json::Value;
    use std::path::{Path, PathBuf};
    use std::process::{Command, Output};

    const INSTALL_HINT: &str = "pip install numpy opencv-python-headless pyyaml";
    const DATA: &str = "data/opencv-stereo-chessboard";

    fn calibrate(left: &Path, right: &Path, square_mm: &str, out: &Path) -> Command {
        let mut c = ripley();
        c.args(["calibrate", "--board", "9x6", "--square-mm", square_mm])
            .arg("--left")
            .arg(left)
            .arg("--right")
            .arg(right)
            .arg("--out")
            .arg(out);
        c
    }

    /// The key=value pairs of the summary line, which must be the last.
    fn summary(stdout: &str) -> Vec<(String, f64)> {
        let last = stdout.lines().last().unwrap_or_default();
        let rest = last
            .strip_prefix("calibration ")
            .unwrap_or_else(|| panic!("last line is not the summary: {last:?}"));
        let pairs: Vec<(String, f64)> = rest
            .split(' ')
            .map(|kv| {
                let (k, v) = kv
                    .split_once('=')
                    .unwrap_or_else(|| panic!("{kv:?} in {last:?}"));
                (
                    k.to_string(),
                    v.parse().unwrap_or_else(|_| panic!("{kv:?}")),
                )
            })
            .collect();
        let keys: Vec<&str> = pairs.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(keys, ["pairs", "rms_px", "fx", "fy", "baseline"], "{last}");
        pairs
    }

    fn value(summary: &[(String, f64)], key: &str) -> f64 {
        summary
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| *v)
            .unwrap()
    }

    fn number(v: &Value, path: &[&str]) -> f64 {
        let mut at = v;
        for p in path {
            at = &at[*p];
        }
        at.as_f64()
            .unwrap_or_else(|| panic!("peer's {path:?} is not a number: {v}"))
    }

    fn real_pairs(test: &str) -> Option<PathBuf> {
        let data = require_shared(test, DATA)?;
        if !require_python_modules(test, &["numpy", "cv2", "yaml"], INSTALL_HINT) {
            return None;
        }
        Some(data)
    }

    #[test]
    fn agrees_with_opencv_on_the_real_stereo_pairs() {
        let Some(data) = real_pairs("calibration::agrees_with_opencv") else {
            return;
        };
        let (left, right) = (data.join("left"), data.join("right"));
        // Square side 1 mm: every length below is in squares, as SOURCE.md's figures.
        let peer: Value = serde_json::from_str(&run_ok(
            Command::new("python3")
                .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/calibration/opencv_peer.py"))
                .arg("--left")
                .arg(&left)
                .arg("--right")
                .arg(&right)
                .args(["--square", "1.0"]),
        ))
        .expect("the peer prints JSON");
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("stereo.toml");
        let stdout = run_ok(&mut calibrate(&left, &right, "1", &file));
        let line = summary(&stdout);
        let ours = Calibration::load(&file).expect("the written file loads");

        assert_eq!(value(&line, "pairs"), number(&peer, &["pairs"]));
        assert_eq!(ours.pairs as f64, number(&peer, &["pairs"]));
        for (eye, mine) in [("left", &ours.left), ("right", &ours.right)] {
            for (key, v) in [
                ("fx", mine.fx),
                ("fy", mine.fy),
                ("cx", mine.cx),
                ("cy", mine.cy),
            ] {
                let theirs = number(&peer, &[eye, key]);
                let relative = (v - theirs).abs() / theirs;
                assert!(
                    relative <= 0.005,
                    "{eye} {key}: ours {v}, peer {theirs} ({:.3} %)",
                    relative * 100.0
                );
            }
        }
        let t_ours = Vector3::from(ours.stereo.translation_m) * 1000.0; // metres → squares
        let t_peer: Vec<f64> = peer["translation"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let t_peer = Vector3::new(t_peer[0], t_peer[1], t_peer[2]);
        let length_error = (t_ours.norm() - t_peer.norm()).abs() / t_peer.norm();
        assert!(length_error <= 0.01, "baseline {t_ours} vs peer {t_peer}");
        let angle_deg = t_ours.angle(&t_peer).to_degrees();
        assert!(
            angle_deg <= 0.5,
            "baseline direction {angle_deg}° off: {t_ours} vs {t_peer}"
        );
        let peer_rms = number(&peer, &["rms_px"]);
        assert!(
            ours.stereo.rms_px <= peer_rms + 0.05,
            "rms {} vs peer {peer_rms}",
            ours.stereo.rms_px
        );
        // The summary line says what the file holds.
        assert!((value(&line, "fx") - ours.left.fx).abs() < 1e-3);
        assert!((value(&line, "fy") - ours.left.fy).abs() < 1e-3);
        assert!((value(&line, "rms_px") - ours.stereo.rms_px).abs() < 1e-4);
        assert!((value(&line, "baseline") - t_ours.norm()).abs() < 1e-3);
        // Every kept view's RMS is printed.
        assert_eq!(
            stdout.lines().filter(|l| l.starts_with("view ")).count(),
            13
        );
        // Each eye's camera_info, read as ROS reads it, with this calibration's numbers.
        for (eye, mine) in [("left", &ours.left), ("right", &ours.right)] {
            let info: Value = serde_json::from_str(&run_ok(
                Command::new("python3")
                    .arg(
                        Path::new(env!("CARGO_MANIFEST_DIR"))
                            .join("tests/calibration/camera_info_read.py"),
                    )
                    .arg(dir.path().join(format!("stereo.{eye}.yaml"))),
            ))
            .expect("the reader prints JSON");
            assert_eq!(info["name"], eye);
            assert_eq!(info["model"], "plumb_bob");
            assert_eq!(
                (info["width"].as_u64(), info["height"].as_u64()),
                (Some(640), Some(480))
            );
            let flat = |key: &str| -> Vec<f64> {
                info[key]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect()
            };
            let k = mine.camera_matrix();
            let want: Vec<(&str, Vec<f64>)> = vec![
                ("K", k.transpose().iter().copied().collect()),
                ("D", mine.distortion.to_vec()),
                ("R", mine.rectification.iter().flatten().copied().collect()),
                ("P", mine.projection.iter().flatten().copied().collect()),
            ];
            for (key, want) in want {
                let got = flat(key);
                assert_eq!(got.len(), want.len(), "{eye} {key}: {got:?}");
                for (g, w) in got.iter().zip(&want) {
                    assert!(
                        (g - w).abs() <= 1e-9 * w.abs().max(1.0),
                        "{eye} {key}: {got:?} vs {want:?}"
                    );
                }
            }
        }
    }

    /// Folders `l` and `r` in `dir` holding the real pairs numbered `numbers`.
    fn real_pair_folders(data: &Path, dir: &Path, numbers: &[&str]) -> (PathBuf, PathBuf) {
        let (left, right) = (dir.join("l"), dir.join("r"));
        for (eye, folder) in [("left", &left), ("right", &right)] {
            std::fs::create_dir(folder).unwrap();
            for n in numbers {
                let name = format!("{eye}{n}.jpg");
                std::fs::copy(data.join(eye).join(&name), folder.join(&name)).unwrap();
            }
        }
        (left, right)
    }

    #[test]
    fn a_view_without_a_board_is_rejected_by_name() {
        let Some(data) = real_pairs("calibration::a_view_without_a_board") else {
            return;
        };
        let dir = tempfile::tempdir().unwrap();
        let (left, right) = real_pair_folders(&data, dir.path(), &["01", "02", "03", "04", "05"]);
        for (eye, folder) in [("left", &left), ("right", &right)] {
            // Five real pairs, and a sixth of no board at all: a smooth gradient.
            let gradient =
                image::GrayImage::from_fn(640, 480, |x, y| image::Luma([((x + y) / 5) as u8]));
            gradient.save(folder.join(format!("{eye}99.png"))).unwrap();
        }
        let stdout = run_ok(&mut calibrate(
            &left,
            &right,
            "25",
            &dir.path().join("c.toml"),
        ));
        assert!(
            stdout.contains(
                "rejected left99.png|right99.png: the board's corners were not found in the left image"
            ),
            "{stdout}"
        );
        assert_eq!(value(&summary(&stdout), "pairs"), 5.0, "{stdout}");
    }

    #[test]
    fn a_pair_whose_board_moved_between_the_eyes_and_a_pair_of_another_size_are_rejected() {
        let Some(data) = real_pairs("calibration::a_pair_whose_board_moved") else {
            return;
        };
        let dir = tempfile::tempdir().unwrap();
        let numbers = ["01", "02", "03", "04", "05", "06", "07"];
        let (left, right) = real_pair_folders(&data, dir.path(), &numbers);
        for (eye, folder) in [("left", &left), ("right", &right)] {
            // Pair 98: the board in both eyes, but the images at half size.
            let half = image::open(data.join(eye).join(format!("{eye}08.jpg")))
                .unwrap()
                .resize_exact(320, 240, image::imageops::FilterType::Triangle);
            half.save(folder.join(format!("{eye}98.png"))).unwrap();
        }
        // Pair 09: the right eye's image is pair 11's: the board moved between the
        // exposures, its corners are found in both eyes, and the pair cannot agree.
        std::fs::copy(data.join("left/left09.jpg"), left.join("left09.jpg")).unwrap();
        std::fs::copy(data.join("right/right11.jpg"), right.join("right09.jpg")).unwrap();
        let stdout = run_ok(&mut calibrate(
            &left,
            &right,
            "25",
            &dir.path().join("c.toml"),
        ));
        assert!(
            stdout.contains(
                "rejected left98.png|right98.png: the left image is 320×240, unlike the first view's"
            ),
            "{stdout}"
        );
        let outlier = stdout
            .lines()
            .find(|l| l.starts_with("rejected left09.jpg|right09.jpg: reprojection RMS "))
            .unwrap_or_else(|| panic!("pair 09 not rejected as an outlier:\n{stdout}"));
        assert!(outlier.contains("px is an outlier (limit "), "{outlier}");
        assert_eq!(value(&summary(&stdout), "pairs"), 7.0, "{stdout}");
    }

    /// A calibration of a known ideal pair (no distortion), as the table test's rig.
    fn known_calibration(
        k: &Matrix3<f64>,
        right_from_left: &Rotation3<f64>,
        t: Vector3<f64>,
    ) -> Calibration {
        let eye = MeasuredEye {
            fx: k[(0, 0)],
            fy: k[(1, 1)],
            cx: k[(0, 2)],
            cy: k[(1, 2)],
            distortion: [0.0; 5],
        };
        let measured = MeasuredPair {
            image_width: 640,
            image_height: 480,
            board: Board {
                columns: 9,
                rows: 6,
                square_m: 0.03,
            },
            pairs: 10,
            left: eye,
            right: eye,
            rotation: *right_from_left,
            translation_m: t,
            rms_px: 0.0,
        };
        // The rectified pinhole has one focal length (stereoRectify's P1, P2).
        Calibration::rectified(&measured, k[(0, 0)])
    }

    #[test]
    fn a_corrupt_calibration_file_is_refused_naming_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let (left, right) = (dir.path().join("l"), dir.path().join("r"));
        for (eye, folder) in [("left", &left), ("right", &right)] {
            std::fs::create_dir(folder).unwrap();
            image::GrayImage::new(64, 48)
                .save(folder.join(format!("{eye}01.png")))
                .unwrap();
        }
        let k = Matrix3::new(600.0, 0.0, 319.5, 0.0, 600.0, 239.5, 0.0, 0.0, 1.0);
        let good = known_calibration(&k, &Rotation3::identity(), Vector3::new(-0.1, 0.0, 0.0))
            .to_toml()
            .unwrap();
        let cases = [
            (good.replacen("fx = 600.0", "fx = 0.0", 1), "left.fx"),
            (
                good.replace("rotation = [[1.0, 0.0, 0.0]", "rotation = [[2.0, 0.0, 0.0]"),
                "stereo.rotation",
            ),
            (
                good.replace("image_width = 640", "image_width = \"wide\""),
                "not a calibration file",
            ),
            ("this is not toml [".to_string(), "not a calibration file"),
        ];
        for (text, expected) in cases {
            assert_ne!(text, good);
            let file = dir.path().join("corrupt.toml");
            std::fs::write(&file, &text).unwrap();
            let out: Output = ripley()
                .args([
                    "calibrate",
                    "--table",
                    "--board",
                    "9x6",
                    "--square-mm",
                    "30",
                ])
                .arg("--left")
                .arg(&left)
                .arg("--right")
                .arg(&right)
                .arg("--out")
                .arg(&file)
                .output()
                .unwrap();
            assert!(!out.status.success());
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(stderr.contains(expected), "{expected} not in {stderr}");
            assert!(
                stderr.contains("corrupt.toml"),
                "the file is named: {stderr}"
            );
        }
    }

    /// One eye of the fixture: camera matrix and pose (eye frame → table frame).
    struct Eye {
        k: Matrix3<f64>,
        rotation: Matrix3<f64>,
        centre: Vector3<f64>,
    }

    /// The board as the eye sees it: each pixel's ray meets the table plane, and the
    /// table point's board coordinates pick the square's colour (3×3 samples a pixel).
    /// Squares are `square` wide, the inner corner (i, j) at board (i·square, j·square);
    /// board x runs along table x from `origin`, board y towards the robot (−table y).
    fn render(eye: &Eye, origin: [f64; 2], square: f64) -> image::GrayImage {
        let k_inv = eye.k.try_inverse().unwrap();
        image::GrayImage::from_fn(640, 480, |u, v| {
            let mut sum = 0.0_f64;
            for su in 0..3 {
                for sv in 0..3 {
                    let pixel = Vector3::new(
                        u as f64 + (su as f64 - 1.0) / 3.0,
                        v as f64 + (sv as f64 - 1.0) / 3.0,
                        1.0,
                    );
                    let ray = eye.rotation * (k_inv * pixel);
                    let mut shade = 0.85; // the table
                    if ray.z < 0.0 {
                        let hit = eye.centre + ray * (-eye.centre.z / ray.z);
                        let bx = (hit.x - origin[0]) / square;
                        let by = (origin[1] - hit.y) / square;
                        if (-1.0..9.0).contains(&bx) && (-1.0..6.0).contains(&by) {
                            let dark = (bx.floor() as i64 + by.floor() as i64).rem_euclid(2) == 0;
                            shade = if dark { 0.1 } else { 0.95 };
                        }
                    }
                    sum += shade;
                }
            }
            image::Luma([(sum / 9.0 * 255.0).round() as u8])
        })
    }

    #[test]
    fn table_views_give_the_heads_pose() {
        let dir = tempfile::tempdir().unwrap();
        let k = Matrix3::new(610.0, 0.0, 322.0, 0.0, 605.0, 241.0, 0.0, 0.0, 1.0);
        // The left eye above the robot's edge, looking down at the table, rolled 2°.
        let left_centre = Vector3::new(-0.05, -0.40, 0.65);
        let target = Vector3::new(0.0, 0.05, 0.0);
        let forward = (target - left_centre).normalize();
        let right_axis = forward.cross(&Vector3::z()).normalize();
        let down = forward.cross(&right_axis);
        let level = Matrix3::from_columns(&[right_axis, down, forward]);
        let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), 2f64.to_radians());
        let left_rotation = level * roll.matrix();
        // The right eye 100 mm along the left eye's x, turned 1° inwards (on the left eye's
        // x axis, so the file's rectification R1 = I, R2 = Rᵀ is the pair's).
        let right_in_left = Vector3::new(0.1, 0.0, 0.0);
        let right_from_left = Rotation3::from_axis_angle(&Vector3::y_axis(), -1f64.to_radians());
        let t = -(right_from_left * right_in_left);
        let left = Eye {
            k,
            rotation: left_rotation,
            centre: left_centre,
        };
        let right = Eye {
            k,
            rotation: left_rotation * right_from_left.matrix().transpose(),
            centre: left_centre + left_rotation * right_in_left,
        };
        let calibration = known_calibration(&k, &right_from_left, t);
        let file = dir.path().join("stereo.toml");
        calibration.save(&file).unwrap();

        let square = 0.03;
        let origin = [-0.10, 0.12];
        let (left_dir, right_dir) = (dir.path().join("l"), dir.path().join("r"));
        std::fs::create_dir(&left_dir).unwrap();
        std::fs::create_dir(&right_dir).unwrap();
        render(&left, origin, square)
            .save(left_dir.join("left01.png"))
            .unwrap();
        render(&right, origin, square)
            .save(right_dir.join("right01.png"))
            .unwrap();

        let stdout = run_ok(calibrate(&left_dir, &right_dir, "30", &file).args([
            "--table",
            "--board-origin",
            "-0.10,0.12",
        ]));
        assert!(
            stdout.lines().last().unwrap().starts_with("table views=1 "),
            "{stdout}"
        );
        let pose = Calibration::load(&file)
            .unwrap()
            .table
            .expect("the table pose is written");

        // Truth from the fixture's geometry: the middle eye halfway between the eye
        // centres; the look-at point where the left eye's axis from there meets z = 0.
        let head = (left.centre + right.centre) / 2.0;
        let look_at = head + forward * (-head.z / forward.z);
        let head_error = (Vector3::from(pose.head_position) - head).norm();
        let look_error = (Vector3::from(pose.look_at) - look_at).norm();
        assert!(
            head_error < 0.002,
            "head {:?} vs {head}: {head_error} m",
            pose.head_position
        );
        assert!(
            look_error < 0.005,
            "look_at {:?} vs {look_at}: {look_error} m",
            pose.look_at
        );
        let written = Matrix3::from_fn(|r, c| pose.left_eye_rotation[r][c]);
        let angle = Rotation3::from_matrix_unchecked(written.transpose() * left_rotation)
            .angle()
            .to_degrees();
        assert!(angle < 0.2, "left eye rotation {angle}° off");
        assert!(pose.rms_px < 0.2, "rms {}", pose.rms_px);
    }
}
