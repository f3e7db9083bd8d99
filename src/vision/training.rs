//! Online training (seed 2.2 "trainmodel", seed 7 "easy online training/tuning"):
//! labelled samples of live frames accumulate per camera and class, and a retrain
//! turns them into a tuned [`ColourModel`].
//!
//! The seed's trainmodel had the hand (or an object) held in the middle of the view and
//! sampled the middle of the image as foreground, then sampled the background (the
//! table cloth, the surroundings, "opposites") with the hand away. [`TrainingSamples`]
//! takes exactly those samples: an area of a frame ([`SampleArea`]: a rectangle, the
//! pixels outside one, or the whole frame) under a [`SampleLabel`].
//!
//! **Held-out split.** A short session has no second set of images to tune on, so each
//! sample is split by rows: rows in every fourth band of [`HOLDOUT_BAND_ROWS`] rows
//! (frame coordinates) are held out, the rest train. Bands rather than single rows or
//! pixels, so a held-out pixel is rarely the immediate neighbour of a trained one and
//! the sweep still rewards smoothing that generalises. The figures therefore measure
//! how well the model carries over to other parts of the same views, not to new
//! lighting: sample more than one frame (the CLI samples for seconds) for that.
//!
//! **Retrain.** The training rows (optionally merged with the counts of the model in
//! use) are swept over smoothing × prior by [`tuning::sweep`] on the held-out rows; the
//! model gets the chosen settings and then the held-out counts too (with a session
//! this short every pixel counts), so the swapped-in model has seen all samples.

use crate::vision::colour_model::{ColourModel, ColourModelError, Prior, check_image};
use crate::vision::region::PixelBox;
use crate::vision::tuning::{self, Sweep, SweepConfig, TuningError};
use thiserror::Error;

/// Fraction of the frame's width and height sampled as "the middle of the view" when
/// no rectangle is given: a hand at arm's length over the table fills about this much
/// of the default rig's view (it must be all hand, or the cloth is learnt as hand).
pub const DEFAULT_CENTRE_FRACTION: f64 = 0.15;
/// Height of a held-out band, rows.
pub const HOLDOUT_BAND_ROWS: u32 = 4;
/// One band in this many is held out (25 %).
pub const HOLDOUT_EVERY: u32 = 4;

/// What a sample teaches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SampleLabel {
    /// The class's colours (the hand, the objects).
    Foreground,
    /// Everything the class must not be confused with.
    Background,
}

impl SampleLabel {
    /// `foreground` or `background`.
    pub fn as_str(self) -> &'static str {
        match self {
            SampleLabel::Foreground => "foreground",
            SampleLabel::Background => "background",
        }
    }
}

/// The pixels of a frame a sample takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleArea {
    /// Every pixel of the rectangle.
    Inside(PixelBox),
    /// Every pixel of the frame outside the rectangle (the surroundings of a hand
    /// held in the middle, in the same frame).
    Outside(PixelBox),
}

impl SampleArea {
    /// The whole frame.
    pub fn whole(width: u32, height: u32) -> Self {
        SampleArea::Inside(PixelBox {
            x: 0,
            y: 0,
            width,
            height,
        })
    }

    /// The rectangle the area is defined by.
    pub fn rect(&self) -> PixelBox {
        match *self {
            SampleArea::Inside(r) | SampleArea::Outside(r) => r,
        }
    }
}

/// Errors of sampling and retraining.
#[derive(Debug, Error)]
pub enum TrainingError {
    /// A rectangle of no pixels.
    #[error("the sample rectangle x={x} y={y} {width}x{height} has no pixels", x = .0.x, y = .0.y, width = .0.width, height = .0.height)]
    EmptyRect(PixelBox),
    /// An area that takes no pixel of the frame (outside a rectangle covering it all).
    #[error("the sample area takes no pixel of the {width}x{height} frame")]
    NothingSampled {
        /// Frame width, pixels.
        width: u32,
        /// Frame height, pixels.
        height: u32,
    },
    /// Retraining needs both labels, in training and held-out rows.
    #[error(
        "retraining needs foreground and background samples: have {foreground_pixels} foreground and {background_pixels} background pixels ({held_out_foreground} and {held_out_background} of them held out); sample {missing}"
    )]
    MissingSamples {
        /// Foreground pixels sampled.
        foreground_pixels: u64,
        /// Background pixels sampled.
        background_pixels: u64,
        /// Of them held out.
        held_out_foreground: u64,
        /// Of them held out.
        held_out_background: u64,
        /// What to sample next, in words.
        missing: &'static str,
    },
    /// An FPR cap outside [0, 1].
    #[error("fpr_max must be between 0 and 1, got {0}")]
    BadFprCap(f64),
    /// A frame or rectangle the colour model refuses (wrong length, outside the frame).
    #[error(transparent)]
    Model(#[from] ColourModelError),
    /// The sweep failed (no point under the FPR cap).
    #[error(transparent)]
    Tuning(#[from] TuningError),
}

/// Samples and pixels of one label.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LabelCounts {
    /// Samples taken (calls of [`TrainingSamples::add`]).
    pub samples: u64,
    /// Pixels taken, training and held out.
    pub pixels: u64,
    /// Of them held out for the sweep.
    pub held_out_pixels: u64,
}

/// The labelled samples of one camera and class, kept as histograms (a sample's
/// pixels are counted and dropped: a session of minutes costs a few MB, not frames).
#[derive(Clone, Debug, PartialEq)]
pub struct TrainingSamples {
    training: ColourModel,
    held_out: ColourModel,
    foreground: LabelCounts,
    background: LabelCounts,
}

impl TrainingSamples {
    /// No samples yet, histograms of `bins` bins a channel.
    pub fn new(bins: u32) -> Result<Self, TrainingError> {
        Ok(Self {
            training: ColourModel::new(bins)?,
            held_out: ColourModel::new(bins)?,
            foreground: LabelCounts::default(),
            background: LabelCounts::default(),
        })
    }

    /// Bins per channel of the histograms.
    pub fn bins(&self) -> u32 {
        self.training.bins()
    }

    /// The counts of `label`.
    pub fn counts(&self, label: SampleLabel) -> LabelCounts {
        match label {
            SampleLabel::Foreground => self.foreground,
            SampleLabel::Background => self.background,
        }
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        let bins = self.bins();
        // bins came from a valid model, so new() cannot fail; keep the old on the impossible
        if let Ok(fresh) = Self::new(bins) {
            *self = fresh;
        }
    }

    /// Samples `area` of an RGB8 frame under `label`; returns the counts the sample
    /// added (one sample, its pixels, how many of them were held out).
    pub fn add(
        &mut self,
        width: u32,
        height: u32,
        rgb: &[u8],
        label: SampleLabel,
        area: SampleArea,
    ) -> Result<LabelCounts, TrainingError> {
        let rect = area.rect();
        if rect.width == 0 || rect.height == 0 {
            return Err(TrainingError::EmptyRect(rect));
        }
        check_image(width, height, rgb)?;
        if !rect.fits_in(width, height) {
            return Err(ColourModelError::RectOutside {
                rect,
                width,
                height,
            }
            .into());
        }
        let is_fg = label == SampleLabel::Foreground;
        let mut added = LabelCounts {
            samples: 1,
            ..LabelCounts::default()
        };
        let row_len = width as usize * 3;
        for (y, row) in rgb.chunks_exact(row_len).enumerate() {
            let y = y as u32;
            let held = (y / HOLDOUT_BAND_ROWS) % HOLDOUT_EVERY == HOLDOUT_EVERY - 1;
            let target = if held {
                &mut self.held_out
            } else {
                &mut self.training
            };
            let mut count = |px: &[u8]| {
                target.add_pixel(px[0], px[1], px[2], is_fg);
                added.pixels += 1;
                if held {
                    added.held_out_pixels += 1;
                }
            };
            let (x0, x1) = (rect.x as usize * 3, (rect.x + rect.width) as usize * 3);
            let in_rows = y >= rect.y && y - rect.y < rect.height;
            match area {
                SampleArea::Inside(_) if in_rows => row[x0..x1].chunks_exact(3).for_each(count),
                SampleArea::Inside(_) => {}
                SampleArea::Outside(_) if in_rows => {
                    row[..x0].chunks_exact(3).for_each(&mut count);
                    row[x1..].chunks_exact(3).for_each(count);
                }
                SampleArea::Outside(_) => row.chunks_exact(3).for_each(count),
            }
        }
        if added.pixels == 0 {
            return Err(TrainingError::NothingSampled { width, height });
        }
        let counts = match label {
            SampleLabel::Foreground => &mut self.foreground,
            SampleLabel::Background => &mut self.background,
        };
        counts.samples += added.samples;
        counts.pixels += added.pixels;
        counts.held_out_pixels += added.held_out_pixels;
        Ok(added)
    }

    /// Whether a retrain can run: both labels sampled, in training and held-out rows.
    fn check_complete(&self) -> Result<(), TrainingError> {
        let trained = |c: &LabelCounts| c.pixels > c.held_out_pixels;
        let held = |c: &LabelCounts| c.held_out_pixels > 0;
        let (fg, bg) = (&self.foreground, &self.background);
        let missing = match (fg.pixels > 0, bg.pixels > 0) {
            (false, false) => "the class in the middle of the view, then the background",
            (false, true) => "the foreground (the class in the middle of the view)",
            (true, false) => "the background (with the class out of view)",
            _ if !(trained(fg) && held(fg)) => {
                "a taller foreground area (it needs rows to hold out)"
            }
            _ if !(trained(bg) && held(bg)) => {
                "a taller background area (it needs rows to hold out)"
            }
            _ => return Ok(()),
        };
        Err(TrainingError::MissingSamples {
            foreground_pixels: fg.pixels,
            background_pixels: bg.pixels,
            held_out_foreground: fg.held_out_pixels,
            held_out_background: bg.held_out_pixels,
            missing,
        })
    }
}

/// How to retrain.
#[derive(Clone, Debug, PartialEq)]
pub struct RetrainOptions {
    /// Choose the best TPR with FPR at most this on the held-out rows; best F1 when `None`.
    pub fpr_max: Option<f64>,
    /// Smoothing amounts to sweep.
    pub passes: Vec<u32>,
}

impl Default for RetrainOptions {
    fn default() -> Self {
        Self {
            fpr_max: None,
            passes: tuning::DEFAULT_SWEEP_PASSES.to_vec(),
        }
    }
}

/// A retrained model and the sweep that tuned it.
#[derive(Clone, Debug, PartialEq)]
pub struct Retrained {
    /// The model: every sample's counts (plus the base's when merged), tuned.
    pub model: ColourModel,
    /// The sweep on the held-out rows; its chosen point set the model's settings.
    pub sweep: Sweep,
    /// Held-out pixels the sweep scored: foreground, background.
    pub held_out: (u64, u64),
}

/// Builds a colour model from `samples` — from scratch, or on top of the counts of
/// `base` (the model in use) — and tunes it by an ROC sweep on the held-out rows.
pub fn retrain(
    samples: &TrainingSamples,
    base: Option<&ColourModel>,
    options: &RetrainOptions,
) -> Result<Retrained, TrainingError> {
    if let Some(cap) = options.fpr_max
        && !(cap.is_finite() && (0.0..=1.0).contains(&cap))
    {
        return Err(TrainingError::BadFprCap(cap));
    }
    samples.check_complete()?;
    let mut model = samples.training.clone();
    if let Some(base) = base {
        model.merge_counts(base)?;
        model.set_alpha(base.alpha())?;
    }
    let config = SweepConfig::for_model(&model, options.passes.clone(), options.fpr_max);
    let sweep = tuning::sweep(&model, &samples.held_out, &config)?;
    let chosen = *sweep.chosen_point();
    model.set_smoothing_passes(chosen.passes);
    model.set_prior(Prior::Foreground(chosen.prior_fg))?;
    model.merge_counts(&samples.held_out)?;
    Ok(Retrained {
        model,
        sweep,
        held_out: (
            samples.foreground.held_out_pixels,
            samples.background.held_out_pixels,
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::SessionTime;
    use crate::frame::{CameraId, Frame};
    use crate::vision::colour_model::{DEFAULT_BINS, centre_rect};
    use crate::vision::segmenter::{Segmenter, SegmenterConfig};

    const W: u32 = 160;
    const H: u32 = 120;
    /// A navy cloth with a little noise, and a skin-coloured patch.
    const CLOTH: [u8; 3] = [30, 40, 90];
    const SKIN: [u8; 3] = [205, 150, 125];

    /// A frame of cloth with a skin patch over `patch` (if any); the colours wobble by
    /// a few levels so neighbouring cells are seen, as in a real frame.
    fn frame(patch: Option<PixelBox>) -> Vec<u8> {
        let mut rgb = Vec::with_capacity((W * H * 3) as usize);
        for y in 0..H {
            for x in 0..W {
                let base = match patch {
                    Some(p) if p.contains(x, y) => SKIN,
                    _ => CLOTH,
                };
                let wobble = ((x * 7 + y * 13) % 9) as u8;
                rgb.extend(base.iter().map(|&c| c.saturating_add(wobble)));
            }
        }
        rgb
    }

    fn middle() -> PixelBox {
        centre_rect(W, H, 0.4)
    }

    fn hand_regions(
        table: &crate::vision::decision_table::DecisionTable,
        rgb: &[u8],
    ) -> Vec<PixelBox> {
        let frame = Frame::new(CameraId::Left, 0, SessionTime(0.0), W, H, rgb.to_vec()).unwrap();
        let mut segmenter = Segmenter::new(SegmenterConfig::default()).unwrap();
        let seg = segmenter.segment(table, &frame).unwrap();
        seg.regions.iter().map(|r| r.bbox).collect()
    }

    /// The seed's procedure: the hand in the middle, sample; hand away, sample the
    /// background; retrain. A model that called skin background finds no region
    /// before, the retrained one finds the patch where it is.
    #[test]
    fn retraining_changes_what_is_segmented() {
        let with_hand = frame(Some(middle()));
        let cloth_only = frame(None);
        // The model in use: skin taught as background (a model for some other class).
        let mut wrong = ColourModel::new(DEFAULT_BINS).unwrap();
        wrong
            .train_rects(W, H, &with_hand, &[], &[middle()])
            .unwrap();
        for _ in 0..10 {
            wrong.add_pixel(0, 255, 0, true);
        }
        assert!(hand_regions(&wrong.decision_table(), &with_hand).is_empty());

        let mut samples = TrainingSamples::new(DEFAULT_BINS).unwrap();
        let fg = samples
            .add(
                W,
                H,
                &with_hand,
                SampleLabel::Foreground,
                SampleArea::Inside(middle()),
            )
            .unwrap();
        assert_eq!(fg.pixels, u64::from(middle().width * middle().height));
        assert!(fg.held_out_pixels > 0 && fg.held_out_pixels < fg.pixels / 3);
        samples
            .add(
                W,
                H,
                &cloth_only,
                SampleLabel::Background,
                SampleArea::whole(W, H),
            )
            .unwrap();
        let retrained = retrain(&samples, None, &RetrainOptions::default()).unwrap();
        let chosen = retrained.sweep.chosen_point().confusion;
        assert!(chosen.f1() > 0.99, "f1 {}", chosen.f1());
        // Every sampled pixel is in the swapped-in model.
        let total = samples.counts(SampleLabel::Foreground).pixels
            + samples.counts(SampleLabel::Background).pixels;
        assert_eq!(
            retrained.model.foreground().total() + retrained.model.background().total(),
            total
        );

        // The patch moved: the model finds it where it is now, and nothing else.
        let moved = PixelBox {
            x: 10,
            y: 10,
            width: 40,
            height: 30,
        };
        let regions = hand_regions(&retrained.model.decision_table(), &frame(Some(moved)));
        assert_eq!(regions.len(), 1, "{regions:?}");
        let found = regions[0];
        assert!(
            found.x.abs_diff(moved.x) <= 5 && found.y.abs_diff(moved.y) <= 5,
            "{found:?}"
        );
        assert!(hand_regions(&retrained.model.decision_table(), &cloth_only).is_empty());
    }

    /// Merging keeps what the model in use knew: a colour only the base saw as
    /// foreground stays foreground after a merge, and is lost from scratch.
    #[test]
    fn merge_keeps_the_base_models_colours() {
        let with_hand = frame(Some(middle()));
        let mut samples = TrainingSamples::new(DEFAULT_BINS).unwrap();
        samples
            .add(
                W,
                H,
                &with_hand,
                SampleLabel::Foreground,
                SampleArea::Inside(middle()),
            )
            .unwrap();
        samples
            .add(
                W,
                H,
                &with_hand,
                SampleLabel::Background,
                SampleArea::Outside(middle()),
            )
            .unwrap();
        let mut base = ColourModel::new(DEFAULT_BINS).unwrap();
        for _ in 0..5000 {
            base.add_pixel(140, 200, 60, true);
            base.add_pixel(CLOTH[0], CLOTH[1], CLOTH[2], false);
        }
        let options = RetrainOptions::default();
        let merged = retrain(&samples, Some(&base), &options).unwrap();
        let scratch = retrain(&samples, None, &options).unwrap();
        // A colour only the base saw (as foreground) stays foreground; the cloth the
        // base and the samples both call background stays background.
        let t = merged.model.decision_table();
        assert!(t.is_foreground(140, 200, 60));
        assert!(!t.is_foreground(CLOTH[0], CLOTH[1], CLOTH[2]));
        let cell = merged.model.foreground().index(140, 200, 60);
        assert_eq!(merged.model.foreground().counts()[cell], 5000);
        assert_eq!(scratch.model.foreground().counts()[cell], 0);
        for m in [&merged.model, &scratch.model] {
            let t = m.decision_table();
            assert!(t.is_foreground(SKIN[0] + 4, SKIN[1] + 4, SKIN[2] + 4));
            assert!(!t.is_foreground(CLOTH[0] + 4, CLOTH[1] + 4, CLOTH[2] + 4));
        }
        assert_eq!(
            merged.model.foreground().total(),
            scratch.model.foreground().total() + base.foreground().total()
        );
    }

    #[test]
    fn outside_takes_the_rest_of_the_frame() {
        let rgb = frame(None);
        let mut samples = TrainingSamples::new(DEFAULT_BINS).unwrap();
        let r = middle();
        let c = samples
            .add(W, H, &rgb, SampleLabel::Background, SampleArea::Outside(r))
            .unwrap();
        assert_eq!(c.pixels, u64::from(W * H - r.width * r.height));
        // Rows 12..16 of every 16 are held out: 7 bands of the 120 rows (112..120
        // is the start of an eighth group, all training).
        let whole = samples
            .add(W, H, &rgb, SampleLabel::Background, SampleArea::whole(W, H))
            .unwrap();
        assert_eq!(whole.held_out_pixels, u64::from(W * 7 * HOLDOUT_BAND_ROWS));
        assert_eq!(samples.counts(SampleLabel::Background).samples, 2);
        let everything = SampleArea::Outside(PixelBox {
            x: 0,
            y: 0,
            width: W,
            height: H,
        });
        assert!(matches!(
            samples.add(W, H, &rgb, SampleLabel::Background, everything),
            Err(TrainingError::NothingSampled { .. })
        ));
        samples.clear();
        assert_eq!(
            samples.counts(SampleLabel::Background),
            LabelCounts::default()
        );
    }

    #[test]
    fn bad_samples_and_incomplete_sessions_are_refused_with_what_to_do() {
        let rgb = frame(None);
        let mut samples = TrainingSamples::new(DEFAULT_BINS).unwrap();
        let outside = PixelBox {
            x: 150,
            y: 0,
            width: 20,
            height: 10,
        };
        let err = samples
            .add(
                W,
                H,
                &rgb,
                SampleLabel::Foreground,
                SampleArea::Inside(outside),
            )
            .unwrap_err();
        assert!(
            err.to_string().contains("not inside the 160x120 frame"),
            "{err}"
        );
        let empty = PixelBox {
            x: 0,
            y: 0,
            width: 0,
            height: 10,
        };
        assert!(matches!(
            samples.add(
                W,
                H,
                &rgb,
                SampleLabel::Foreground,
                SampleArea::Inside(empty)
            ),
            Err(TrainingError::EmptyRect(_))
        ));
        assert!(
            samples
                .add(
                    W,
                    H,
                    &rgb[3..],
                    SampleLabel::Foreground,
                    SampleArea::whole(W, H)
                )
                .is_err()
        );
        let err = retrain(&samples, None, &RetrainOptions::default()).unwrap_err();
        assert!(err.to_string().contains("then the background"), "{err}");
        samples
            .add(W, H, &rgb, SampleLabel::Background, SampleArea::whole(W, H))
            .unwrap();
        let err = retrain(&samples, None, &RetrainOptions::default()).unwrap_err();
        assert!(err.to_string().contains("sample the foreground"), "{err}");
        // Three rows hold nothing out.
        let thin = PixelBox {
            x: 0,
            y: 0,
            width: W,
            height: 3,
        };
        samples
            .add(
                W,
                H,
                &rgb,
                SampleLabel::Foreground,
                SampleArea::Inside(thin),
            )
            .unwrap();
        let err = retrain(&samples, None, &RetrainOptions::default()).unwrap_err();
        assert!(err.to_string().contains("taller foreground area"), "{err}");
        let bad_cap = RetrainOptions {
            fpr_max: Some(1.5),
            ..RetrainOptions::default()
        };
        assert!(matches!(
            retrain(&samples, None, &bad_cap),
            Err(TrainingError::BadFprCap(_))
        ));
    }

    /// The FPR cap picks a point under it: on a frame where the skin patch and the
    /// cloth share some pixels, a tight cap gives up some TPR for FPR.
    #[test]
    fn fpr_cap_is_honoured() {
        let with_hand = frame(Some(middle()));
        let mut samples = TrainingSamples::new(DEFAULT_BINS).unwrap();
        // A foreground rectangle larger than the patch: some cloth is labelled hand.
        let loose = centre_rect(W, H, 0.6);
        samples
            .add(
                W,
                H,
                &with_hand,
                SampleLabel::Foreground,
                SampleArea::Inside(loose),
            )
            .unwrap();
        samples
            .add(
                W,
                H,
                &frame(None),
                SampleLabel::Background,
                SampleArea::whole(W, H),
            )
            .unwrap();
        let capped = retrain(
            &samples,
            None,
            &RetrainOptions {
                fpr_max: Some(0.0),
                ..RetrainOptions::default()
            },
        )
        .unwrap();
        assert_eq!(capped.sweep.chosen_point().confusion.fpr(), 0.0);
        assert!(
            capped
                .model
                .decision_table()
                .is_foreground(SKIN[0] + 4, SKIN[1] + 4, SKIN[2] + 4)
        );
    }
}
