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

/// Episode 28 of the development seeds, still: an orange cylinder with a blue one 7.5 cm
/// behind it along the eyes' line of sight (the head looks from (0, -0.35, 0.7)), so in
/// each eye the blue one's silhouette rises from behind the orange one's top, and a
/// green ball, the biggest, in the clear.
const OCCLUDED_SCENE: &str = r##"
[[objects]]
name = "orange"
shape = "cylinder"
color = "#e07a1f"
size_m = 0.0565
at = [0.14, 0.06]

[[objects]]
name = "blue"
shape = "cylinder"
color = "#3a78e0"
size_m = 0.047
at = [0.17, 0.13]

[[objects]]
name = "green"
shape = "ball"
color = "#2e9e4a"
size_m = 0.0775
at = [-0.10, 0.05]
"##;

fn scenario_file(dir: &Path, name: &str, seed: usize, objects: &str) -> std::path::PathBuf {
    let text = format!("name = \"{name}\"\nduration_s = 2.5\nfps = 15.0\nseed = {seed}\n{objects}");
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).expect("scenario written");
    path
}

/// The scenario's object that is truly the biggest.
fn truly_biggest(scenario: &Scenario) -> usize {
    (0..scenario.objects.len())
        .max_by(|&a, &b| {
            scenario.objects[a]
                .size
                .0
                .total_cmp(&scenario.objects[b].size.0)
        })
        .expect("objects")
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
    for (index, objects) in SCENES.iter().enumerate() {
        let path = scenario_file(dir.path(), &format!("shapes-{index}"), 20 + index, objects);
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
        assert_eq!(
            scenario.objects[biggest.0].name,
            scenario.objects[truly_biggest(&scenario)].name,
            "scene {index}: the biggest"
        );
    }
}

/// An object partly hidden by another in the eyes' view is not sized by the pair: in
/// every moment with voxel models, each seen object's size (what the size words take)
/// is within 1.5 cm (the margin "the biggest" must resolve) of the true object nearest
/// it, and the biggest seen object is the green ball, by the script the biggest. (The
/// blue cylinder's silhouettes join the orange one's in both eyes: it is not seen on
/// its own, and the joined outline is nearest the orange one.)
#[test]
fn an_object_partly_hidden_by_another_keeps_its_size_and_the_biggest_stays_right() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = scenario_file(dir.path(), "occluded", 28, OCCLUDED_SCENE);
    let scenario = Scenario::load(&path).expect("scenario loads");
    let run = simulate_with_shipped_config(&path, &dir.path().join("occluded.db"));
    let biggest = truly_biggest(&scenario);
    let modelled: Vec<&Moment> = run
        .moments
        .iter()
        .filter(|m| m.objects.iter().any(|o| o.solid.extent_m.is_some()))
        .collect();
    assert!(
        modelled.len() >= 2,
        "only {} moments with a voxel model",
        modelled.len()
    );
    for moment in modelled {
        let seen: Vec<&ObjectState> = moment
            .objects
            .iter()
            .filter(|o| o.presence == Presence::Seen)
            .collect();
        for sensed in &seen {
            let nearest = scenario
                .objects
                .iter()
                .min_by(|a, b| {
                    a.rest
                        .distance(sensed.position)
                        .0
                        .total_cmp(&b.rest.distance(sensed.position).0)
                })
                .expect("objects");
            let size = sensed.size_m();
            println!(
                "t = {:.2} s: seen near {} ({}): {:?} ({:.2}) extent {:.3?} size {size:.4}",
                moment.t.0,
                nearest.name,
                nearest.size.0,
                sensed.shape,
                sensed.solid.shape_confidence,
                sensed.solid.extent_m
            );
            assert!(
                (size - nearest.size.0).abs() <= 0.015,
                "t = {:.2} s: the object near {} is {size:.4} m, truly {}",
                moment.t.0,
                nearest.name,
                nearest.size.0
            );
        }
        let largest = seen
            .iter()
            .max_by(|a, b| a.size_m().total_cmp(&b.size_m()))
            .expect("objects seen");
        assert_eq!(
            largest.id,
            sensed_for(moment, &scenario, biggest).id,
            "t = {:.2} s: the biggest is not the {}",
            moment.t.0,
            scenario.objects[biggest].name
        );
    }
}
