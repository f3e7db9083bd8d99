//! The event detectors replayed over the moments of an earlier run: the detectors are
//! the pipeline's last stage and feed nothing back into it, so the events they make
//! from a run's moments are the events the pipeline would have made with the same
//! situation model. Tuning a detector then costs milliseconds an episode instead of a
//! whole run (`ripley evaluate --moments DIR`, docs/EVALUATION.md).
//!
//! The replay is faithful only when every moment of the run was kept: the store keeps
//! a moment only when something in it changed, and the detectors count frames, so the
//! run that records the moments keeps them all (see [`keep_every_moment`]).

use crate::config::Config;
use crate::memory::detectors::{EventDetector, EventsConfig, EventsConfigError};
use crate::memory::event::Event;
use crate::memory::store::{Store, StoreConfig, StoreError};
use crate::situation::moment::Moment;
use chrono::{DateTime, Utc};
use std::io::{BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Why moments could not be saved, loaded or replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The moments file could not be read or written.
    #[error("moments file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A line of the moments file is not a moment.
    #[error("moments file {path}, line {line}: {source}")]
    Parse {
        path: PathBuf,
        line: usize,
        source: serde_json::Error,
    },
    /// The `[events]` thresholds are invalid.
    #[error(transparent)]
    Config(#[from] EventsConfigError),
    /// The store the drafts become events in failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Stores a moment at least this often when keeping every one, seconds: below any
/// frame interval.
const EVERY_FRAME_S: f64 = 1e-3;

/// `config` with the store keeping every moment (none skipped as unchanged), so that
/// its moments can be replayed frame for frame.
pub fn keep_every_moment(config: &Config) -> Config {
    let mut config = config.clone();
    config.storage.moment_tolerance_m = 0.0;
    config.storage.moment_every_s = EVERY_FRAME_S;
    config
}

/// Writes `moments` to `path`, one JSON object a line.
pub fn save_moments(path: &Path, moments: &[Moment]) -> Result<(), ReplayError> {
    let io = |source| ReplayError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut out = BufWriter::new(std::fs::File::create(path).map_err(io)?);
    for moment in moments {
        serde_json::to_writer(&mut out, moment).map_err(|e| io(e.into()))?;
        out.write_all(b"\n").map_err(io)?;
    }
    out.flush().map_err(io)
}

/// Reads the moments [`save_moments`] wrote.
pub fn load_moments(path: &Path) -> Result<Vec<Moment>, ReplayError> {
    let io = |source| ReplayError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::io::BufReader::new(std::fs::File::open(path).map_err(io)?);
    let mut moments = Vec::new();
    for (index, line) in file.lines().enumerate() {
        let line = line.map_err(io)?;
        if line.trim().is_empty() {
            continue;
        }
        let moment = serde_json::from_str(&line).map_err(|source| ReplayError::Parse {
            path: path.to_path_buf(),
            line: index + 1,
            source,
        })?;
        moments.push(moment);
    }
    Ok(moments)
}

/// Runs fresh detectors of `events` over `moments` (in time order) and returns the
/// events they make, as the store gives them out (ids, wall times, composite events'
/// sources); the store is a scratch file in `work`, removed after.
pub fn replay_detectors(
    events: &EventsConfig,
    moments: &[Moment],
    work: &Path,
    session_start: DateTime<Utc>,
) -> Result<Vec<Event>, ReplayError> {
    let mut detector = EventDetector::new(events.clone())?;
    let store_config = StoreConfig {
        data_dir: work.to_path_buf(),
        file_name: "replay.sqlite3".into(),
        ..StoreConfig::default()
    };
    let path = store_config.path();
    let replayed = (|| {
        let mut store = Store::open(store_config, session_start)?;
        let mut out = Vec::new();
        for moment in moments {
            let mut moment = moment.clone();
            let drafts = detector.observe(&mut moment, &[]);
            out.extend(store.append_events(&drafts)?);
        }
        Ok(out)
    })();
    super::remove_store(&path);
    replayed
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::SessionTime;
    use crate::memory::event::EventKind;
    use crate::situation::moment::{
        ColourName, HandId, HandState, ObjectId, ObjectState, Presence, Shape, SizeClass,
    };
    use crate::units::{Meters, Rgb8, TablePoint};

    /// A fingertip coming along −x at 0.15 m/s to a 3 cm ball at the origin, resting
    /// against it from frame 10 to 20 (its finger along the approach), then leaving.
    fn touching_moments() -> Vec<Moment> {
        let dt = 1.0 / 15.0;
        (0..30u32)
            .map(|frame| {
                let t = f64::from(frame) * dt;
                let x = match frame {
                    0..10 => 0.03 + 0.01 * f64::from(10 - frame),
                    10..20 => 0.03,
                    _ => 0.03 + 0.01 * f64::from(frame - 19),
                };
                let vx = match frame {
                    1..10 => -0.15,
                    20.. => 0.15,
                    _ => 0.0,
                };
                Moment {
                    t: SessionTime(t),
                    objects: vec![ObjectState {
                        id: ObjectId(1),
                        position: TablePoint::new(0.0, 0.0, 0.03),
                        velocity: [0.0; 3],
                        radius: Meters(0.03),
                        mean_colour: Rgb8::new(0x2e, 0x9e, 0x4a),
                        colour: ColourName::Green,
                        colour_confidence: 0.9,
                        size: SizeClass::Medium,
                        shape: Shape::Ball,
                        presence: Presence::Seen,
                        moving: false,
                        first_seen: SessionTime(0.0),
                        last_seen: SessionTime(t),
                        solid: Default::default(),
                    }],
                    hands: vec![HandState {
                        id: HandId(1),
                        tip: TablePoint::new(x, 0.0, 0.03),
                        direction: [-1.0, 0.0, 0.0],
                        finger_direction: None,
                        inclination: 0.0,
                        palm_half_width: None,
                        velocity: [vx, 0.0, 0.0],
                        moving: vx != 0.0,
                        touching: Vec::new(),
                        pointing_at: None,
                        first_seen: SessionTime(0.0),
                        last_seen: SessionTime(t),
                    }],
                    human: None,
                }
            })
            .collect()
    }

    #[test]
    fn saved_moments_replay_into_the_events_of_their_geometry() {
        let work = tempfile::tempdir().unwrap();
        let file = work.path().join("episode-1.moments.jsonl");
        let moments = touching_moments();
        save_moments(&file, &moments).unwrap();
        let loaded = load_moments(&file).unwrap();
        assert_eq!(loaded, moments);
        let start = "2026-01-01T12:00:00Z".parse().unwrap();
        let events =
            replay_detectors(&EventsConfig::default(), &loaded, work.path(), start).unwrap();
        let of = |kind| events.iter().filter(|e| e.kind == kind).count();
        // The tip reaches the ball's surface at frame 10 and leaves it at 20: within
        // 1 cm from frame 9 (1 cm away) to frame 20; one touch, started and ended.
        assert_eq!(of(EventKind::TouchStart), 1, "{events:#?}");
        assert_eq!(of(EventKind::TouchEnd), 1, "{events:#?}");
        assert!(
            events.windows(2).all(|w| w[0].id < w[1].id),
            "ids from the store"
        );
        assert!(
            !work.path().join("replay.sqlite3").exists(),
            "scratch store removed"
        );
    }

    #[test]
    fn a_bad_line_is_named() {
        let work = tempfile::tempdir().unwrap();
        let file = work.path().join("bad.moments.jsonl");
        std::fs::write(
            &file,
            "{\"t\": 0.0, \"objects\": [], \"hands\": []}\nnot json\n",
        )
        .unwrap();
        let error = load_moments(&file).unwrap_err().to_string();
        assert!(error.contains("line 2"), "{error}");
    }
}
