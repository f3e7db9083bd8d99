//! The solids an object is measured against: a ball, a box with a square footprint
//! turned about the vertical, and an upright cylinder, each resting on the table. What
//! a solid covers along a pixel's ray, and the search for the solid of each kind that
//! best explains both eyes' silhouettes.
//!
//! Why solids at all (docs/ARCHITECTURE.md, "Shapes in 3-D"): two eyes 12 cm apart see
//! a uniform silhouette's depth only at its outline, so the visual hull of two views is
//! a long wedge along the line of sight (a 6 cm ball's reaches some 40 cm towards the
//! eyes); the table cuts its far end, nothing cuts its near end. A solid resting on the
//! table whose outline in both eyes matches the silhouettes pins that down: its outline
//! fixes its width, its bottom edge where it stands, its top edge its height.

use crate::units::TablePoint;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

/// The kinds of solid an object is measured against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolidKind {
    /// A sphere; `width` is its diameter (and `height` the same).
    Ball,
    /// A box with a square footprint of edge `width`, `height` tall, turned by `yaw`.
    /// Its footprint is taken square: the silhouettes cannot tell a box's depth along
    /// the line of sight from its height.
    Box,
    /// An upright cylinder of diameter `width`, `height` tall.
    Cylinder,
}

impl SolidKind {
    /// Every kind, in the order the fit tries them.
    pub const ALL: [SolidKind; 3] = [SolidKind::Ball, SolidKind::Box, SolidKind::Cylinder];
}

/// A solid resting on the table plane `z = table_z`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Solid {
    pub kind: SolidKind,
    /// The centre of its footprint, table frame, metres.
    pub x: f64,
    pub y: f64,
    /// Diameter or footprint edge, metres.
    pub width: f64,
    /// Height above the table, metres (a ball's is its diameter).
    pub height: f64,
    /// A box's turn about the vertical from the table axes, radians in [0, π/2).
    pub yaw: f64,
    /// Height of the table plane it rests on, metres.
    pub table_z: f64,
}

impl Solid {
    /// The solid's own height (a ball is as tall as it is wide).
    fn true_height(&self) -> f64 {
        match self.kind {
            SolidKind::Ball => self.width,
            SolidKind::Box | SolidKind::Cylinder => self.height,
        }
    }

    /// Its centre, table frame.
    pub fn centre(&self) -> TablePoint {
        TablePoint::new(self.x, self.y, self.table_z + self.true_height() / 2.0)
    }

    /// The table-frame axis-aligned extent [x, y, z], metres.
    pub fn extent(&self) -> [f64; 3] {
        let h = self.true_height();
        match self.kind {
            SolidKind::Ball | SolidKind::Cylinder => [self.width, self.width, h],
            SolidKind::Box => {
                let across = self.width * (self.yaw.cos().abs() + self.yaw.sin().abs());
                [across, across, h]
            }
        }
    }

    /// Its volume, cubic metres.
    pub fn volume(&self) -> f64 {
        let (w, h) = (self.width, self.true_height());
        match self.kind {
            SolidKind::Ball => PI * w * w * w / 6.0,
            SolidKind::Box => w * w * h,
            SolidKind::Cylinder => PI * w * w * h / 4.0,
        }
    }

    /// Its size in the sense of the size words: the largest of its own dimensions
    /// (diameter, edge, height), whatever way it is turned.
    pub fn size(&self) -> f64 {
        self.width.max(self.true_height())
    }

    /// A point relative to the footprint centre, in the solid's own (unturned) axes.
    fn local(&self, p: &Point3<f64>) -> Vector3<f64> {
        let (dx, dy) = (p.x - self.x, p.y - self.y);
        let (c, s) = (self.yaw.cos(), self.yaw.sin());
        Vector3::new(c * dx + s * dy, -s * dx + c * dy, p.z - self.table_z)
    }

    /// A direction in the solid's own axes.
    fn local_dir(&self, d: &Vector3<f64>) -> Vector3<f64> {
        let (c, s) = (self.yaw.cos(), self.yaw.sin());
        Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z)
    }

    /// Whether a table-frame point lies inside the solid.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let l = self.local(p);
        let r = self.width / 2.0;
        match self.kind {
            SolidKind::Ball => (l - Vector3::new(0.0, 0.0, r)).norm_squared() <= r * r,
            SolidKind::Box => l.x.abs() <= r && l.y.abs() <= r && l.z >= 0.0 && l.z <= self.height,
            SolidKind::Cylinder => {
                l.x * l.x + l.y * l.y <= r * r && l.z >= 0.0 && l.z <= self.height
            }
        }
    }

    /// Whether the ray from `origin` along `dir` (table frame) meets the solid in front
    /// of the origin: the solid's silhouette at that pixel.
    pub fn hit_by(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> bool {
        let (o, d) = (self.local(origin), self.local_dir(dir));
        let r = self.width / 2.0;
        match self.kind {
            SolidKind::Ball => {
                let oc = o - Vector3::new(0.0, 0.0, r);
                let b = oc.dot(&d);
                let c = oc.norm_squared() - r * r;
                let disc = b * b - c * d.norm_squared();
                // The far intersection must be in front of the eye.
                disc >= 0.0 && -b + disc.sqrt() >= 0.0
            }
            SolidKind::Box => {
                let mut span = (0.0_f64, f64::INFINITY);
                let bounds = [(-r, r), (-r, r), (0.0, self.height)];
                for (axis, (lo, hi)) in bounds.into_iter().enumerate() {
                    if !narrow_to_slab(&mut span, o[axis], d[axis], lo, hi) {
                        return false;
                    }
                }
                span.0 <= span.1
            }
            SolidKind::Cylinder => {
                let mut span = (0.0_f64, f64::INFINITY);
                if !narrow_to_slab(&mut span, o.z, d.z, 0.0, self.height) {
                    return false;
                }
                let a = d.x * d.x + d.y * d.y;
                let b = o.x * d.x + o.y * d.y;
                let c = o.x * o.x + o.y * o.y - r * r;
                if a <= f64::EPSILON {
                    return c <= 0.0 && span.0 <= span.1;
                }
                let disc = b * b - a * c;
                if disc < 0.0 {
                    return false;
                }
                let root = disc.sqrt();
                let (t0, t1) = ((-b - root) / a, (-b + root) / a);
                span.0.max(t0) <= span.1.min(t1)
            }
        }
    }

    /// The solid's parameters as the fit varies them.
    fn parameters(&self) -> Vec<f64> {
        match self.kind {
            SolidKind::Ball => vec![self.x, self.y, self.width],
            SolidKind::Cylinder => vec![self.x, self.y, self.width, self.height],
            SolidKind::Box => vec![self.x, self.y, self.width, self.height, self.yaw],
        }
    }

    /// The same kind of solid with other parameters, kept physical (sizes from
    /// 5 mm, the yaw folded into [0, π/2): a square footprint repeats every quarter turn).
    fn with_parameters(&self, p: &[f64]) -> Solid {
        let mut s = *self;
        s.x = p[0];
        s.y = p[1];
        s.width = p[2].max(MIN_SIZE_M);
        s.height = match self.kind {
            SolidKind::Ball => s.width,
            _ => p[3].max(MIN_SIZE_M),
        };
        if self.kind == SolidKind::Box {
            s.yaw = p[4].rem_euclid(FRAC_PI_2);
        }
        s
    }
}

/// Narrows the ray interval `span` to where coordinate `o + t·d` lies in `[lo, hi]`;
/// false when it is empty.
fn narrow_to_slab(span: &mut (f64, f64), o: f64, d: f64, lo: f64, hi: f64) -> bool {
    if d.abs() <= f64::EPSILON {
        return o >= lo && o <= hi;
    }
    let (mut t0, mut t1) = ((lo - o) / d, (hi - o) / d);
    if t0 > t1 {
        std::mem::swap(&mut t0, &mut t1);
    }
    span.0 = span.0.max(t0);
    span.1 = span.1.min(t1);
    span.0 <= span.1
}

/// No solid is measured smaller than this, metres.
const MIN_SIZE_M: f64 = 0.005;

/// One sampled pixel of a silhouette: the ray through it and whether the silhouette
/// covers it.
#[derive(Clone, Copy, Debug)]
pub struct SampledRay {
    pub origin: Point3<f64>,
    pub dir: Vector3<f64>,
    pub inside: bool,
}

/// How well a solid explains the sampled rays: the intersection over union of its
/// silhouette and the observed one, over the samples.
pub fn agreement(solid: &Solid, rays: &[SampledRay]) -> f64 {
    let (mut both, mut either) = (0usize, 0usize);
    for ray in rays {
        let predicted = solid.hit_by(&ray.origin, &ray.dir);
        both += usize::from(predicted && ray.inside);
        either += usize::from(predicted || ray.inside);
    }
    if either == 0 {
        0.0
    } else {
        both as f64 / either as f64
    }
}

/// The best solid a search found and how well it agrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fitted {
    pub solid: Solid,
    /// Intersection over union of its silhouettes with the observed ones, 0..1.
    pub agreement: f64,
}

/// First steps of the search per parameter (x, y, width, height, yaw).
const FIRST_STEPS: [f64; 5] = [0.008, 0.008, 0.008, 0.008, 0.35];
/// The search stops when every step is below this fraction of its first one.
const FINEST_STEP_FRACTION: f64 = 1.0 / 24.0;
/// At most this many agreement evaluations per search.
const MAX_EVALUATIONS: usize = 160;

/// Searches the parameters of `start`'s kind for the solid whose silhouettes agree best
/// with `rays` (a compass search: each parameter stepped both ways, steps halved when
/// no step helps). `coarse` scales the first steps (1 from scratch, less to refine a
/// previous fit).
pub fn fit(start: Solid, rays: &[SampledRay], coarse: f64) -> Fitted {
    let mut best = start.parameters();
    let mut best_score = agreement(&start, rays);
    let mut steps: Vec<f64> = FIRST_STEPS[..best.len()]
        .iter()
        .map(|s| s * coarse)
        .collect();
    let finest: Vec<f64> = FIRST_STEPS[..best.len()]
        .iter()
        .map(|s| s * FINEST_STEP_FRACTION)
        .collect();
    let mut evaluations = 1;
    while evaluations < MAX_EVALUATIONS && steps.iter().zip(&finest).any(|(s, f)| s > f) {
        let mut improved = false;
        for k in 0..best.len() {
            for sign in [1.0, -1.0] {
                let mut trial = best.clone();
                trial[k] += sign * steps[k];
                let score = agreement(&start.with_parameters(&trial), rays);
                evaluations += 1;
                if score > best_score {
                    best = start.with_parameters(&trial).parameters();
                    best_score = score;
                    improved = true;
                    break;
                }
            }
        }
        if !improved {
            steps.iter_mut().for_each(|s| *s /= 2.0);
        }
    }
    Fitted {
        solid: start.with_parameters(&best),
        agreement: best_score,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(kind: SolidKind) -> Solid {
        Solid {
            kind,
            x: 0.1,
            y: 0.05,
            width: 0.06,
            height: 0.04,
            yaw: 0.3,
            table_z: 0.0,
        }
    }

    #[test]
    fn extents_and_volumes_follow_the_definitions() {
        let ball = solid(SolidKind::Ball);
        assert_eq!(ball.extent(), [0.06, 0.06, 0.06]);
        assert!((ball.volume() - 4.0 / 3.0 * PI * 0.03_f64.powi(3)).abs() < 1e-12);
        let cylinder = solid(SolidKind::Cylinder);
        assert_eq!(cylinder.extent(), [0.06, 0.06, 0.04]);
        let cube = Solid {
            yaw: 0.0,
            ..solid(SolidKind::Box)
        };
        assert_eq!(cube.extent(), [0.06, 0.06, 0.04]);
        assert!((cube.volume() - 0.06 * 0.06 * 0.04).abs() < 1e-12);
        let turned = Solid {
            yaw: PI / 4.0,
            ..cube
        };
        assert!((turned.extent()[0] - 0.06 * 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(turned.size(), 0.06);
    }

    #[test]
    fn rays_hit_what_points_say_is_inside() {
        // A ray hits a convex solid exactly when some point along it is inside:
        // checked against dense points along rays from above-front.
        let origin = Point3::new(0.0, -0.35, 0.7);
        for kind in SolidKind::ALL {
            let s = solid(kind);
            for i in 0..40 {
                for j in 0..40 {
                    let target = Point3::new(0.05 + i as f64 * 0.0025, j as f64 * 0.0025, 0.0);
                    let dir = (target - origin).normalize();
                    let along = (0..4000)
                        .map(|k| origin + dir * (k as f64 * 0.0003))
                        .any(|p| s.contains(&p));
                    let hit = s.hit_by(&origin, &dir);
                    // Points 0.3 mm apart may step over a grazing hit: only misses by
                    // the point test that the ray test calls hits are allowed.
                    assert!(!along || hit, "{kind:?} ray to {target:?}");
                }
            }
        }
    }
}
