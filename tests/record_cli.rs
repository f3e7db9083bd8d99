//! `ripley record` end to end: record from a replay source into a new folder, then
//! play the copy back.

use ripley::camera::CameraSource;
use ripley::camera::record::{RecordOptions, Recorder};
use ripley::camera::replay::{Replay, ReplayOptions, ReplaySpeed};
use ripley::frame::{CameraId, Frame, SessionTime};
use ripley::geometry::RigConfig;
use ripley::units::Seconds;
use std::process::Command;

const FPS: f64 = 15.0;

fn rig() -> RigConfig {
    RigConfig {
        width: 32,
        height: 24,
        ..RigConfig::default()
    }
}

fn write_source_recording(dir: &std::path::Path, frames: u64) {
    let rig = rig();
    let mut recorder = Recorder::create(
        dir,
        &rig,
        ["left".into(), "right".into()],
        serde_json::Value::Null,
        RecordOptions::default(),
    )
    .unwrap();
    for seq in 0..frames {
        for camera in CameraId::BOTH {
            let pixels = vec![seq as u8; (rig.width * rig.height * 3) as usize];
            let t = SessionTime(seq as f64 / FPS);
            recorder
                .write(&Frame::new(camera, seq, t, rig.width, rig.height, pixels).unwrap())
                .unwrap();
        }
    }
    recorder.finish(0).unwrap();
}

fn config_text(replay_dir: &std::path::Path, speed: &str) -> String {
    format!(
        "[cameras]\nsource = \"replay\"\n\n[cameras.replay]\ndir = {:?}\nspeed = \"{speed}\"\n\n[rig]\nwidth = 32\nheight = 24\n",
        replay_dir.display().to_string()
    )
}

#[test]
fn record_copies_a_replay_for_the_asked_seconds_in_jpeg() {
    let work = tempfile::tempdir().unwrap();
    let source = work.path().join("source");
    write_source_recording(&source, 30);
    let config = work.path().join("ripley.toml");
    std::fs::write(&config, config_text(&source, "fast")).unwrap();
    let out = work.path().join("copy");
    let run = Command::new(env!("CARGO_BIN_EXE_ripley"))
        .args(["record", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .args(["--seconds", "1", "--format", "jpeg"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("15 left and 15 right frames"), "{stdout}");
    assert!(out.join("left/0000014.jpg").exists());
    let replay = Replay::open(
        &out,
        ReplayOptions {
            speed: ReplaySpeed::Fast,
            pair_tolerance: ripley::pipeline::pairing::PairTolerance::Fixed(Seconds(0.02)),
        },
    )
    .unwrap();
    assert_eq!(replay.stats().pairs, 15);
    let (mut left, _) = replay.sources();
    let first = left.next_frame().unwrap().unwrap();
    assert!(
        first.pixels().iter().all(|&v| v <= 3),
        "frame 0 was all zeros"
    );
}

#[test]
fn record_refuses_bad_input_with_a_clear_message() {
    let work = tempfile::tempdir().unwrap();
    let config = work.path().join("ripley.toml");
    std::fs::write(&config, "[cameras]\nsource = \"v4l\"\nfps = 30\n").unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_ripley"))
        .args(["record", "--config"])
        .arg(&config)
        .args(["--out"])
        .arg(work.path().join("out"))
        .args(["--seconds", "1"])
        .output()
        .unwrap();
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("fps"), "{stderr}");

    std::fs::write(&config, config_text(&work.path().join("nowhere"), "fast")).unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_ripley"))
        .args(["record", "--config"])
        .arg(&config)
        .args(["--out"])
        .arg(work.path().join("out"))
        .args(["--seconds", "1"])
        .output()
        .unwrap();
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("nowhere") && stderr.contains("recording.json"),
        "{stderr}"
    );
}
