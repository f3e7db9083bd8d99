//! Left–right pairing of two free-running eyes by capture time.
//!
//! Two webcams at the same nominal rate deliver frames anywhere from 0 to half a
//! frame period apart, and a small rate difference makes that offset drift through
//! every phase. A fixed tolerance below half the period therefore loses most pairs in
//! some starts; here every frame is paired with the nearest frame of the other eye,
//! and only a frame with no partner within the tolerance is dropped.
//!
//! The tolerance defaults to half the frame period plus [`PAIR_MARGIN`]; the period is
//! the one the eyes actually deliver at (the spacing of their capture stamps), which is
//! what a driver negotiated, not what was asked of it.
//!
//! An eye whose stream has ended ([`Pairer::end`]) has no next frame: what waited on
//! that frame settles at once, and the other eye's frames that could only have paired
//! with it are dropped. Lossless runs depend on this, since a held frame keeps its
//! credit and would otherwise hold the run open after both streams are over.

use crate::frame::{CameraId, SessionTime};
use crate::pipeline::flow::eye_index;
use crate::units::Seconds;
use std::collections::VecDeque;

/// Allowance above half a frame period for capture-stamp jitter.
pub const PAIR_MARGIN: Seconds = Seconds(0.005);

/// The period assumed until an eye has delivered two frames: 15 fps, the rig's rate.
pub const ASSUMED_FRAME_PERIOD: Seconds = Seconds(1.0 / 15.0);

/// The next frame of an eye comes no sooner than this share of its period after the
/// last one: the spacing real drivers keep despite jitter.
const EARLIEST_NEXT_FRAME: f64 = 0.75;

/// Frames held per eye while the other eye is late; older ones are dropped.
const HELD_PER_EYE: usize = 4;

/// How far apart two frames may be and still be a pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PairTolerance {
    /// Half the delivered frame period plus [`PAIR_MARGIN`].
    Derived,
    /// A fixed figure (`pipeline.pair_tolerance_ms`).
    Fixed(Seconds),
}

impl PairTolerance {
    /// `pipeline.pair_tolerance_ms`: 0 means derived from the frame period.
    pub fn from_millis(millis: f64) -> Self {
        if millis > 0.0 {
            PairTolerance::Fixed(Seconds(millis / 1_000.0))
        } else {
            PairTolerance::Derived
        }
    }

    /// The tolerance for eyes delivering one frame every `period`.
    pub fn for_period(self, period: Seconds) -> Seconds {
        match self {
            PairTolerance::Derived => Seconds(period.0 / 2.0 + PAIR_MARGIN.0),
            PairTolerance::Fixed(fixed) => fixed,
        }
    }
}

/// An eye's frame period in a whole recording: the median spacing of its capture
/// stamps (a dropped frame's double spacing does not move a median); `None` with
/// fewer than two distinct stamps.
pub fn recorded_period(times: &[SessionTime]) -> Option<Seconds> {
    let mut sorted: Vec<f64> = times.iter().map(|t| t.0).collect();
    sorted.sort_by(f64::total_cmp);
    let mut spacings: Vec<f64> = sorted
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|s| *s > 0.0)
        .collect();
    spacings.sort_by(f64::total_cmp);
    spacings.get(spacings.len() / 2).map(|s| Seconds(*s))
}

/// The tolerance for pairing two recorded eyes: as `tolerance` says for the slower
/// eye's recorded period ([`ASSUMED_FRAME_PERIOD`] when neither has one).
pub fn recorded_tolerance(
    tolerance: PairTolerance,
    left: &[SessionTime],
    right: &[SessionTime],
) -> Seconds {
    let period = [recorded_period(left), recorded_period(right)]
        .into_iter()
        .flatten()
        .map(|p| p.0)
        .reduce(f64::max)
        .map_or(ASSUMED_FRAME_PERIOD, Seconds);
    tolerance.for_period(period)
}

/// A left and a right item taken as one stereo moment.
#[derive(Debug, PartialEq)]
pub struct Pair<T> {
    /// The left eye's item.
    pub left: T,
    /// The right eye's item.
    pub right: T,
    /// Right capture time minus left capture time.
    pub skew: Seconds,
}

/// What one new frame settled.
#[derive(Debug, PartialEq)]
pub struct Settled<T> {
    /// Pairs now certain, oldest first.
    pub pairs: Vec<Pair<T>>,
    /// Frames given up: no partner within the tolerance, or held too long.
    pub dropped: usize,
}

struct Held<T> {
    t: SessionTime,
    item: T,
}

/// Each eye's own timeline: its held frames and the stamps that give its period.
struct EyeLine<T> {
    held: VecDeque<Held<T>>,
    last_seen: Option<SessionTime>,
    period: Option<Seconds>,
    /// The period the device negotiated, the estimate until frames give one.
    negotiated: Option<Seconds>,
    /// The eye's stream is over: no frame comes after the held ones.
    ended: bool,
}

impl<T> EyeLine<T> {
    fn new() -> Self {
        Self {
            held: VecDeque::new(),
            last_seen: None,
            period: None,
            negotiated: None,
            ended: false,
        }
    }

    /// Records a stamp; the period follows the spacing, smoothed against jitter.
    fn note(&mut self, t: SessionTime) {
        if let Some(last) = self.last_seen {
            let spacing = t.0 - last.0;
            if spacing > 0.0 {
                self.period = Some(Seconds(match self.period {
                    // A dropped driver frame doubles one spacing: it must not pull the
                    // period up for long, so the estimate follows the shorter spacings.
                    Some(p) if spacing > 1.5 * p.0 => p.0,
                    Some(p) => 0.9 * p.0 + 0.1 * spacing,
                    None => spacing,
                }));
            }
        }
        self.last_seen = Some(t);
    }

    /// The earliest capture time this eye's next, not yet delivered frame can have;
    /// none once the stream is over.
    fn earliest_next(&self, period: Seconds) -> Option<f64> {
        if self.ended {
            return None;
        }
        self.last_seen.map(|t| t.0 + EARLIEST_NEXT_FRAME * period.0)
    }
}

/// Pairs two eyes' streams, each in capture order, by nearest capture time.
pub struct Pairer<T> {
    tolerance: PairTolerance,
    eyes: [EyeLine<T>; 2],
    awaiting: Option<usize>,
}

impl<T> Pairer<T> {
    /// A pairer with nothing held.
    pub fn new(tolerance: PairTolerance) -> Self {
        Self {
            tolerance,
            eyes: [EyeLine::new(), EyeLine::new()],
            awaiting: None,
        }
    }

    /// The frames held of the eye whose next frame must come before they can settle
    /// (its head may pair with the other eye's head, or its next frame may be nearer).
    /// A source that delivers a frame only once the last is done (the lossless runs'
    /// credits) must be let go on by these, or both eyes wait on each other.
    pub fn awaited_mut(&mut self) -> impl Iterator<Item = &mut T> {
        let held = self.awaiting.map(|eye| &mut self.eyes[eye].held);
        held.into_iter()
            .flat_map(|h| h.iter_mut())
            .map(|h| &mut h.item)
    }

    /// The frame period the eyes deliver at: the faster eye's, since its frames are
    /// the closest together any partner can be chosen from.
    pub fn frame_period(&self) -> Seconds {
        self.eyes
            .iter()
            .filter_map(|e| e.period.or(e.negotiated))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap_or(ASSUMED_FRAME_PERIOD)
    }

    /// The frame interval `eye`'s device negotiated: the period assumed for it until
    /// its frames' spacing gives one (instead of [`ASSUMED_FRAME_PERIOD`]).
    pub fn set_negotiated_period(&mut self, eye: CameraId, interval: Option<Seconds>) {
        self.eyes[eye_index(eye)].negotiated = interval.filter(|i| i.0 > 0.0 && i.0.is_finite());
    }

    /// The tolerance in force now.
    pub fn tolerance(&self) -> Seconds {
        self.tolerance.for_period(self.frame_period())
    }

    /// Tells the pairer that `eye`'s stream is over, and returns what that settles: held
    /// frames that waited on the eye's next frame pair or drop now. Once both eyes
    /// have ended nothing is held.
    pub fn end(&mut self, eye: CameraId) -> Settled<T> {
        let mut settled = Settled {
            pairs: Vec::new(),
            dropped: 0,
        };
        self.eyes[eye_index(eye)].ended = true;
        self.settle(&mut settled);
        settled
    }

    /// Whether [`Pairer::end`] was told that `eye`'s stream is over.
    pub fn has_ended(&self, eye: CameraId) -> bool {
        self.eyes[eye_index(eye)].ended
    }

    /// Frames held, both eyes, waiting for a partner or for a rival to settle them.
    pub fn held(&self) -> usize {
        self.eyes.iter().map(|e| e.held.len()).sum()
    }

    /// Takes `eye`'s next frame, captured at `t`, and returns what that settles. A frame
    /// stamped no later than the eye's previous one is out of order and dropped. A
    /// frame that arrives after its eye was said to end (a live run's last frame still
    /// on its way) is taken as the eye's last.
    pub fn push(&mut self, eye: CameraId, t: SessionTime, item: T) -> Settled<T> {
        let mut settled = Settled {
            pairs: Vec::new(),
            dropped: 0,
        };
        let line = &mut self.eyes[eye_index(eye)];
        if line.last_seen.is_some_and(|last| t.0 <= last.0) || !t.0.is_finite() {
            settled.dropped = 1;
            return settled;
        }
        line.note(t);
        line.held.push_back(Held { t, item });
        if line.held.len() > HELD_PER_EYE {
            line.held.pop_front();
            settled.dropped += 1;
        }
        self.settle(&mut settled);
        settled
    }

    /// Pairs or drops head frames while the held frames decide it.
    fn settle(&mut self, settled: &mut Settled<T>) {
        let period = self.frame_period();
        let tolerance = self.tolerance.for_period(period).0;
        self.awaiting = None;
        loop {
            let heads = (self.eyes[0].held.front(), self.eyes[1].held.front());
            let (earlier, later) = match heads {
                (Some(l), Some(r)) if l.t.0 <= r.t.0 => (0, 1),
                (Some(_), Some(_)) => (1, 0),
                (Some(_), None) => {
                    if self.give_up_lonely_head(0, 1, period, tolerance) {
                        settled.dropped += 1;
                        continue;
                    }
                    return;
                }
                (None, Some(_)) => {
                    if self.give_up_lonely_head(1, 0, period, tolerance) {
                        settled.dropped += 1;
                        continue;
                    }
                    return;
                }
                (None, None) => return,
            };
            // The later head is the earlier head's nearest remaining partner: the other
            // eye's earlier frames are settled, its later ones are further away. Whether
            // the earlier head is the later head's nearest depends on the earlier eye's
            // next frame.
            let (Some(a), Some(b)) = (
                self.eyes[earlier].held.front(),
                self.eyes[later].held.front(),
            ) else {
                return;
            };
            let (ta, tb) = (a.t.0, b.t.0);
            let gap = tb - ta;
            let rival = match self.eyes[earlier].held.get(1) {
                Some(next) => Some(next.t.0),
                None => match self.eyes[earlier].earliest_next(period) {
                    // The next frame could still come nearer: wait for it.
                    Some(soonest) if soonest - tb < gap => {
                        self.awaiting = Some(earlier);
                        return;
                    }
                    _ => None,
                },
            };
            if rival.is_some_and(|next| (next - tb).abs() < gap) || gap > tolerance {
                self.eyes[earlier].held.pop_front();
                settled.dropped += 1;
                continue;
            }
            let (Some(a), Some(b)) = (
                self.eyes[earlier].held.pop_front(),
                self.eyes[later].held.pop_front(),
            ) else {
                return;
            };
            let (left, right) = if earlier == 0 { (a, b) } else { (b, a) };
            settled.pairs.push(Pair {
                skew: Seconds(right.t.0 - left.t.0),
                left: left.item,
                right: right.item,
            });
        }
    }

    /// Whether the head of `eye`, with nothing of `other` held, can no longer be paired:
    /// `other`'s stream is over, or its next frame cannot come within the tolerance.
    fn give_up_lonely_head(
        &mut self,
        eye: usize,
        other: usize,
        period: Seconds,
        tolerance: f64,
    ) -> bool {
        let Some(head) = self.eyes[eye].held.front() else {
            return false;
        };
        let other = &self.eyes[other];
        let hopeless = match other.earliest_next(period) {
            Some(soonest) => soonest - head.t.0 > tolerance,
            None => other.ended,
        };
        if hopeless {
            self.eyes[eye].held.pop_front();
        }
        hopeless
    }
}

/// Skews kept for the percentiles (the most recent pairs).
const SKEW_WINDOW: usize = 512;

/// The pairing's figures: pairs made and frames dropped so far, the tolerance and
/// frame period in force, and the recent pairs' skews.
#[derive(Clone, Debug, Default)]
pub struct PairingFigures {
    pairs: u64,
    dropped: u64,
    tolerance: Option<Seconds>,
    frame_period: Option<Seconds>,
    recent_skews: VecDeque<f64>,
}

/// A copy of [`PairingFigures`] for the API; absent figures mean no pair yet.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct PairingSnapshot {
    /// Stereo pairs made.
    pub pairs: u64,
    /// Frames dropped for want of a partner within the tolerance.
    pub dropped: u64,
    /// The pair tolerance in force, milliseconds.
    pub tolerance_ms: Option<f64>,
    /// The frame period the eyes deliver at, milliseconds.
    pub frame_period_ms: Option<f64>,
    /// Median |right − left| capture time over the recent pairs, milliseconds.
    pub skew_p50_ms: Option<f64>,
    /// 99th percentile of the same, milliseconds.
    pub skew_p99_ms: Option<f64>,
}

impl PairingFigures {
    /// Takes what one frame settled, with the pairer's tolerance and period after it.
    pub fn note<T>(&mut self, settled: &Settled<T>, pairer: &Pairer<T>) {
        self.pairs += settled.pairs.len() as u64;
        self.dropped += settled.dropped as u64;
        self.tolerance = Some(pairer.tolerance());
        self.frame_period = Some(pairer.frame_period());
        for pair in &settled.pairs {
            if self.recent_skews.len() == SKEW_WINDOW {
                self.recent_skews.pop_front();
            }
            self.recent_skews.push_back(pair.skew.0.abs());
        }
    }

    /// The figures now.
    pub fn snapshot(&self) -> PairingSnapshot {
        let mut skews: Vec<f64> = self.recent_skews.iter().copied().collect();
        skews.sort_by(f64::total_cmp);
        let percentile = |q: f64| {
            let last = skews.len().checked_sub(1)?;
            let at = ((last as f64) * q).round() as usize;
            skews.get(at.min(last)).map(|s| s * 1_000.0)
        };
        PairingSnapshot {
            pairs: self.pairs,
            dropped: self.dropped,
            tolerance_ms: self.tolerance.map(|t| t.0 * 1_000.0),
            frame_period_ms: self.frame_period.map(|p| p.0 * 1_000.0),
            skew_p50_ms: percentile(0.5),
            skew_p99_ms: percentile(0.99),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stamps of `count` frames of an eye at `fps`, the first at `offset`.
    fn stamps(fps: f64, offset: f64, count: usize) -> Vec<f64> {
        (0..count).map(|k| offset + k as f64 / fps).collect()
    }

    /// Feeds both eyes in arrival order (capture order across eyes) and collects the
    /// pairs as (left stamp, right stamp), and the frames dropped.
    fn run(tolerance: PairTolerance, left: &[f64], right: &[f64]) -> (Vec<(f64, f64)>, usize) {
        let mut arrivals: Vec<(CameraId, f64)> = left
            .iter()
            .map(|&t| (CameraId::Left, t))
            .chain(right.iter().map(|&t| (CameraId::Right, t)))
            .collect();
        arrivals.sort_by(|a, b| a.1.total_cmp(&b.1));
        let mut pairer = Pairer::new(tolerance);
        let (mut pairs, mut dropped) = (Vec::new(), 0);
        for (eye, t) in arrivals {
            let settled = pairer.push(eye, SessionTime(t), t);
            dropped += settled.dropped;
            for pair in settled.pairs {
                assert!((pair.skew.0 - (pair.right - pair.left)).abs() < 1e-12);
                pairs.push((pair.left, pair.right));
            }
        }
        (pairs, dropped)
    }

    fn assert_each_frame_once(pairs: &[(f64, f64)]) {
        for window in pairs.windows(2) {
            assert!(window[1].0 > window[0].0, "left paired twice: {window:?}");
            assert!(window[1].1 > window[0].1, "right paired twice: {window:?}");
        }
    }

    #[test]
    fn eyes_in_phase_pair_every_frame_with_its_twin() {
        let frames = stamps(15.0, 0.0, 150);
        let (pairs, dropped) = run(PairTolerance::Derived, &frames, &frames);
        // The last frames wait for a successor that never comes.
        assert!(pairs.len() >= 149, "{} pairs", pairs.len());
        assert_eq!(dropped, 0);
        for (l, r) in &pairs {
            assert_eq!(l, r);
        }
    }

    #[test]
    fn a_right_eye_17_ms_late_loses_no_pair() {
        let left = stamps(15.0, 0.0, 150);
        let right = stamps(15.0, 0.017, 150);
        let (pairs, dropped) = run(PairTolerance::Derived, &left, &right);
        assert!(pairs.len() >= 149, "{} pairs", pairs.len());
        assert_eq!(dropped, 0);
        for (k, (l, r)) in pairs.iter().enumerate() {
            assert_eq!(*l, left[k]);
            assert_eq!(*r, right[k]);
        }
        // The old fixed 20 ms would have dropped none here either, but 30 ms late would
        // lose them all with it and none with the derived tolerance.
        let right = stamps(15.0, 0.030, 150);
        let (fixed, _) = run(PairTolerance::Fixed(Seconds(0.020)), &left, &right);
        let (derived, _) = run(PairTolerance::Derived, &left, &right);
        assert!(fixed.is_empty());
        assert!(derived.len() >= 149);
    }

    #[test]
    fn eyes_at_15_and_14_9_fps_over_ten_minutes_leave_no_gap() {
        let minutes = 10.0 * 60.0;
        let left = stamps(15.0, 0.0, (minutes * 15.0) as usize);
        let right = stamps(14.9, 0.0, (minutes * 14.9) as usize);
        let (pairs, dropped) = run(PairTolerance::Derived, &left, &right);
        assert_each_frame_once(&pairs);
        let tolerance = 1.0 / 30.0 + PAIR_MARGIN.0;
        let slower_period = 1.0 / 14.9;
        for (l, r) in &pairs {
            assert!((r - l).abs() <= tolerance, "pair {l} {r}");
        }
        for window in pairs.windows(2) {
            let gap = window[1].1 - window[0].1;
            assert!(
                gap <= slower_period + 1e-9,
                "gap {gap} after {:?}",
                window[0]
            );
        }
        // Every right frame is paired, and only the left eye's surplus is dropped.
        assert!(
            pairs.len() + 1 >= right.len(),
            "{} of {}",
            pairs.len(),
            right.len()
        );
        assert!(dropped <= left.len() - right.len() + 1, "dropped {dropped}");
    }

    #[test]
    fn a_stalled_eye_drops_the_other_eye_s_frames_instead_of_holding_them() {
        let left = stamps(15.0, 0.0, 60);
        let mut right = stamps(15.0, 0.0, 10);
        right.extend(stamps(15.0, 2.0, 20));
        let (pairs, dropped) = run(PairTolerance::Derived, &left, &right);
        assert_each_frame_once(&pairs);
        assert_eq!(pairs.len(), 30);
        assert!(pairs.iter().all(|(l, r)| (l - r).abs() < 1e-9));
        // Of the left frames without a partner only the last few are still held.
        assert_eq!(dropped, 60 - 30 - HELD_PER_EYE);
    }

    #[test]
    fn out_of_order_and_non_finite_stamps_are_dropped() {
        let mut pairer = Pairer::new(PairTolerance::Derived);
        assert_eq!(pairer.push(CameraId::Left, SessionTime(1.0), ()).dropped, 0);
        assert_eq!(pairer.push(CameraId::Left, SessionTime(1.0), ()).dropped, 1);
        assert_eq!(pairer.push(CameraId::Left, SessionTime(0.5), ()).dropped, 1);
        let nan = pairer.push(CameraId::Right, SessionTime(f64::NAN), ());
        assert_eq!(nan.dropped, 1);
    }

    #[test]
    fn a_pairer_waiting_on_an_eye_names_its_held_frames() {
        let mut pairer = Pairer::new(PairTolerance::Derived);
        // Left at 0, right 40 ms later: the left eye's next frame (not before 50 ms)
        // may be nearer the right frame than left 0 is, so left's next is awaited.
        pairer.push(CameraId::Left, SessionTime(0.0), 0.0);
        let settled = pairer.push(CameraId::Right, SessionTime(0.040), 0.040);
        assert!(settled.pairs.is_empty());
        assert_eq!(pairer.awaited_mut().map(|t| *t).collect::<Vec<_>>(), [0.0]);
        // Left's next at 66.7 ms is 26.7 ms from the right frame, nearer than 40 ms:
        // left 0 is dropped, and now the right eye's next (from 90 ms) may be nearer.
        let settled = pairer.push(CameraId::Left, SessionTime(1.0 / 15.0), 1.0 / 15.0);
        assert_eq!(settled.dropped, 1);
        assert!(settled.pairs.is_empty());
        assert_eq!(
            pairer.awaited_mut().map(|t| *t).collect::<Vec<_>>(),
            [0.040]
        );
        // Right's next at 106.7 ms is 40 ms away: right 40 ms and left 66.7 ms pair.
        let settled = pairer.push(CameraId::Right, SessionTime(0.040 + 1.0 / 15.0), 0.1067);
        assert_eq!(settled.pairs.len(), 1);
        assert_eq!(settled.pairs[0].right, 0.040);
    }

    /// Plays two eyes as a lossless run does: an eye delivers its next frame only with
    /// its one credit back, and a frame holds its credit until it is paired, dropped or
    /// awaited (the stereo stage lets those go). With `tell_ends`, an eye whose stream
    /// is over says so. Returns the pairs as (left, right) stamps, the frames dropped,
    /// and whether the run came to rest with every credit back.
    fn lossless(left: &[f64], right: &[f64], tell_ends: bool) -> (Vec<(f64, f64)>, usize, bool) {
        use crate::pipeline::flow::{CreditToken, Credits, Tagged};
        use std::time::{Duration, Instant};
        let streams = [left, right];
        let credits = [Credits::new(1), Credits::new(1)];
        let mut next = [0usize; 2];
        let mut pairer: Pairer<Tagged<f64>> = Pairer::new(PairTolerance::Derived);
        let (mut pairs, mut dropped) = (Vec::new(), 0);
        loop {
            // The eye with the earlier next stamp delivers first, if it has its credit.
            let mut order = [0usize, 1];
            order.sort_by(|&a, &b| {
                let at = |e: usize| streams[e].get(next[e]).copied().unwrap_or(f64::INFINITY);
                at(a).total_cmp(&at(b))
            });
            let mut progressed = false;
            for eye in order {
                let camera = [CameraId::Left, CameraId::Right][eye];
                if pairer.has_ended(camera) || !credits[eye].acquire(Duration::ZERO) {
                    continue;
                }
                let settled = match streams[eye].get(next[eye]) {
                    Some(&t) => {
                        next[eye] += 1;
                        let token = CreditToken::new(std::sync::Arc::clone(&credits[eye]));
                        let frame = Tagged::new(t, Instant::now(), Some(token));
                        pairer.push(camera, SessionTime(t), frame)
                    }
                    None if tell_ends => {
                        credits[eye].release();
                        pairer.end(camera)
                    }
                    None => {
                        credits[eye].release();
                        continue;
                    }
                };
                progressed = true;
                dropped += settled.dropped;
                pairs.extend(
                    settled
                        .pairs
                        .into_iter()
                        .map(|p| (p.left.value, p.right.value)),
                );
                for held in pairer.awaited_mut() {
                    held.release_credits();
                }
                break;
            }
            if !progressed {
                break;
            }
        }
        let at_rest = credits.iter().all(|c| c.all_returned());
        (pairs, dropped, at_rest)
    }

    #[test]
    fn a_lossless_run_whose_slower_eye_ends_first_stalls_unless_told() {
        // The left eye's last frame comes 20 ms after the right's last: within the
        // tolerance of where the right eye's next frame could be, so it waits for it.
        let left = stamps(15.0, 0.0, 30);
        let mut right = stamps(15.0, 0.0, 29);
        right[28] = left[28] - 0.020;
        let (_, _, at_rest) = lossless(&left, &right, false);
        assert!(
            !at_rest,
            "the gap this guards against is gone: update the test"
        );
        let (pairs, dropped, at_rest) = lossless(&left, &right, true);
        assert!(at_rest, "a credit is still out");
        assert_each_frame_once(&pairs);
        assert_eq!(pairs.len(), 29, "{pairs:?}");
        assert_eq!(dropped, 1);
        assert_eq!(pairs[28], (left[28], right[28]));
    }

    #[test]
    fn lossless_eyes_at_15_and_14_9_fps_come_to_rest_and_pair_every_slower_frame() {
        for seconds in [7.5, 9.0, 12.0, 20.0, 30.0] {
            let left = stamps(15.0, 0.0, (seconds * 15.0) as usize);
            let right = stamps(14.9, 0.0, (seconds * 14.9) as usize);
            let (pairs, dropped, at_rest) = lossless(&left, &right, true);
            assert!(at_rest, "{seconds} s: a credit is still out");
            assert_each_frame_once(&pairs);
            // Every frame of both eyes is settled: paired or dropped.
            assert_eq!(
                2 * pairs.len() + dropped,
                left.len() + right.len(),
                "{seconds} s"
            );
            assert!(
                pairs.len() + 1 >= right.len(),
                "{seconds} s: {} pairs",
                pairs.len()
            );
        }
    }

    #[test]
    fn an_ended_eye_settles_what_waited_on_its_next_frame() {
        let mut pairer = Pairer::new(PairTolerance::Derived);
        pairer.push(CameraId::Left, SessionTime(0.0), 0.0);
        let settled = pairer.push(CameraId::Right, SessionTime(0.030), 0.030);
        assert!(settled.pairs.is_empty());
        assert_eq!(pairer.awaited_mut().count(), 1);
        // Left's next frame could have been nearer; with none coming, 0 and 30 ms pair.
        let settled = pairer.end(CameraId::Left);
        assert_eq!(settled.pairs.len(), 1);
        assert_eq!(
            (settled.pairs[0].left, settled.pairs[0].right),
            (0.0, 0.030)
        );
        assert_eq!(pairer.held(), 0);
        // The right eye's later frames have no partner left: dropped, not held.
        let settled = pairer.push(CameraId::Right, SessionTime(0.107), 0.107);
        assert_eq!((settled.pairs.len(), settled.dropped), (0, 1));
        assert_eq!(pairer.held(), 0);
    }

    #[test]
    fn a_frame_waiting_for_an_eye_that_ends_is_dropped() {
        let mut pairer = Pairer::new(PairTolerance::Derived);
        for (eye, t) in [
            (CameraId::Left, 0.0),
            (CameraId::Right, 0.0),
            (CameraId::Left, 0.0667),
        ] {
            pairer.push(eye, SessionTime(t), t);
        }
        // Left 66.7 ms waits: the right eye's next could come within the tolerance.
        assert_eq!(pairer.held(), 1);
        assert_eq!(pairer.end(CameraId::Right).dropped, 1);
        assert_eq!(pairer.held(), 0);
    }

    #[test]
    fn the_figures_count_pairs_and_drops_and_give_skew_percentiles() {
        let mut pairer = Pairer::new(PairTolerance::Derived);
        let mut figures = PairingFigures::default();
        assert_eq!(figures.snapshot().skew_p50_ms, None);
        for k in 0..100 {
            let t = k as f64 / 15.0;
            let settled = pairer.push(CameraId::Left, SessionTime(t), ());
            figures.note(&settled, &pairer);
            let settled = pairer.push(CameraId::Right, SessionTime(t + 0.017), ());
            figures.note(&settled, &pairer);
        }
        let snapshot = figures.snapshot();
        assert_eq!(snapshot.dropped, 0);
        assert!(snapshot.pairs >= 99, "{snapshot:?}");
        let p50 = snapshot.skew_p50_ms.expect("a median");
        assert!((p50 - 17.0).abs() < 1e-6, "{snapshot:?}");
        let period = snapshot.frame_period_ms.expect("a period");
        assert!((period - 1_000.0 / 15.0).abs() < 1e-6, "{snapshot:?}");
        let tolerance = snapshot.tolerance_ms.expect("a tolerance");
        assert!(
            (tolerance - (period / 2.0 + 5.0)).abs() < 1e-6,
            "{snapshot:?}"
        );
    }

    #[test]
    fn the_negotiated_interval_is_the_period_until_frames_give_one() {
        let mut pairer: Pairer<()> = Pairer::new(PairTolerance::Derived);
        assert_eq!(pairer.frame_period(), ASSUMED_FRAME_PERIOD);
        pairer.set_negotiated_period(CameraId::Left, Some(Seconds(0.2)));
        pairer.set_negotiated_period(CameraId::Right, Some(Seconds(0.2)));
        assert_eq!(pairer.frame_period(), Seconds(0.2));
        assert!((pairer.tolerance().0 - 0.105).abs() < 1e-12);
        pairer.push(CameraId::Left, SessionTime(0.0), ());
        pairer.push(CameraId::Left, SessionTime(0.1), ());
        assert!((pairer.frame_period().0 - 0.1).abs() < 1e-12);
    }

    #[test]
    fn the_override_wins_and_zero_means_derived() {
        assert_eq!(PairTolerance::from_millis(0.0), PairTolerance::Derived);
        let period = Seconds(1.0 / 15.0);
        assert_eq!(
            PairTolerance::from_millis(12.0).for_period(period),
            Seconds(0.012)
        );
        let derived = PairTolerance::Derived.for_period(period).0;
        assert!((derived - (1.0 / 30.0 + 0.005)).abs() < 1e-12);
    }

    #[test]
    fn a_recordings_period_is_its_median_spacing_and_the_tolerance_the_slower_eyes() {
        let stamps = |ts: &[f64]| ts.iter().map(|&t| SessionTime(t)).collect::<Vec<_>>();
        // 15 fps with a frame lost (one double spacing) and a repeated stamp.
        let left = stamps(&[
            0.0,
            1.0 / 15.0,
            3.0 / 15.0,
            3.0 / 15.0,
            4.0 / 15.0,
            5.0 / 15.0,
        ]);
        let right = stamps(&[0.01, 0.11, 0.21, 0.31]);
        let period = recorded_period(&left).unwrap();
        assert!((period.0 - 1.0 / 15.0).abs() < 1e-9, "{period:?}");
        assert!(recorded_period(&stamps(&[0.5])).is_none());
        let derived = recorded_tolerance(PairTolerance::Derived, &left, &right);
        assert!(
            (derived.0 - (0.05 + PAIR_MARGIN.0)).abs() < 1e-9,
            "{derived:?}"
        );
        let fixed = recorded_tolerance(PairTolerance::Fixed(Seconds(0.02)), &left, &right);
        assert_eq!(fixed, Seconds(0.02));
        let none = recorded_tolerance(PairTolerance::Derived, &[], &[]);
        assert_eq!(
            none,
            PairTolerance::Derived.for_period(ASSUMED_FRAME_PERIOD)
        );
    }
}
