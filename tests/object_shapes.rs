//! Objects' shapes in 3-D (issue 13, point 3): rendered scenes of balls, boxes and
//! cylinders of known sizes run through the whole pipeline; each object's voxel model
//! must give its shape class, its extent within 1 cm, and "the biggest" must be the
//! biggest. Truth comes from the scenario's geometry: a ball of diameter `size_m`, an
//! axis-aligned cube of edge `size_m`, an upright cylinder as tall as it is wide.

mod common;

use common::simulate_with_shipped_config;
use ripley::camera::synthetic::Scenario;
use ripley::camera::synthetic::scenario::SolidShape;
use ripley::situation::moment::{Moment, ObjectState, Presence, Shape};
use std::path::Path;

/// Three still objects per scene, sizes 1.5 cm or more apart.
const SCENES: [&str; 3] = [
    r##"
[[objects]]
name = "red"
shape = "ball"
color = "#c8221e"
size_m = 0.07
at = [-0.10, 0.02]

[[objects]]
name = "green"
shape = "box"
color = "#2e9e4a"
size_m = 0.04
at = [0.0, 0.14]

[[objects]]
name = "blue"
shape = "cylinder"
color = "#2e52d4"
size_m = 0.055
at = [0.10, 0.03]
"##,
    r##"
[[objects]]
name = "yellow"
shape = "ball"
color = "#e8ca2c"
size_m = 0.045
at = [0.08, 0.10]

[[objects]]
name = "red"
shape = "box"
color = "#c8221e"
size_m = 0.065
at = [-0.08, -0.02]

[[objects]]
name = "green"
shape = "cylinder"
color = "#2e9e4a"
size_m = 0.05
at = [0.10, -0.07]
"##,
    r##"
[[objects]]
name = "blue"
shape = "box"
color = "#2e52d4"
size_m = 0.05
at = [0.14, 0.12]

[[objects]]
name = "red"
shape = "cylinder"
color = "#c8221e"
size_m = 0.07
at = [-0.12, 0.10]

[[objects]]
name = "yellow"
shape = "ball"
color = "#e8ca2c"
size_m = 0.055
at = [0.02, -0.06]
"##,
];

fn scenario_file(dir: &Path, index: usize) -> std::path::PathBuf {
    let text = format!(
        "name = \"shapes-{index}\"\nduration_s = 2.5\nfps = 15.0\nseed = {}\n{}",
        20 + index,
        SCENES[index]
    );
    let path = dir.join(format!("shapes-{index}.toml"));
    std::fs::write(&path, text).expect("scenario written");
    path
}

fn true_shape(shape: SolidShape) -> Shape {
    match shape {
        SolidShape::Ball => Shape::Ball,
        SolidShape::Box => Shape::Box,
        SolidShape::Cylinder => Shape::Cylinder,
    }
}

/// The seen object nearest each true object's resting centre.
fn sensed_for<'a>(moment: &'a Moment, scenario: &Scenario, k: usize) -> &'a ObjectState {
    let truth = scenario.objects[k].rest;
    moment
        .objects
        .iter()
        .filter(|o| o.presence == Presence::Seen)
        .min_by(|a, b| {
            a.position
                .distance(truth)
                .0
                .total_cmp(&b.position.distance(truth).0)
        })
        .unwrap_or_else(|| panic!("no object seen near {}", scenario.objects[k].name))
}

#[test]
fn voxel_models_give_shape_extent_and_the_biggest() {
    let dir = tempfile::tempdir().expect("temp dir");
    for index in 0..SCENES.len() {
        let path = scenario_file(dir.path(), index);
        let scenario = Scenario::load(&path).expect("scenario loads");
        let run = simulate_with_shipped_config(&path, &dir.path().join(format!("s{index}.db")));
        let last = run.moments.last().expect("moments stored");
        assert!(
            last.t.0 >= scenario.duration.0 - 0.5,
            "the last moment at {} s",
            last.t.0
        );
        let mut biggest = (0usize, f64::NEG_INFINITY);
        for (k, object) in scenario.objects.iter().enumerate() {
            let sensed = sensed_for(last, &scenario, k);
            let size = object.size.0;
            let extent = sensed
                .solid
                .extent_m
                .unwrap_or_else(|| panic!("{} has no voxel model", object.name));
            println!(
                "scene {index} {} {} {:.3}: shape {:?} ({:.2}) extent {:.3?} volume {:.2e} size {:.4?}",
                object.name,
                object.shape.as_str(),
                size,
                sensed.shape,
                sensed.solid.shape_confidence,
                extent,
                sensed.solid.volume_m3.unwrap_or(f64::NAN),
                sensed.solid.size_m
            );
            assert_eq!(
                sensed.shape,
                true_shape(object.shape),
                "scene {index}: {}",
                object.name
            );
            for (axis, e) in extent.iter().enumerate() {
                assert!(
                    (e - size).abs() <= 0.01,
                    "scene {index}: {} extent[{axis}] {e:.4} for {size}",
                    object.name
                );
            }
            if sensed.size_m() > biggest.1 {
                biggest = (k, sensed.size_m());
            }
        }
        let truly_biggest = (0..scenario.objects.len())
            .max_by(|&a, &b| {
                scenario.objects[a]
                    .size
                    .0
                    .total_cmp(&scenario.objects[b].size.0)
            })
            .expect("objects");
        assert_eq!(
            scenario.objects[biggest.0].name, scenario.objects[truly_biggest].name,
            "scene {index}: the biggest"
        );
    }
}
