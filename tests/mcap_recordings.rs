//! MCAP recordings against an independent implementation: Python's `mcap` and
//! `mcap-ros2-support` packages (Foxglove's own reader and writer).
//!
//! * `ripley record --format mcap` writes a file that the Python reader parses: topics,
//!   schemas, counts, stamps, frame ids, the very pixels, the calibration;
//! * a file written by `mcap_ros2.writer` (bgr8 `Image` on one eye, PNG
//!   `CompressedImage` on the other, other topic names) replays through ripley's whole
//!   pipeline and gives the events `ripley simulate` gives on the same frames;
//! * cut-off and damaged files play what they hold or fail with a clear message.
//!
//! Needs python3 with `mcap` and `mcap_ros2`: skipped without them, required under CI
//! (CI=true).

mod common;

use common::requirements::require_python_modules;
use common::run_ok;
use ripley::camera::CameraSource;
use ripley::camera::config::SourceKind;
use ripley::camera::mcap::reader::TopicChoice;
use ripley::camera::mcap::writer::McapRecorder;
use ripley::camera::record::{RecordOptions, Recorder, StereoRecording};
use ripley::camera::replay::{Replay, ReplayError, ReplayOptions, ReplaySpeed};
use ripley::config::Config;
use ripley::frame::{CameraId, Frame, SessionTime};
use ripley::geometry::RigConfig;
use ripley::memory::event::Event;
use ripley::memory::store::{EventQuery, StoreConfig};
use ripley::pipeline::assemble::{FlowMode, Pipeline};
use ripley::runtime::{self, RunOptions};
use ripley::units::Seconds;
use serde_json::Value;
use std::path::Path;
use std::process::Command;

const INSTALL_HINT: &str = "pip install mcap mcap-ros2-support";
const FPS: f64 = 15.0;
/// Wall-clock time of session time 0 in the files the tests write, ns since the epoch.
const EPOCH_NS: u64 = 1_767_268_800_000_000_000;

fn python_ready(test: &str) -> bool {
    require_python_modules(test, &["mcap", "mcap_ros2"], INSTALL_HINT)
}

fn python(script: &str, args: &[&Path]) -> String {
    run_ok(Command::new("python3").arg("-c").arg(script).args(args))
}

fn small_rig() -> RigConfig {
    RigConfig {
        width: 32,
        height: 24,
        ..RigConfig::default()
    }
}

/// The pixel bytes of frame `seq` of `camera`: every byte a function of the eye, the
/// frame and the byte's place, so a swapped eye, frame or channel shows.
fn pattern(camera: CameraId, seq: u64, rig: &RigConfig) -> Vec<u8> {
    let eye = if camera == CameraId::Left { 0 } else { 101 };
    (0..(rig.width * rig.height * 3) as u64)
        .map(|i| ((seq * 7 + i * 3 + eye) % 256) as u8)
        .collect()
}

/// A folder recording of `frames` pairs of [`pattern`] frames at [`FPS`].
fn write_pattern_folder(dir: &Path, rig: &RigConfig, frames: u64) {
    let mut recorder = Recorder::create(
        dir,
        rig,
        ["left".into(), "right".into()],
        Value::Null,
        RecordOptions::default(),
    )
    .expect("folder recorder");
    for seq in 0..frames {
        for camera in CameraId::BOTH {
            let t = SessionTime(seq as f64 / FPS);
            let frame = Frame::new(
                camera,
                seq,
                t,
                rig.width,
                rig.height,
                pattern(camera, seq, rig),
            )
            .expect("frame");
            recorder.write(&frame).expect("write");
        }
    }
    recorder.finish(0).expect("finish");
}

/// Reads an MCAP file with the Python reader and prints what it found as JSON.
const PYTHON_READ: &str = r#"
import json, sys
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    header = reader.get_header()
    summary = reader.get_summary()
    channels = {
        c.topic: {
            "schema": summary.schemas[c.schema_id].name,
            "schema_encoding": summary.schemas[c.schema_id].encoding,
            "message_encoding": c.message_encoding,
            "count": summary.statistics.channel_message_counts.get(c.id, 0),
        }
        for c in summary.channels.values()
    }
    metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    images, infos = [], []
    for schema, channel, message, ros in reader.iter_decoded_messages():
        stamp = ros.header.stamp.sec * 1_000_000_000 + ros.header.stamp.nanosec
        common = {"topic": channel.topic, "log_time": message.log_time, "stamp": stamp,
                  "frame_id": ros.header.frame_id}
        if schema.name == "sensor_msgs/msg/Image":
            data = bytes(ros.data)
            images.append(dict(common, width=ros.width, height=ros.height,
                               encoding=ros.encoding, step=ros.step, size=len(data),
                               head=list(data[:6]), total=sum(data)))
        elif schema.name == "sensor_msgs/msg/CameraInfo":
            infos.append(dict(common, width=ros.width, height=ros.height,
                              model=ros.distortion_model, d=list(ros.d), k=list(ros.k),
                              r=list(ros.r), p=list(ros.p)))
print(json.dumps({"profile": header.profile, "channels": channels, "metadata": metadata,
                  "images": images, "infos": infos}))
"#;

#[test]
fn ripley_record_writes_mcap_that_the_python_reader_parses() {
    if !python_ready("ripley_record_writes_mcap_that_the_python_reader_parses") {
        return;
    }
    const FRAMES: u64 = 20;
    let rig = small_rig();
    let work = tempfile::tempdir().expect("work dir");
    let source = work.path().join("source");
    write_pattern_folder(&source, &rig, FRAMES);
    let config = work.path().join("ripley.toml");
    std::fs::write(
        &config,
        format!(
            "[cameras]\nsource = \"replay\"\n[cameras.replay]\ndir = {:?}\nspeed = \"fast\"\n\
             [rig]\nwidth = 32\nheight = 24\n",
            source.display().to_string()
        ),
    )
    .expect("config");
    let out = work.path().join("rec.mcap");
    let stdout = run_ok(
        Command::new(env!("CARGO_BIN_EXE_ripley"))
            .args(["record", "--format", "mcap", "--seconds", "10", "--config"])
            .arg(&config)
            .arg("--out")
            .arg(&out),
    );
    assert!(
        stdout.contains("20 left and 20 right frames"),
        "record said: {stdout}"
    );

    let read: Value =
        serde_json::from_str(&python(PYTHON_READ, &[&out])).expect("the reader's JSON");
    assert_eq!(read["profile"], "ros2");
    for camera in CameraId::BOTH {
        let image = &read["channels"][format!("/ripley/{camera}/image_raw")];
        assert_eq!(image["schema"], "sensor_msgs/msg/Image", "{read:#}");
        assert_eq!(image["schema_encoding"], "ros2msg");
        assert_eq!(image["message_encoding"], "cdr");
        assert_eq!(image["count"], FRAMES);
        let info = &read["channels"][format!("/ripley/{camera}/camera_info")];
        assert_eq!(info["schema"], "sensor_msgs/msg/CameraInfo", "{read:#}");
        assert_eq!(info["count"], FRAMES);
    }
    let rig_json: RigConfig = serde_json::from_str(
        read["metadata"]["ripley.recording"]["rig"]
            .as_str()
            .expect("ripley's metadata names the rig"),
    )
    .expect("the rig parses");
    assert_eq!(rig_json, rig);

    let images = read["images"].as_array().expect("images");
    assert_eq!(images.len() as u64, 2 * FRAMES);
    for camera in CameraId::BOTH {
        let topic = format!("/ripley/{camera}/image_raw");
        let mine: Vec<&Value> = images.iter().filter(|i| i["topic"] == topic).collect();
        let first_stamp = mine[0]["stamp"].as_u64().expect("stamp");
        for (seq, image) in mine.iter().enumerate() {
            let seq = seq as u64;
            assert_eq!(image["frame_id"], format!("ripley_{camera}_optical"));
            assert_eq!(
                (
                    &image["width"],
                    &image["height"],
                    &image["encoding"],
                    &image["step"]
                ),
                (
                    &Value::from(32),
                    &Value::from(24),
                    &Value::from("rgb8"),
                    &Value::from(96)
                )
            );
            // Capture times 1/15 s apart, to the nanosecond's rounding.
            let stamp = image["stamp"].as_u64().expect("stamp");
            // In integers: stamps near 1.8e18 ns are 256 ns apart as f64.
            let since_first = stamp.checked_sub(first_stamp).expect("stamps increase");
            let expected = (seq as f64 / FPS * 1e9).round() as u64;
            assert!(since_first.abs_diff(expected) <= 1, "{image}");
            assert_eq!(image["log_time"], image["stamp"]);
            let pixels = pattern(camera, seq, &rig);
            assert_eq!(image["size"], pixels.len());
            assert_eq!(image["head"], Value::from(pixels[..6].to_vec()), "{image}");
            let total: u64 = pixels.iter().map(|&b| u64::from(b)).sum();
            assert_eq!(image["total"], total, "{camera} frame {seq}");
        }
    }
    // The calibration, from the rig's definition: f = (w/2) / tan(hfov/2), centre at
    // ((w−1)/2, (h−1)/2), the right eye's P carrying −f·baseline.
    let f = 16.0 / (rig.hfov_deg.to_radians() / 2.0).tan();
    let infos = read["infos"].as_array().expect("camera infos");
    assert_eq!(infos.len() as u64, 2 * FRAMES);
    for info in infos {
        let right = info["topic"] == "/ripley/right/camera_info";
        let number = |v: &Value| v.as_f64().expect("a number");
        let k: Vec<f64> = info["k"]
            .as_array()
            .expect("k")
            .iter()
            .map(number)
            .collect();
        let p: Vec<f64> = info["p"]
            .as_array()
            .expect("p")
            .iter()
            .map(number)
            .collect();
        assert_eq!(info["model"], "plumb_bob");
        assert_eq!(info["d"], Value::from(vec![0.0; 5]));
        assert!((k[0] - f).abs() < 1e-9 && (k[4] - f).abs() < 1e-9, "{info}");
        assert_eq!((k[2], k[5], k[8]), (15.5, 11.5, 1.0));
        let tx = if right { -f * rig.baseline_m } else { 0.0 };
        assert!((p[3] - tx).abs() < 1e-9, "{info}");
        assert_eq!(
            info["r"],
            Value::from(vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
        );
        let image_stamp = images
            .iter()
            .find(|i| i["frame_id"] == info["frame_id"] && i["stamp"] == info["stamp"]);
        assert!(image_stamp.is_some(), "no image with the stamp of {info}");
    }

    // And ripley plays its own file back: the same pixels in the same pairs.
    let replay = Replay::open_mcap(&out, fast(), &TopicChoice::default(), (32, 24))
        .expect("ripley reads its own MCAP file");
    assert_eq!(replay.recorded_rig(), Some(&rig));
    assert_eq!(replay.stats().pairs, FRAMES);
    let (mut left, mut right) = replay.sources();
    for seq in 0..FRAMES {
        for (source, camera) in [(&mut left, CameraId::Left), (&mut right, CameraId::Right)] {
            let frame = source.next_frame().expect("a frame").expect("not ended");
            assert_eq!(frame.seq, seq);
            assert_eq!(frame.pixels(), pattern(camera, seq, &rig), "{camera} {seq}");
            assert!((frame.captured_at.seconds() - seq as f64 / FPS).abs() < 1e-6);
        }
    }
    assert!(left.next_frame().expect("end").is_none());
}

fn fast() -> ReplayOptions {
    ReplayOptions {
        speed: ReplaySpeed::Fast,
        pair_tolerance: ripley::pipeline::pairing::PairTolerance::Fixed(Seconds(0.02)),
    }
}

/// Writes, with `mcap_ros2.writer`, the left eye as bgr8 `Image` on
/// `/stereo/left/image_raw` and the right eye as PNG `CompressedImage` on
/// `/stereo/right/image_raw/compressed`, from `frames/<eye>-<n>.{rgb,png}` and
/// `frames/times.json`; also a CameraInfo topic, which replay must pass over.
const PYTHON_WRITE: &str = r#"
import json, os, sys
from mcap_ros2.writer import Writer

IMAGE = """std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
COMPRESSED = """std_msgs/Header header
string format
uint8[] data
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
frames, out, epoch_ns = sys.argv[1], sys.argv[2], int(sys.argv[3])
times = json.load(open(os.path.join(frames, "times.json")))
with open(out, "wb") as f:
    writer = Writer(f)
    image = writer.register_msgdef("sensor_msgs/msg/Image", IMAGE)
    compressed = writer.register_msgdef("sensor_msgs/msg/CompressedImage", COMPRESSED)
    for n, (t_left, t_right) in enumerate(zip(times["left"], times["right"])):
        for eye, t in (("left", t_left), ("right", t_right)):
            ns = epoch_ns + round(t * 1e9)
            header = {"stamp": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000},
                      "frame_id": f"camera_{eye}"}
            if eye == "left":
                rgb = open(os.path.join(frames, f"left-{n}.rgb"), "rb").read()
                bgr = bytearray(len(rgb))
                bgr[0::3], bgr[1::3], bgr[2::3] = rgb[2::3], rgb[1::3], rgb[0::3]
                msg = {"header": header, "height": times["height"], "width": times["width"],
                       "encoding": "bgr8", "is_bigendian": 0, "step": times["width"] * 3,
                       "data": bytes(bgr)}
                writer.write_message("/stereo/left/image_raw", image, msg, log_time=ns,
                                     publish_time=ns)
            else:
                png = open(os.path.join(frames, f"right-{n}.png"), "rb").read()
                msg = {"header": header, "format": "png", "data": png}
                writer.write_message("/stereo/right/image_raw/compressed", compressed, msg,
                                     log_time=ns, publish_time=ns)
    writer.finish()
"#;

/// The events of a finished pipeline's store, oldest first.
fn stored_events(pipeline: &Pipeline) -> Vec<Event> {
    let mut store = pipeline.store.lock().unwrap_or_else(|p| p.into_inner());
    store.flush().expect("flush");
    let mut all = Vec::new();
    let mut query = EventQuery::default();
    loop {
        let page = store.read().events(&query).expect("events");
        all.extend(page.events);
        match page.next {
            Some(next) => query.cursor = Some(next),
            None => return all,
        }
    }
}

#[test]
fn a_python_written_mcap_replays_through_the_pipeline_with_simulates_events() {
    if !python_ready("a_python_written_mcap_replays_through_the_pipeline_with_simulates_events") {
        return;
    }
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/scenarios/touch.toml");
    let shipped = Config::load(Path::new("config/default.toml")).expect("shipped config");
    let work = tempfile::tempdir().expect("work dir");

    // The frames `ripley simulate` sees: the synthetic world, every frame of both eyes.
    let mut synthetic = shipped.clone();
    synthetic.cameras.source = SourceKind::Synthetic;
    synthetic.cameras.synthetic.scenario = Some(scenario.clone());
    synthetic.cameras.synthetic.looping = false;
    let open = runtime::source_factory(
        &synthetic,
        FlowMode::Lossless,
        ripley::camera::clock::SessionClock::start_now(),
    )
    .expect("synthetic sources");
    let frames_dir = work.path().join("frames");
    std::fs::create_dir(&frames_dir).expect("frames dir");
    let mut times = serde_json::Map::new();
    for camera in CameraId::BOTH {
        let mut source = open(camera).expect("source");
        let mut stamps = Vec::new();
        while let Some(frame) = source.next_frame().expect("frame") {
            let n = stamps.len();
            match camera {
                CameraId::Left => {
                    std::fs::write(frames_dir.join(format!("left-{n}.rgb")), frame.pixels())
                }
                CameraId::Right => image::save_buffer(
                    frames_dir.join(format!("right-{n}.png")),
                    frame.pixels(),
                    frame.width,
                    frame.height,
                    image::ExtendedColorType::Rgb8,
                )
                .map_err(std::io::Error::other),
            }
            .expect("frame file");
            stamps.push(frame.captured_at.seconds());
        }
        times.insert(camera.as_str().into(), stamps.into());
    }
    times.insert("width".into(), shipped.rig.width.into());
    times.insert("height".into(), shipped.rig.height.into());
    std::fs::write(
        frames_dir.join("times.json"),
        Value::Object(times).to_string(),
    )
    .expect("times");
    let file = work.path().join("python.mcap");
    python(
        PYTHON_WRITE,
        &[&frames_dir, &file, Path::new(&EPOCH_NS.to_string())],
    );
    std::fs::remove_dir_all(&frames_dir).expect("frames removed");

    // Replay the file through the whole pipeline, topics found by convention.
    let mut replayed = shipped.clone();
    replayed.cameras.source = SourceKind::Replay;
    replayed.cameras.replay.mcap = Some(file.clone());
    replayed.cameras.replay.speed = ReplaySpeed::Fast;
    let start: chrono::DateTime<chrono::Utc> =
        "2026-01-01T12:00:00Z".parse().expect("a valid time");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    let (events, frames) = runtime.block_on(async {
        let pipeline = runtime::start(
            &replayed,
            RunOptions {
                flow: FlowMode::Lossless,
                store: Some(StoreConfig {
                    data_dir: work.path().to_path_buf(),
                    file_name: "replay.sqlite3".into(),
                    ..replayed.storage.clone()
                }),
                session_start: start,
            },
        )
        .await
        .expect("the pipeline starts on the MCAP file");
        pipeline.finished().await;
        let events = stored_events(&pipeline);
        let frames = pipeline
            .view
            .stats
            .snapshot()
            .iter()
            .find(|s| s.stage == "pipeline")
            .map(|s| s.processed)
            .unwrap_or_default();
        pipeline.shutdown().await.expect("shutdown");
        (events, frames)
    });
    drop(runtime);
    let simulated = common::simulate_with(&shipped, &scenario, &work.path().join("sim.sqlite3"));
    assert!(frames > 0, "the pipeline processed no frames");
    assert!(!simulated.events.is_empty(), "the scenario gives events");
    let summary = |events: &[Event]| -> Vec<(String, f64)> {
        events
            .iter()
            .map(|e| (e.kind.to_string(), (e.t_s * 1e3).round() / 1e3))
            .collect()
    };
    assert_eq!(
        summary(&events),
        summary(&simulated.events),
        "replayed MCAP vs simulate"
    );
}

/// A ripley MCAP file of `frames` pairs at 160×120, several chunks long.
fn write_ripley_mcap(path: &Path, frames: u64) -> RigConfig {
    let rig = RigConfig {
        width: 160,
        height: 120,
        ..RigConfig::default()
    };
    let mut recorder = McapRecorder::create(
        path,
        &rig,
        ["left".into(), "right".into()],
        &Value::Null,
        EPOCH_NS,
    )
    .expect("recorder");
    for seq in 0..frames {
        for camera in CameraId::BOTH {
            let t = SessionTime(seq as f64 / FPS);
            let frame = Frame::new(
                camera,
                seq,
                t,
                rig.width,
                rig.height,
                pattern(camera, seq, &rig),
            )
            .expect("frame");
            recorder.write(&frame).expect("write");
        }
    }
    recorder.finish(0).expect("finish");
    rig
}

#[test]
fn cut_off_and_damaged_files_play_what_they_hold_or_fail_clearly() {
    let work = tempfile::tempdir().expect("work dir");
    let whole = work.path().join("whole.mcap");
    let rig = write_ripley_mcap(&whole, 40);
    let size = (rig.width, rig.height);
    let bytes = std::fs::read(&whole).expect("file");
    let open = |path: &Path| Replay::open_mcap(path, fast(), &TopicChoice::default(), size);
    let full = open(&whole).expect("the whole file");
    assert_eq!(full.stats().pairs, 40);
    assert!(!full.stats().damaged);

    // Cut anywhere: never a panic; what plays is a prefix of the pairs, whole frames.
    let cut = work.path().join("cut.mcap");
    let mut played_some = false;
    for len in (8..bytes.len()).step_by(bytes.len() / 23) {
        std::fs::write(&cut, &bytes[..len]).expect("cut file");
        match open(&cut) {
            Ok(replay) => {
                played_some = true;
                let stats = replay.stats();
                // A cut in the summary section loses no message, but is still a damaged file.
                assert!(stats.damaged && stats.pairs <= 40, "{len}: {stats:?}");
                let (mut left, _) = replay.sources();
                let mut seq = 0;
                while let Some(frame) = left.next_frame().expect("frame") {
                    assert_eq!(frame.pixels(), pattern(CameraId::Left, seq, &rig));
                    seq += 1;
                }
                assert_eq!(seq, stats.pairs);
            }
            Err(error) => {
                let message = error.to_string();
                assert!(message.starts_with(&cut.display().to_string()), "{message}");
            }
        }
    }
    assert!(played_some, "no cut-off file played anything");

    // Not MCAP at all, and an unknown topic: errors naming the file (and topic).
    let text = work.path().join("notes.mcap");
    std::fs::write(&text, "not a recording").expect("text");
    let message = open(&text).expect_err("text is refused").to_string();
    assert_eq!(
        message,
        format!(
            "{}: not a readable MCAP file: it does not start with the MCAP magic bytes",
            text.display()
        )
    );
    let asked = TopicChoice {
        left: Some("/cam0/image".into()),
        right: None,
    };
    let message = Replay::open_mcap(&whole, fast(), &asked, size)
        .expect_err("missing topic")
        .to_string();
    assert!(
        message.contains("topic /cam0/image (left eye) is not in the file")
            && message.contains("/ripley/left/image_raw, /ripley/right/image_raw"),
        "{message}"
    );
    let asked = TopicChoice {
        left: Some("/ripley/left/camera_info".into()),
        right: None,
    };
    let message = Replay::open_mcap(&whole, fast(), &asked, size)
        .expect_err("not an image topic")
        .to_string();
    assert!(message.contains("sensor_msgs/msg/CameraInfo"), "{message}");
    // Frames of another size than the rig's: each skipped, naming file, topic, message.
    let foreign = work.path().join("foreign.mcap");
    let mut python_like = bytes.clone();
    // Strip ripley's metadata name so the file counts as another tool's (same length).
    let name = b"ripley.recording";
    let at = python_like
        .windows(name.len())
        .position(|w| w == name)
        .expect("metadata name in the file");
    python_like[at..at + name.len()].copy_from_slice(b"someone.recordin");
    std::fs::write(&foreign, &python_like).expect("foreign file");
    let replay = Replay::open_mcap(&foreign, fast(), &TopicChoice::default(), (320, 240))
        .expect("opens: sizes are checked frame by frame");
    assert_eq!(replay.recorded_rig(), None);
    let (mut left, _) = replay.sources();
    assert!(left.next_frame().expect("no failure").is_none());
    assert_eq!(replay.stats().corrupt_frames, 40);
}

#[test]
fn record_refuses_to_overwrite_an_mcap_file() {
    let work = tempfile::tempdir().expect("work dir");
    let existing = work.path().join("rec.mcap");
    std::fs::write(&existing, "precious").expect("file");
    let error = McapRecorder::create(
        &existing,
        &small_rig(),
        ["l".into(), "r".into()],
        &Value::Null,
        EPOCH_NS,
    )
    .err()
    .expect("refused");
    assert_eq!(
        error.to_string(),
        format!(
            "{} exists: choose a new file (recordings are never overwritten)",
            existing.display()
        )
    );
    assert_eq!(
        std::fs::read_to_string(&existing).expect("kept"),
        "precious"
    );
    // An empty recording is still a valid file with its schemas.
    let empty = work.path().join("empty.mcap");
    let recorder = McapRecorder::create(
        &empty,
        &small_rig(),
        ["l".into(), "r".into()],
        &Value::Null,
        EPOCH_NS,
    )
    .expect("recorder");
    let summary = recorder.finish(0).expect("finish");
    assert_eq!(summary.left_frames, 0);
    assert!(matches!(
        Replay::open_mcap(&empty, fast(), &TopicChoice::default(), (32, 24)),
        Err(ReplayError::NoPairs { .. })
    ));
}
