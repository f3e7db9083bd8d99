//! The stereo matcher on a realistic pair of frames: 2 hands and 6 objects an eye
//! (two Kuhn–Munkres assignments, ranging, hand tips), and the hand endpoint on one
//! 720×480 segmentation. `cargo bench --bench stereo`.

use criterion::{Criterion, criterion_group, criterion_main};
use ripley::frame::{CameraId, SessionTime};
use ripley::geometry::{Rig, RigConfig};
use ripley::units::{PixelPoint, Rgb8, TablePoint};
use ripley::vision::endpoint::{EndpointConfig, HandEnds, hand_ends};
use ripley::vision::region::{Ellipse, PixelBox, Region};
use ripley::vision::segmenter::Segmentation;
use ripley::vision::stereo::{StereoConfig, StereoInput, StereoMatcher};
use std::hint::black_box;

const WIDTH: u32 = 720;
const HEIGHT: u32 = 480;
const BLOCK: u32 = 5;

/// A region record for a disc of `diameter` pixels at `centre`.
fn disc(label: u32, centre: PixelPoint, diameter: f64, colour: Rgb8) -> Region {
    Region {
        label,
        area_px: (std::f64::consts::PI * diameter * diameter / 4.0) as u32,
        bbox: PixelBox {
            x: (centre.x - diameter / 2.0).max(0.0) as u32,
            y: (centre.y - diameter / 2.0).max(0.0) as u32,
            width: diameter as u32,
            height: diameter as u32,
        },
        ellipse: Ellipse {
            centre,
            major: diameter,
            minor: diameter,
            angle: 0.0,
        },
        mean_colour: colour,
    }
}

/// A hand as a vertical bar of blocks from the top border down to `tip`, labelled
/// `label` in `labels`, with its region record.
fn hand(labels: &mut [u16], label: u16, tip: PixelPoint) -> Region {
    let grid_width = WIDTH / BLOCK;
    let (bx0, bx1) = ((tip.x as u32 - 15) / BLOCK, (tip.x as u32 + 15) / BLOCK);
    let by1 = tip.y as u32 / BLOCK;
    for by in 0..=by1 {
        for bx in bx0..=bx1 {
            labels[(by * grid_width + bx) as usize] = label;
        }
    }
    let (w, h) = (
        f64::from((bx1 - bx0 + 1) * BLOCK),
        f64::from((by1 + 1) * BLOCK),
    );
    Region {
        label: u32::from(label),
        area_px: (w * h) as u32,
        bbox: PixelBox {
            x: bx0 * BLOCK,
            y: 0,
            width: w as u32,
            height: h as u32,
        },
        ellipse: Ellipse {
            centre: PixelPoint::new(f64::from(bx0 * BLOCK) + w / 2.0 - 0.5, h / 2.0 - 0.5),
            major: h / 3f64.sqrt() * 2.0,
            minor: w / 3f64.sqrt() * 2.0,
            angle: std::f64::consts::FRAC_PI_2,
        },
        mean_colour: Rgb8::new(200, 150, 120),
    }
}

struct Eye {
    segmentation: Segmentation,
    items: Vec<StereoInput>,
}

fn eye(rig: &Rig, camera: CameraId) -> Eye {
    let colours = [
        Rgb8::new(0x2e, 0x9e, 0x4a),
        Rgb8::new(0xc8, 0x20, 0x20),
        Rgb8::new(0x20, 0x40, 0xc0),
        Rgb8::new(0xe0, 0xc0, 0x20),
        Rgb8::new(0x2e, 0x9e, 0x4a),
        Rgb8::new(0x80, 0x30, 0xa0),
    ];
    let mut labels = vec![0u16; ((WIDTH / BLOCK) * (HEIGHT / BLOCK)) as usize];
    let mut items = Vec::new();
    for (k, colour) in colours.into_iter().enumerate() {
        let at = TablePoint::new(
            -0.2 + 0.08 * k as f64,
            if k % 2 == 0 { -0.1 } else { 0.12 },
            0.03,
        );
        let head = rig.table_to_head(at);
        let centre = rig.project_head(camera, head).unwrap_or_default();
        let diameter = 0.06 * rig.intrinsics.focal_px / head.z;
        items.push(StereoInput {
            track: k as u32 + 10,
            region: disc(k as u32 + 10, centre, diameter, colour),
            hand: None,
            first_seen: SessionTime(0.0),
        });
    }
    let mut hand_regions = Vec::new();
    for (label, at) in [
        (1u16, TablePoint::new(-0.12, 0.05, 0.05)),
        (2, TablePoint::new(0.1, 0.0, 0.05)),
    ] {
        let tip = rig.project(camera, at).unwrap_or_default();
        hand_regions.push(hand(&mut labels, label, tip));
    }
    let segmentation = Segmentation {
        regions: hand_regions.clone(),
        block: BLOCK,
        grid_width: WIDTH / BLOCK,
        grid_height: HEIGHT / BLOCK,
        labels,
        fine: Default::default(),
    };
    for region in hand_regions {
        let ends: HandEnds = hand_ends(
            &segmentation,
            &region,
            WIDTH,
            HEIGHT,
            &EndpointConfig::default(),
        )
        .expect("a drawn hand has ends");
        items.push(StereoInput {
            track: region.label,
            region,
            hand: Some(ends),
            first_seen: SessionTime(0.0),
        });
    }
    Eye {
        segmentation,
        items,
    }
}

fn bench(c: &mut Criterion) {
    let rig = Rig::from_config(&RigConfig::default()).expect("default rig");
    let matcher = StereoMatcher::new(rig.clone(), StereoConfig::default()).expect("default config");
    let (left, right) = (eye(&rig, CameraId::Left), eye(&rig, CameraId::Right));
    let check = matcher
        .match_pair(SessionTime(0.0), &left.items, &right.items)
        .expect("valid inputs");
    assert_eq!(
        (check.objects.len(), check.hands.len()),
        (6, 2),
        "{check:?}"
    );

    c.bench_function("match_pair 2 hands + 6 objects an eye", |b| {
        b.iter(|| {
            matcher
                .match_pair(
                    SessionTime(0.0),
                    black_box(&left.items),
                    black_box(&right.items),
                )
                .expect("valid inputs")
        })
    });
    let region = &left.segmentation.regions[0];
    c.bench_function("hand_ends on a 720x480 segmentation", |b| {
        b.iter(|| {
            hand_ends(
                black_box(&left.segmentation),
                region,
                WIDTH,
                HEIGHT,
                &EndpointConfig::default(),
            )
            .expect("a drawn hand has ends")
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
