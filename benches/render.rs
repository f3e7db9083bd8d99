//! Renderer speed: one stereo pair of the demo at 720×480 (the hand over the table,
//! four objects, shadows and noise on). The target is well under 66 ms a pair on
//! one core (15 fps with room for the rest of the pipeline).

use criterion::{Criterion, criterion_group, criterion_main};
use ripley::camera::synthetic::{Scenario, SyntheticConfig, SyntheticWorld};
use ripley::geometry::{Rig, RigConfig};
use std::hint::black_box;
use std::sync::Arc;

/// Demo frame with the hand carrying the green ball (t = 6 s at 15 fps).
const CARRYING_FRAME: u64 = 90;

fn stereo_pair(c: &mut Criterion) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenarios/demo.toml");
    let scenario = match Scenario::load(path) {
        Ok(s) => Arc::new(s),
        Err(e) => panic!("{e}"),
    };
    let rig = match Rig::from_config(&RigConfig::default()) {
        Ok(r) => r,
        Err(e) => panic!("{e}"),
    };
    let mut world = SyntheticWorld::new(scenario, rig.clone(), &SyntheticConfig::default());
    c.bench_function("render stereo pair 720x480 (demo, hand carrying)", |b| {
        b.iter(|| black_box(world.render(black_box(CARRYING_FRAME))))
    });
    let mut empty = SyntheticWorld::new(
        Arc::new(
            match Scenario::parse(
                "name = \"empty\"\nduration_s = 1.0\nfps = 15.0\nseed = 1\n",
                "empty",
            ) {
                Ok(s) => s,
                Err(e) => panic!("{e}"),
            },
        ),
        rig,
        &SyntheticConfig::default(),
    );
    c.bench_function("render stereo pair 720x480 (empty table)", |b| {
        b.iter(|| black_box(empty.render(black_box(0))))
    });
}

/// CPU time this thread has used, seconds (utime + stime of /proc/thread-self/stat):
/// on a machine shared with other work, wall-clock figures overstate the cost.
fn thread_cpu_seconds() -> Option<f64> {
    const CLOCK_TICKS_PER_SECOND: f64 = 100.0;
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let after_name = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = after_name.split_whitespace().collect();
    // Fields 14 and 15 of stat(5), counted after the name (which ends field 2).
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / CLOCK_TICKS_PER_SECOND)
}

fn cpu_time_per_pair(_: &mut Criterion) {
    const PAIRS: u64 = 60;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenarios/demo.toml");
    let (Ok(scenario), Ok(rig)) = (
        Scenario::load(path),
        Rig::from_config(&RigConfig::default()),
    ) else {
        return;
    };
    let mut world = SyntheticWorld::new(Arc::new(scenario), rig, &SyntheticConfig::default());
    let (Some(start), wall) = (thread_cpu_seconds(), std::time::Instant::now()) else {
        return;
    };
    for k in 0..PAIRS {
        black_box(world.render(CARRYING_FRAME + k % 30).ok());
    }
    if let Some(end) = thread_cpu_seconds() {
        println!(
            "demo stereo pair: {:.1} ms CPU, {:.1} ms wall, per pair over {PAIRS} pairs",
            (end - start) * 1000.0 / PAIRS as f64,
            wall.elapsed().as_secs_f64() * 1000.0 / PAIRS as f64
        );
    }
}

criterion_group!(benches, stereo_pair, cpu_time_per_pair);
criterion_main!(benches);
