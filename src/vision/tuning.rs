//! Tuning by ROC (seed 4.1: "the histograms were progressively smoothed, until we got
//! satisfactory False Positive/False Negative ratios").
//!
//! The sweep tries every (smoothing passes, foreground prior) pair on a held-out split
//! and picks an operating point: the best F1, or the best TPR whose FPR stays under a
//! cap. A pixel's decision depends only on its colour cell, so the held-out pixels are
//! kept as two histograms at the model's bins (truth fg, truth bg); the confusion of a
//! table is then a sum over cells, exact and independent of the image count.

use crate::vision::colour_model::{ColourHistogram, ColourModel, ColourModelError, Likelihoods};
use crate::vision::decision_table::DecisionTable;
use thiserror::Error;

/// Smoothing amounts the sweep tries when none are given.
pub const DEFAULT_SWEEP_PASSES: [u32; 7] = [0, 1, 2, 3, 4, 6, 8];
/// Number of prior values (evenly spaced in log-odds) the sweep tries by default.
pub const DEFAULT_PRIOR_STEPS: usize = 41;
/// Log-odds range of the default priors: p(fg) from about 0.0025 to 0.9975.
const DEFAULT_PRIOR_LOG_ODDS_SPAN: f64 = 6.0;

/// Pixel counts of a binary decision against the truth.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Confusion {
    /// Foreground decided, foreground in truth.
    pub true_positives: u64,
    /// Foreground decided, background in truth.
    pub false_positives: u64,
    /// Background decided, foreground in truth.
    pub false_negatives: u64,
    /// Background decided, background in truth.
    pub true_negatives: u64,
}

impl Confusion {
    /// Counts one pixel.
    #[inline(always)]
    pub fn add(&mut self, decided_foreground: bool, truly_foreground: bool) {
        match (decided_foreground, truly_foreground) {
            (true, true) => self.true_positives += 1,
            (true, false) => self.false_positives += 1,
            (false, true) => self.false_negatives += 1,
            (false, false) => self.true_negatives += 1,
        }
    }

    /// Counts of two decision/truth sequences side by side.
    pub fn from_pairs(pairs: impl IntoIterator<Item = (bool, bool)>) -> Self {
        let mut c = Self::default();
        for (d, t) in pairs {
            c.add(d, t);
        }
        c
    }

    /// Adds another confusion's counts (pooling pixels over images).
    pub fn merge(&mut self, other: &Confusion) {
        self.true_positives += other.true_positives;
        self.false_positives += other.false_positives;
        self.false_negatives += other.false_negatives;
        self.true_negatives += other.true_negatives;
    }

    /// All pixels counted.
    pub fn total(&self) -> u64 {
        self.true_positives + self.false_positives + self.false_negatives + self.true_negatives
    }

    /// Recall, TP / (TP + FN); 0 when there is no foreground in truth.
    pub fn tpr(&self) -> f64 {
        ratio(
            self.true_positives,
            self.true_positives + self.false_negatives,
        )
    }

    /// FP / (FP + TN); 0 when there is no background in truth.
    pub fn fpr(&self) -> f64 {
        ratio(
            self.false_positives,
            self.false_positives + self.true_negatives,
        )
    }

    /// TP / (TP + FP); 0 when nothing was decided foreground.
    pub fn precision(&self) -> f64 {
        ratio(
            self.true_positives,
            self.true_positives + self.false_positives,
        )
    }

    /// Harmonic mean of precision and recall, 2TP / (2TP + FP + FN); 0 when undefined.
    pub fn f1(&self) -> f64 {
        ratio(
            2 * self.true_positives,
            2 * self.true_positives + self.false_positives + self.false_negatives,
        )
    }

    /// Intersection over union of decided and true foreground, TP / (TP + FP + FN).
    pub fn iou(&self) -> f64 {
        ratio(
            self.true_positives,
            self.true_positives + self.false_positives + self.false_negatives,
        )
    }
}

fn ratio(num: u64, den: u64) -> f64 {
    if den == 0 {
        0.0
    } else {
        num as f64 / den as f64
    }
}

/// How the operating point is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Criterion {
    /// Highest F1 on the held-out split.
    BestF1,
    /// Highest TPR among points with FPR ≤ the cap (ties: lower FPR).
    BestTprUnderFpr(f64),
}

/// What the sweep tries.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepConfig {
    /// Smoothing amounts.
    pub passes: Vec<u32>,
    /// Foreground priors, each strictly between 0 and 1.
    pub priors: Vec<f64>,
    /// The choice of operating point.
    pub criterion: Criterion,
}

impl Default for SweepConfig {
    fn default() -> Self {
        Self {
            passes: DEFAULT_SWEEP_PASSES.to_vec(),
            priors: default_priors(),
            criterion: Criterion::BestF1,
        }
    }
}

impl SweepConfig {
    /// The sweep for `model`: the smoothing amounts `passes`, the default priors plus
    /// the model's own training ratio (so the untuned model is one of the points), and
    /// the best TPR under `fpr_max` when a cap is given, else the best F1.
    pub fn for_model(model: &ColourModel, passes: Vec<u32>, fpr_max: Option<f64>) -> Self {
        let mut priors = default_priors();
        priors.push(model.prior_foreground());
        Self {
            passes,
            priors,
            criterion: match fpr_max {
                Some(cap) => Criterion::BestTprUnderFpr(cap),
                None => Criterion::BestF1,
            },
        }
    }
}

/// [`DEFAULT_PRIOR_STEPS`] priors evenly spaced in log-odds: the ROC curve moves most
/// where the odds change by a factor, not where p(fg) changes by a step.
pub fn default_priors() -> Vec<f64> {
    let steps = DEFAULT_PRIOR_STEPS;
    (0..steps)
        .map(|i| {
            let t = i as f64 / (steps - 1) as f64;
            let log_odds = DEFAULT_PRIOR_LOG_ODDS_SPAN * (2.0 * t - 1.0);
            1.0 / (1.0 + (-log_odds).exp())
        })
        .collect()
}

/// Errors of the sweep.
#[derive(Debug, Error)]
pub enum TuningError {
    /// Nothing to sweep over.
    #[error("the sweep needs at least one smoothing amount and one prior")]
    EmptySweep,
    /// A prior outside (0, 1).
    #[error("sweep prior must be strictly between 0 and 1, got {0}")]
    BadPrior(f64),
    /// The held-out split lacks foreground or background pixels.
    #[error(
        "the held-out split has {foreground} foreground and {background} background pixels; it needs both"
    )]
    HeldOutLacksClass {
        /// Foreground pixels held out.
        foreground: u64,
        /// Background pixels held out.
        background: u64,
    },
    /// No point meets the FPR cap.
    #[error("no operating point has FPR <= {cap}; the lowest FPR in the sweep is {lowest:.5}")]
    FprCapUnreachable {
        /// The cap asked for.
        cap: f64,
        /// The best the sweep reached.
        lowest: f64,
    },
    /// Model and held-out counts disagree.
    #[error(transparent)]
    Model(#[from] ColourModelError),
}

/// One point of the sweep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepPoint {
    /// Smoothing passes.
    pub passes: u32,
    /// Foreground prior.
    pub prior_fg: f64,
    /// Counts on the held-out split.
    pub confusion: Confusion,
}

/// The whole sweep and the chosen point.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    /// Points in (passes, prior) order as configured.
    pub points: Vec<SweepPoint>,
    /// Index of the chosen operating point in `points`.
    pub chosen: usize,
    /// The criterion that chose it.
    pub criterion: Criterion,
}

impl Sweep {
    /// The chosen operating point.
    pub fn chosen_point(&self) -> &SweepPoint {
        // `chosen` is set by `sweep` to an index of a non-empty `points`
        &self.points[self.chosen]
    }

    /// The sweep as CSV: a header, then one line per point.
    pub fn to_csv(&self) -> String {
        let mut s = String::from("passes,prior_fg,tp,fp,fn,tn,tpr,fpr,precision,f1,iou,chosen\n");
        for (i, p) in self.points.iter().enumerate() {
            let c = &p.confusion;
            s.push_str(&format!(
                "{},{:.6},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{}\n",
                p.passes,
                p.prior_fg,
                c.true_positives,
                c.false_positives,
                c.false_negatives,
                c.true_negatives,
                c.tpr(),
                c.fpr(),
                c.precision(),
                c.f1(),
                c.iou(),
                u8::from(i == self.chosen)
            ));
        }
        s
    }
}

/// Confusion of `table` on held-out truth histograms (same bins as the table).
pub fn confusion_of_table(
    table: &DecisionTable,
    truth_fg: &ColourHistogram,
    truth_bg: &ColourHistogram,
) -> Confusion {
    let mut c = Confusion::default();
    for ((&fg_here, &n_fg), &n_bg) in table
        .cells()
        .iter()
        .zip(truth_fg.counts())
        .zip(truth_bg.counts())
    {
        if fg_here != 0 {
            c.true_positives += n_fg;
            c.false_positives += n_bg;
        } else {
            c.false_negatives += n_fg;
            c.true_negatives += n_bg;
        }
    }
    c
}

/// Confusion of the decision of `likelihoods` at `prior_fg`, without building a table.
fn confusion_of(
    likelihoods: &Likelihoods,
    prior_fg: f64,
    truth_fg: &ColourHistogram,
    truth_bg: &ColourHistogram,
) -> Confusion {
    let mut c = Confusion::default();
    for (i, (&n_fg, &n_bg)) in truth_fg.counts().iter().zip(truth_bg.counts()).enumerate() {
        if n_fg == 0 && n_bg == 0 {
            continue;
        }
        if likelihoods.is_foreground(i, prior_fg) {
            c.true_positives += n_fg;
            c.false_positives += n_bg;
        } else {
            c.false_negatives += n_fg;
            c.true_negatives += n_bg;
        }
    }
    c
}

/// Sweeps `config` for a model trained on one split, scored on `held_out` (a model
/// whose histograms hold the held-out pixels' true classes; its settings are unused).
pub fn sweep(
    trained: &ColourModel,
    held_out: &ColourModel,
    config: &SweepConfig,
) -> Result<Sweep, TuningError> {
    if config.passes.is_empty() || config.priors.is_empty() {
        return Err(TuningError::EmptySweep);
    }
    if let Some(&bad) = config
        .priors
        .iter()
        .find(|p| !(p.is_finite() && **p > 0.0 && **p < 1.0))
    {
        return Err(TuningError::BadPrior(bad));
    }
    if trained.bins() != held_out.bins() {
        return Err(ColourModelError::BinsDiffer {
            left: trained.bins(),
            right: held_out.bins(),
        }
        .into());
    }
    let (truth_fg, truth_bg) = (held_out.foreground(), held_out.background());
    let (n_fg, n_bg) = (truth_fg.total(), truth_bg.total());
    if n_fg == 0 || n_bg == 0 {
        return Err(TuningError::HeldOutLacksClass {
            foreground: n_fg,
            background: n_bg,
        });
    }
    let mut points = Vec::with_capacity(config.passes.len() * config.priors.len());
    for &passes in &config.passes {
        let likelihoods = trained.likelihoods_at(passes);
        for &prior_fg in &config.priors {
            points.push(SweepPoint {
                passes,
                prior_fg,
                confusion: confusion_of(&likelihoods, prior_fg, truth_fg, truth_bg),
            });
        }
    }
    let chosen = choose(&points, config.criterion)?;
    Ok(Sweep {
        points,
        chosen,
        criterion: config.criterion,
    })
}

fn choose(points: &[SweepPoint], criterion: Criterion) -> Result<usize, TuningError> {
    let best_by = |key: &dyn Fn(&SweepPoint) -> (f64, f64)| {
        points
            .iter()
            .enumerate()
            .max_by(|(_, a), (_, b)| {
                key(a)
                    .partial_cmp(&key(b))
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
            .map(|(i, _)| i)
    };
    let chosen = match criterion {
        Criterion::BestF1 => best_by(&|p| (p.confusion.f1(), -p.confusion.fpr())),
        Criterion::BestTprUnderFpr(cap) => {
            let lowest = points
                .iter()
                .map(|p| p.confusion.fpr())
                .fold(f64::INFINITY, f64::min);
            if lowest > cap {
                return Err(TuningError::FprCapUnreachable { cap, lowest });
            }
            best_by(&|p| {
                if p.confusion.fpr() <= cap {
                    (p.confusion.tpr(), -p.confusion.fpr())
                } else {
                    (f64::NEG_INFINITY, 0.0)
                }
            })
        }
    };
    chosen.ok_or(TuningError::EmptySweep)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::colour_model::Prior;

    #[test]
    fn confusion_ratios() {
        let c = Confusion {
            true_positives: 8,
            false_positives: 2,
            false_negatives: 2,
            true_negatives: 88,
        };
        assert_eq!(c.total(), 100);
        assert!((c.tpr() - 0.8).abs() < 1e-12);
        assert!((c.fpr() - 2.0 / 90.0).abs() < 1e-12);
        assert!((c.precision() - 0.8).abs() < 1e-12);
        assert!((c.f1() - 0.8).abs() < 1e-12);
        assert!((c.iou() - 8.0 / 12.0).abs() < 1e-12);
        assert_eq!(Confusion::default().f1(), 0.0);
        let p = Confusion::from_pairs([(true, true), (true, false), (false, true), (false, false)]);
        assert_eq!(
            (
                p.true_positives,
                p.false_positives,
                p.false_negatives,
                p.true_negatives
            ),
            (1, 1, 1, 1)
        );
    }

    /// Foreground reds around one colour, background blues, with overlap through a
    /// purple that both classes show; the held-out split has colours the training
    /// split never saw, next to the trained ones, so smoothing is what fills them.
    fn split() -> (ColourModel, ColourModel) {
        let mut train = ColourModel::new(32).unwrap();
        let mut held = ColourModel::new(32).unwrap();
        for i in 0..40u8 {
            let fg_shade = 180 + (i % 4) * 16;
            train.add_pixel(fg_shade, 60, 60, true);
            train.add_pixel(40, 60, fg_shade, false);
            held.add_pixel(fg_shade + 8, 68, 60, true);
            held.add_pixel(40, 68, fg_shade + 8, false);
        }
        for _ in 0..10 {
            train.add_pixel(140, 60, 140, true);
            train.add_pixel(140, 60, 140, false);
            held.add_pixel(140, 60, 140, false);
        }
        (train, held)
    }

    #[test]
    fn smoothing_wins_on_unseen_neighbouring_colours() {
        let (train, held) = split();
        let s = sweep(&train, &held, &SweepConfig::default()).unwrap();
        let at = |passes: u32| {
            s.points
                .iter()
                .filter(|p| p.passes == passes)
                .map(|p| p.confusion.f1())
                .fold(0.0, f64::max)
        };
        // without smoothing every unseen cell is an alpha-only tie: all background, or
        // (prior > 0.5) all foreground, unseen background colours included, F1 ≈ 0.62
        assert!(at(0) < 0.7, "f1 at 0 passes {}", at(0));
        assert!(at(2) > 0.9, "f1 at 2 passes {}", at(2));
        let c = s.chosen_point();
        assert!(c.passes > 0);
        assert_eq!(
            s.points.len(),
            DEFAULT_SWEEP_PASSES.len() * DEFAULT_PRIOR_STEPS
        );
        // the sweep's counts equal those of the real table at the chosen point
        let mut tuned = train.clone();
        tuned.set_smoothing_passes(c.passes);
        tuned.set_prior(Prior::Foreground(c.prior_fg)).unwrap();
        let direct = confusion_of_table(
            &tuned.decision_table(),
            held.foreground(),
            held.background(),
        );
        assert_eq!(direct, c.confusion);
    }

    #[test]
    fn fpr_cap_is_respected_or_refused() {
        let (train, held) = split();
        let cfg = SweepConfig {
            criterion: Criterion::BestTprUnderFpr(0.0),
            ..SweepConfig::default()
        };
        let s = sweep(&train, &held, &cfg).unwrap();
        assert_eq!(s.chosen_point().confusion.fpr(), 0.0);
        assert!(s.chosen_point().confusion.tpr() > 0.5);
        // a cap nobody meets: with every prior near 1 everything is foreground
        let greedy = SweepConfig {
            priors: vec![0.9999],
            passes: vec![8],
            criterion: Criterion::BestTprUnderFpr(0.01),
        };
        let err = sweep(&train, &held, &greedy).unwrap_err();
        assert!(
            matches!(err, TuningError::FprCapUnreachable { .. }),
            "{err}"
        );
    }

    #[test]
    fn bad_sweeps_are_refused() {
        let (train, held) = split();
        let empty = ColourModel::new(32).unwrap();
        assert!(matches!(
            sweep(&train, &empty, &SweepConfig::default()),
            Err(TuningError::HeldOutLacksClass { .. })
        ));
        let bad = SweepConfig {
            priors: vec![1.0],
            ..SweepConfig::default()
        };
        assert!(matches!(
            sweep(&train, &held, &bad),
            Err(TuningError::BadPrior(_))
        ));
        let other_bins = ColourModel::new(16).unwrap();
        assert!(sweep(&train, &other_bins, &SweepConfig::default()).is_err());
    }

    #[test]
    fn csv_has_a_line_per_point_and_marks_the_choice() {
        let (train, held) = split();
        let s = sweep(&train, &held, &SweepConfig::default()).unwrap();
        let csv = s.to_csv();
        assert_eq!(csv.lines().count(), s.points.len() + 1);
        assert_eq!(csv.lines().filter(|l| l.ends_with(",1")).count(), 1);
        assert!(csv.starts_with("passes,prior_fg,"));
    }

    #[test]
    fn default_priors_are_symmetric_and_inside_the_unit_interval() {
        let p = default_priors();
        assert_eq!(p.len(), DEFAULT_PRIOR_STEPS);
        assert!((p[DEFAULT_PRIOR_STEPS / 2] - 0.5).abs() < 1e-12);
        assert!(p.iter().all(|&x| x > 0.0 && x < 1.0));
        assert!((p[0] + p[DEFAULT_PRIOR_STEPS - 1] - 1.0).abs() < 1e-12);
    }
}
