//! The round trip on the synthetic world (feature `opencv`): a rig whose lenses bend
//! (plumb_bob), whose focal lengths differ and whose right eye is turned from the
//! left is rendered looking at a chessboard (`[lens]`, `[board]`, `[[board_view]]`);
//! `ripley calibrate` (and `--table`) calibrates it from those views; then the depth
//! scenes of tests/depth_accuracy.rs, rendered through the same lenses, are ranged
//! through the calibration — objects within 1 cm, the tip within 2 cm — and through the
//! ideal rig of `[rig]`, which shows how far off an uncalibrated pair is.
//!
//! Then the shipped event scenarios are played through the same lenses by `ripley
//! simulate`, once with the calibration and once with the ideal rig, and scored
//! against their scripted `[[expect]]`.
//!
//! Truth is the scene's geometry (the ball centres and the hand tip the scenario
//! places, in the table frame) and the scenarios' scripts; the calibration only ever
//! sees the rendered boards.

#![cfg(feature = "opencv")]

mod common;

use common::perceive::{depth_scene_text, percepts};
use common::run_ok;
use ripley::calibration::configured_rig;
use ripley::camera::synthetic::lens_rig::render_board;
use ripley::camera::synthetic::{Scenario, SyntheticWorld};
use ripley::config::Config;
use ripley::frame::CameraId;
use ripley::geometry::{Rig, RigConfig};
use ripley::units::TablePoint;
use std::path::Path;
use std::process::Command;
use std::sync::{Arc, OnceLock};

const OBJECT_TOLERANCE_M: f64 = 0.01;
const HAND_TIP_TOLERANCE_M: f64 = 0.02;

/// The world's cameras: two webcams as they come out of the box.
const LENS: &str = include_str!("fixtures/webcam-lens.toml");

/// Board views across the working volume, tilted every way, and one lying flat,
/// centred on the table (what `--table` reads).
fn board_scenario() -> String {
    let mut text = format!(
        "name = \"boards\"\nduration_s = 1.0\nfps = 15.0\nseed = 5\n{LENS}\n\
         [board]\ncolumns = 9\nrows = 6\nsquare_m = 0.03\n"
    );
    let mut views = Vec::new();
    for (k, &(x, y)) in [
        (-0.1, -0.05),
        (0.1, -0.05),
        (-0.1, 0.12),
        (0.1, 0.12),
        (0.0, 0.04),
    ]
    .iter()
    .enumerate()
    {
        for (m, turn) in [[22.0, 0.0, 5.0], [-18.0, 15.0, -8.0], [8.0, -25.0, 12.0]]
            .iter()
            .enumerate()
        {
            let z = 0.06 + 0.05 * ((k + m) % 3) as f64;
            views.push(([x, y, z], *turn));
        }
    }
    views.push(([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]));
    for (centre, turn) in views {
        text.push_str(&format!(
            "[[board_view]]\ncentre = [{}, {}, {}]\nturn_deg = [{}, {}, {}]\n",
            centre[0], centre[1], centre[2], turn[0], turn[1], turn[2]
        ));
    }
    text
}

fn ripley() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ripley"))
}

/// Renders the board views and calibrates from them: the calibration file.
fn calibrate(dir: &Path, ideal: &Rig) -> std::path::PathBuf {
    let scenario = Scenario::parse(&board_scenario(), "boards").expect("board scenario");
    let world = scenario.world_rig(ideal);
    let board = scenario.board.expect("[board]");
    let (stereo_views, table_view) = scenario
        .board_views
        .split_at(scenario.board_views.len() - 1);
    for (folder, views) in [("stereo", stereo_views), ("table", table_view)] {
        for (i, view) in views.iter().enumerate() {
            let pose = view.board_to_table(&board);
            for camera in CameraId::BOTH {
                let out = dir.join(folder).join(camera.as_str());
                std::fs::create_dir_all(&out).unwrap();
                render_board(&world, camera, &board, &pose)
                    .save(out.join(format!("{camera}{i:02}.png")))
                    .unwrap();
            }
        }
    }
    let file = dir.join("stereo.toml");
    for (folder, table) in [("stereo", false), ("table", true)] {
        let mut command = ripley();
        command.arg("calibrate");
        if table {
            command.arg("--table");
        }
        let printed = run_ok(
            command
                .arg("--left")
                .arg(dir.join(folder).join("left"))
                .arg("--right")
                .arg(dir.join(folder).join("right"))
                .args(["--board", "9x6", "--square-mm", "30", "--out"])
                .arg(&file),
        );
        eprintln!("{}", printed.lines().last().unwrap_or_default());
    }
    file
}

/// The worst distance of a sensed thing from its truth, per rig: for each true point,
/// the nearest percept (infinity when none).
fn worst(truths: &[TablePoint], sensed: &[TablePoint]) -> f64 {
    truths
        .iter()
        .map(|t| {
            sensed
                .iter()
                .map(|s| s.distance(*t).0)
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

/// The calibration from the rendered boards, made once for the tests of this file.
fn calibration_file() -> &'static Path {
    static FILE: OnceLock<(tempfile::TempDir, std::path::PathBuf)> = OnceLock::new();
    let (_dir, file) = FILE.get_or_init(|| {
        let config = Config::load(Path::new("config/default.toml")).expect("shipped config");
        let ideal = Rig::from_config(&config.rig).expect("default rig");
        let dir = tempfile::tempdir().unwrap();
        let file = calibrate(dir.path(), &ideal);
        (dir, file)
    });
    file
}

/// `ripley simulate`'s score line of a run: precision and recall.
fn simulated_score(scenario: &Path, config: &Path, events: &Path) -> (f64, f64) {
    let printed = run_ok(
        ripley()
            .arg("simulate")
            .arg("--scenario")
            .arg(scenario)
            .arg("--config")
            .arg(config)
            .arg("--events-out")
            .arg(events)
            .args(["--start", "2026-01-01T12:00:00Z"]),
    );
    let line = printed
        .lines()
        .find(|l| l.starts_with("events precision="))
        .unwrap_or_else(|| panic!("no score line in\n{printed}"));
    let figures = ripley::evaluation::summary_figures(line);
    let value = |key: &str| -> f64 {
        *figures
            .get(key)
            .unwrap_or_else(|| panic!("no {key} in {line:?}"))
    };
    for l in printed
        .lines()
        .filter(|l| l.starts_with("missed") || l.starts_with("spurious"))
    {
        eprintln!("  {l}");
    }
    (value("precision"), value("recall"))
}

#[test]
fn calibrated_the_distorted_rig_scores_the_event_scenarios_where_the_ideal_rig_falls_short() {
    let dir = tempfile::tempdir().unwrap();
    let calibrated = dir.path().join("calibrated.toml");
    std::fs::write(
        &calibrated,
        format!("[rig]\ncalibration = {:?}\n", calibration_file()),
    )
    .unwrap();
    let ideal = dir.path().join("ideal.toml");
    std::fs::write(&ideal, "").unwrap();
    // The scenes whose events do not hang on where the view's edges fall (one-eye's
    // do: the lenses move them).
    let mut ideal_falls_short = Vec::new();
    for name in ["touch", "near-miss", "occlusion", "pick-place", "demo"] {
        let shipped = std::fs::read_to_string(format!("config/scenarios/{name}.toml")).unwrap();
        let scenario = dir.path().join(format!("{name}.toml"));
        std::fs::write(&scenario, format!("{shipped}\n{LENS}")).unwrap();
        let events = dir.path().join(format!("{name}.jsonl"));
        eprintln!("{name}, calibrated:");
        let (p, r) = simulated_score(&scenario, &calibrated, &events);
        eprintln!("{name}, ideal [rig]:");
        let (p_ideal, r_ideal) = simulated_score(&scenario, &ideal, &events);
        eprintln!(
            "{name}: calibrated precision={p:.3} recall={r:.3}; ideal [rig] precision={p_ideal:.3} recall={r_ideal:.3}"
        );
        // As on the ideal world: every scripted event, none else.
        assert!(
            p >= 0.999 && r >= 0.999,
            "{name} through the calibration: precision {p:.3}, recall {r:.3}"
        );
        if p_ideal < 0.999 || r_ideal < 0.999 {
            ideal_falls_short.push(name);
        }
    }
    // Without the calibration the bent, turned eyes cost events (2026-12-24: touch,
    // pick-place and demo).
    assert!(
        !ideal_falls_short.is_empty(),
        "the ideal rig scored every scenario in full on the distorted world"
    );
}

#[test]
fn calibrated_from_rendered_boards_the_distorted_rig_keeps_the_depth_promises() {
    let config = Config::load(Path::new("config/default.toml")).expect("shipped config");
    let ideal = Rig::from_config(&config.rig).expect("default rig");
    let calibrated = configured_rig(&RigConfig {
        calibration: Some(calibration_file().to_path_buf()),
        ..config.rig.clone()
    })
    .expect("the calibration loads");
    eprintln!("{}", calibrated.origin());

    let balls = [[-0.15, -0.12], [0.15, -0.05], [0.0, 0.06], [-0.12, 0.16]];
    let hands = [
        ([0.0, 0.10, 0.08], [0.02, 0.27, 0.14]),
        ([0.05, 0.20, 0.12], [0.07, 0.37, 0.18]),
        ([-0.05, 0.05, 0.10], [0.12, 0.12, 0.16]),
    ];
    let mut scenes = vec![(balls.to_vec(), [0.2, 0.38, 0.15], [0.22, 0.55, 0.21])];
    scenes.extend(hands.iter().map(|&(tip, wrist)| (Vec::new(), tip, wrist)));
    let (mut objects, mut tips) = ([0.0f64; 2], [0.0f64; 2]);
    for (balls, tip, wrist) in scenes {
        let scenario = Arc::new(
            Scenario::parse(
                &depth_scene_text(&format!("{LENS}\n"), &balls, tip, wrist),
                "depth",
            )
            .unwrap(),
        );
        let world = scenario.world_rig(&ideal);
        let mut synthetic =
            SyntheticWorld::new(Arc::clone(&scenario), world, &config.cameras.synthetic);
        let view = synthetic.render(0).expect("render");
        for (k, rig) in [&calibrated, &ideal].into_iter().enumerate() {
            let p = percepts(&config, &view, rig);
            if balls.is_empty() {
                let truth = [view.state.hand.as_ref().expect("hand").tip];
                let sensed: Vec<_> = p.hands.iter().map(|h| rig.head_to_table(h.tip)).collect();
                tips[k] = tips[k].max(worst(&truth, &sensed));
            } else {
                let truth: Vec<_> = view.state.objects.iter().map(|o| o.centre).collect();
                let sensed: Vec<_> = p
                    .objects
                    .iter()
                    .map(|o| rig.head_to_table(o.position))
                    .collect();
                objects[k] = objects[k].max(worst(&truth, &sensed));
            }
        }
    }
    eprintln!(
        "distorted rig: objects worst {:.4} m calibrated, {:.4} m ideal [rig]; tip worst {:.4} m calibrated, {:.4} m ideal [rig]",
        objects[0], objects[1], tips[0], tips[1]
    );
    assert!(
        objects[0] <= OBJECT_TOLERANCE_M,
        "objects {:.4} m off",
        objects[0]
    );
    assert!(tips[0] <= HAND_TIP_TOLERANCE_M, "tip {:.4} m off", tips[0]);
    // Without the calibration the same images miss the promise.
    assert!(
        objects[1] > OBJECT_TOLERANCE_M,
        "uncalibrated objects only {:.4} m off",
        objects[1]
    );
}
