//! One rendered frame pair through the real segmenter (shipped colour models), the
//! hand-end finder and the stereo matcher, as the pipeline's stages do it but without
//! the objecter: every region of the frame goes in.

use ripley::camera::synthetic::StereoView;
use ripley::config::Config;
use ripley::frame::{CameraId, SessionTime};
use ripley::geometry::Rig;
use ripley::runtime::{load_models, locate_config_models};
use ripley::vision::colour_model::ColourClass;
use ripley::vision::endpoint::hand_ends;
use ripley::vision::percept::StereoPercepts;
use ripley::vision::segmenter::{Segmenter, refine};
use ripley::vision::stereo::{StereoInput, StereoMatcher};

/// Track ids for hands start here so they never collide with objects' (as in the pipeline).
const HAND_TRACK_BASE: u32 = 1 << 20;

/// The percepts of `view` ranged through `rig`.
pub fn percepts(config: &Config, view: &StereoView, rig: &Rig) -> StereoPercepts {
    let models = locate_config_models(config)
        .and_then(|location| load_models(&location))
        .expect("shipped models");
    let mut segmenter = Segmenter::new(config.segmenter.clone()).expect("segmenter");
    let mut per_eye = |camera: CameraId| -> Vec<StereoInput> {
        let frame = &view.eye(camera).frame;
        let table = |class| models.get(camera, class).expect("model loaded");
        // As the pipeline's segmenter stage does: the block vote, then pixel level.
        let segment = |segmenter: &mut Segmenter, class| {
            let table = table(class);
            let mut seg = segmenter.segment(&table, frame).expect("segment");
            if config.segmenter.refine_pixels {
                refine(&mut seg, &table, frame.width, frame.height, frame.pixels());
            }
            seg
        };
        let hands = segment(&mut segmenter, ColourClass::Hand);
        let objects = segment(&mut segmenter, ColourClass::Objects);
        let mut items = Vec::new();
        for (i, region) in hands.regions.iter().enumerate() {
            if let Ok(ends) = hand_ends(&hands, region, frame.width, frame.height, &config.endpoint)
            {
                items.push(StereoInput {
                    track: HAND_TRACK_BASE + i as u32,
                    region: region.clone(),
                    hand: Some(ends),
                    first_seen: SessionTime(0.0),
                });
            }
        }
        for (i, region) in objects.regions.iter().enumerate() {
            items.push(StereoInput {
                track: i as u32,
                region: region.clone(),
                hand: None,
                first_seen: SessionTime(0.0),
            });
        }
        items
    };
    let (left, right) = (per_eye(CameraId::Left), per_eye(CameraId::Right));
    let matcher = StereoMatcher::new(rig.clone(), config.stereo.clone()).expect("matcher");
    matcher
        .match_pair(SessionTime(0.0), &left, &right)
        .expect("match")
}

/// A one-second scene for the depth checks: 5 cm balls at `balls` on the table and a hand
/// whose tip hovers at `tip`; `extra` goes in after the header (e.g. a `[lens]` table).
pub fn depth_scene_text(extra: &str, balls: &[[f64; 2]], tip: [f64; 3], wrist: [f64; 3]) -> String {
    let mut text = format!("name = \"depth\"\nduration_s = 1.0\nfps = 15.0\nseed = 3\n{extra}");
    let colours = ["#e3c22a", "#2e9e4a", "#c8322d", "#3050c8"];
    for (i, at) in balls.iter().enumerate() {
        text.push_str(&format!(
            "[[objects]]\nname = \"b{i}\"\nshape = \"ball\"\ncolor = \"{}\"\nsize_m = 0.05\nat = [{:.3}, {:.3}]\n",
            colours[i % colours.len()],
            at[0],
            at[1]
        ));
    }
    for t in [0.0, 1.0] {
        text.push_str(&format!(
            "[[hand]]\nt = {t}\ntip = [{:.3}, {:.3}, {:.3}]\nwrist = [{:.3}, {:.3}, {:.3}]\n",
            tip[0], tip[1], tip[2], wrist[0], wrist[1], wrist[2]
        ));
    }
    text
}
