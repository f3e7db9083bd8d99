//! The ray-casting renderer of the synthetic world: one eye's view of a
//! [`SceneState`] through the rig's pinhole model, with a per-pixel class mask as
//! ground truth.
//!
//! How a frame is made (and why it is fast enough, DESIGN: a stereo pair well under
//! 66 ms on one core):
//! * Per eye, once per head pose: every pixel's viewing ray ([`Rig::pixel_ray`]), where it
//!   meets the table, and the cloth's lit colour there (texture and lighting gradient are
//!   static; a scripted head, `[[head]]`, casts them again each frame it turns).
//! * Per frame: each solid (balls, boxes, cylinders, the hand's capsules) is culled to
//!   the screen rectangle its bounding box projects to, and only those pixels cast a
//!   ray at it; a depth buffer keeps the nearest hit (a hand above an object hides it).
//!   Soft shadows are cast on the table within each solid's projected shadow rectangle.
//!   A last pass shades the winners, applies the camera's colour gains and sensor noise.
//! * Shadows are tested in the light's coordinates (2-D across the light), the last
//!   pass adds fixed-point integers (no float rounding calls), the noise stream is
//!   SplitMix64, and the unshadowed table's sRGB levels are computed once per eye:
//!   docs/BENCHMARKS.md has the profile that chose these.
//! * All buffers live in the renderer and are reused: nothing is allocated per pixel.

use super::SyntheticConfig;
use super::hand::{Capsule, hand_capsules};
use super::scenario::{Cloth, Conditions, Scenario, SceneObject, SceneState, SolidShape};
use crate::frame::{CameraId, Frame, FrameError, SessionTime};
use crate::geometry::Rig;
use crate::head::{HeadMount, HeadPose};
use crate::units::{PixelPoint, Rgb8, TablePoint};
use nalgebra::{Point3, Vector3};

/// Class-mask value of table (background) pixels.
pub const CLASS_TABLE: u8 = 0;
/// Class-mask value of hand (and forearm) pixels.
pub const CLASS_HAND: u8 = 1;
/// Class-mask value of object 0; object `i` is `CLASS_FIRST_OBJECT + i`.
pub const CLASS_FIRST_OBJECT: u8 = 2;
/// Class-mask value of the human's portrait (`[human]`): above every object's class.
pub const CLASS_HUMAN: u8 = 250;

/// The class-mask value of object `index` (scenarios hold at most
/// [`super::scenario::MAX_OBJECTS`], so it fits a byte).
pub fn object_class(index: usize) -> u8 {
    CLASS_FIRST_OBJECT.saturating_add(u8::try_from(index).unwrap_or(u8::MAX))
}

/// The navy table cloth, sRGB (the seed changed to navy so hands stand out).
pub const CLOTH_COLOUR: Rgb8 = Rgb8::new(0x22, 0x2e, 0x58);
/// Sub-frames a blurred frame averages over its exposure.
pub const BLUR_SUBFRAMES: usize = 3;
/// Skin, sRGB.
pub const SKIN_COLOUR: Rgb8 = Rgb8::new(0xdc, 0xa8, 0x8a);
/// What a ray that misses the table sees (a custom rig looking above the horizon), sRGB.
pub const WALL_COLOUR: Rgb8 = Rgb8::new(0x55, 0x52, 0x4e);

/// Size of the cloth's large blotches, metres.
const CLOTH_BLOTCH_M: f64 = 0.035;
/// Size of the cloth's weave grain, metres (about a pixel at the table's distance).
const CLOTH_GRAIN_M: f64 = 0.0035;
/// How much the blotches and the grain change the cloth's brightness (fractions).
const CLOTH_BLOTCH_DEPTH: f64 = 0.22;
const CLOTH_GRAIN_DEPTH: f64 = 0.16;
/// Size of the skin's mottling, metres.
const SKIN_MOTTLE_M: f64 = 0.012;
/// How much it changes the skin's brightness.
const SKIN_MOTTLE_DEPTH: f64 = 0.10;
/// Where the lamp's pool of light is centred on the table (x, y), metres.
const LIGHT_POOL_CENTRE: [f64; 2] = [-0.05, 0.05];
/// Distance from that centre at which the light has fallen to [`LIGHT_POOL_EDGE`], metres.
const LIGHT_POOL_RADIUS_M: f64 = 0.55;
/// Relative brightness at that distance.
const LIGHT_POOL_EDGE: f64 = 0.65;
/// How dark a full shadow is (share of the direct light removed).
const SHADOW_DARKNESS: f32 = 0.75;
/// Width of the penumbra at the occluder, as a share of its radius…
const PENUMBRA_AT_OCCLUDER: f64 = 0.25;
/// …plus this much per metre between the occluder and the shadowed point.
const PENUMBRA_SPREAD: f64 = 0.12;
/// Specular highlight strengths and sharpness per kind of surface.
const SPECULAR_BALL: f32 = 0.35;
const SPECULAR_MATTE: f32 = 0.10;
const SPECULAR_SKIN: f32 = 0.06;
const SHININESS: i32 = 40;
/// Ignore hits closer than this to the eye, metres (self-intersection guard).
const MIN_HIT_DISTANCE_M: f64 = 1e-6;
/// Entries of the linear → sRGB table (a power of two: indices are masked, so the
/// lookup needs no bounds check).
const GAMMA_LUT_SIZE: usize = 4096;
/// Standard deviation of the triangular sum of two uniform bytes, used to scale
/// it to the configured noise.
const TRIANGULAR_BYTE_SUM_SIGMA: f32 = 104.2;
/// Fractional bits of the fixed-point sRGB levels and noise the last pass adds up:
/// integer arithmetic there instead of float rounding (a library call on the
/// baseline x86-64 target) three times a pixel.
const FIXED_BITS: u32 = 8;
/// Entries of the noise table: every sum of two bytes (0..=510), padded to a power of two.
const NOISE_LUT_SIZE: usize = 512;
/// Owner value of pixels where only the table (or nothing) is hit.
const NO_OWNER: u16 = u16::MAX;
/// Owner value of pixels where the human's portrait is the nearest hit.
const PORTRAIT_OWNER: u16 = u16::MAX - 1;
/// Owner value of pixels where a calibration board held in the scene is the nearest hit.
const BOARD_OWNER: u16 = u16::MAX - 2;
/// A printed board's dark and light squares, sRGB levels (those of `render_board`).
const BOARD_DARK: u8 = 20;
const BOARD_LIGHT: u8 = 235;
/// The photograph carries its own light: it is drawn at this share of its levels
/// (with the camera's gains and noise), as a face lit from the room would be.
const PORTRAIT_EXPOSURE: f32 = 0.9;

/// A pixel rectangle, half-open, clipped to the image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct PixelRect {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

/// The solids the renderer intersects (and the ground truth measures against).
#[derive(Clone, Copy, Debug)]
pub(crate) enum Solid {
    Sphere {
        centre: Point3<f64>,
        radius: f64,
    },
    Capsule(Capsule),
    Cuboid {
        min: Point3<f64>,
        max: Point3<f64>,
    },
    Cylinder {
        centre: Point3<f64>,
        radius: f64,
        z0: f64,
        z1: f64,
    },
}

/// The solid of `object` with its centre at `centre`, and its highlight strength.
pub(crate) fn object_solid(object: &SceneObject, centre: Point3<f64>) -> (Solid, f32) {
    let half = object.radius().0;
    match object.shape {
        SolidShape::Ball => (
            Solid::Sphere {
                centre,
                radius: half,
            },
            SPECULAR_BALL,
        ),
        SolidShape::Box => (
            Solid::Cuboid {
                min: centre - Vector3::repeat(half),
                max: centre + Vector3::repeat(half),
            },
            SPECULAR_MATTE,
        ),
        SolidShape::Cylinder => (
            Solid::Cylinder {
                centre,
                radius: half,
                z0: centre.z - half,
                z1: centre.z + half,
            },
            SPECULAR_MATTE,
        ),
    }
}

impl Solid {
    /// Distance from `p` to the solid's surface, metres; 0 inside it.
    pub(crate) fn distance(&self, p: &Point3<f64>) -> f64 {
        match *self {
            Solid::Sphere { centre, radius } => ((p - centre).norm() - radius).max(0.0),
            Solid::Capsule(c) => {
                let ab = c.b - c.a;
                let h = if ab.norm_squared() > 0.0 {
                    ((p - c.a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                ((p - (c.a + ab * h)).norm() - c.radius).max(0.0)
            }
            Solid::Cuboid { min, max } => {
                let outside = Vector3::from_fn(|i, _| (min[i] - p[i]).max(p[i] - max[i]).max(0.0));
                outside.norm()
            }
            Solid::Cylinder {
                centre,
                radius,
                z0,
                z1,
            } => {
                let radial = ((p.x - centre.x).hypot(p.y - centre.y) - radius).max(0.0);
                let vertical = (z0 - p.z).max(p.z - z1).max(0.0);
                radial.hypot(vertical)
            }
        }
    }

    fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        match *self {
            Solid::Sphere { centre, radius } => {
                let r = Vector3::repeat(radius);
                (centre - r, centre + r)
            }
            Solid::Capsule(c) => {
                let r = Vector3::repeat(c.radius);
                (c.a.inf(&c.b) - r, c.a.sup(&c.b) + r)
            }
            Solid::Cuboid { min, max } => (min, max),
            Solid::Cylinder {
                centre,
                radius,
                z0,
                z1,
            } => (
                Point3::new(centre.x - radius, centre.y - radius, z0),
                Point3::new(centre.x + radius, centre.y + radius, z1),
            ),
        }
    }

    /// Distance along the unit ray to the first hit in front of its origin.
    /// Distance along the unit ray from `origin` to the first hit, if any.
    pub(crate) fn intersect(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        match *self {
            Solid::Sphere { centre, radius } => ray_sphere(origin, dir, &centre, radius),
            Solid::Capsule(c) => ray_capsule(origin, dir, &c),
            Solid::Cuboid { min, max } => ray_box(origin, dir, &min, &max),
            Solid::Cylinder {
                centre,
                radius,
                z0,
                z1,
            } => ray_cylinder(origin, dir, &centre, radius, z0, z1),
        }
    }

    /// Outward unit normal at a surface point.
    fn normal(&self, p: &Point3<f64>) -> Vector3<f64> {
        let n = match *self {
            Solid::Sphere { centre, .. } => p - centre,
            Solid::Capsule(c) => {
                let ab = c.b - c.a;
                let h =
                    ((p - c.a).dot(&ab) / ab.norm_squared().max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
                p - (c.a + ab * h)
            }
            Solid::Cuboid { min, max } => {
                let centre = nalgebra::center(&min, &max);
                let half = (max - min) / 2.0;
                let q = (p - centre).component_div(&half);
                let axis = q.iamax();
                let mut n = Vector3::zeros();
                n[axis] = q[axis].signum();
                n
            }
            Solid::Cylinder { centre, z0, z1, .. } => {
                const CAP_TOLERANCE_M: f64 = 1e-6;
                if (p.z - z1).abs() < CAP_TOLERANCE_M {
                    Vector3::z()
                } else if (p.z - z0).abs() < CAP_TOLERANCE_M {
                    -Vector3::z()
                } else {
                    Vector3::new(p.x - centre.x, p.y - centre.y, 0.0)
                }
            }
        };
        n.try_normalize(1e-12).unwrap_or_else(Vector3::z)
    }

    /// The radius of the solid's cross-section (how far its shadow reaches beyond its axis).
    fn thickness(&self) -> f64 {
        match *self {
            Solid::Sphere { radius, .. } | Solid::Cylinder { radius, .. } => radius,
            Solid::Capsule(c) => c.radius,
            Solid::Cuboid { min, max } => (max.x - min.x).max(max.y - min.y) / 2.0,
        }
    }

    /// The sphere that stands for the solid when it casts a soft shadow.
    fn shadow_proxy(&self) -> Option<(Point3<f64>, f64)> {
        match *self {
            Solid::Sphere { centre, radius } => Some((centre, radius)),
            Solid::Capsule(_) => None,
            Solid::Cuboid { min, max } => {
                Some((nalgebra::center(&min, &max), (max.x - min.x) / 2.0))
            }
            Solid::Cylinder { centre, radius, .. } => Some((centre, radius)),
        }
    }

    /// The solid as its shadow sees it, in the light's coordinates.
    fn caster(&self, frame: &LightFrame) -> Caster {
        match (self, self.shadow_proxy()) {
            (_, Some((centre, radius))) => Caster::Sphere {
                centre: frame.coords(&centre),
                radius,
            },
            (Solid::Capsule(c), None) => Caster::Capsule {
                a: frame.coords(&c.a),
                b: frame.coords(&c.b),
                radius: c.radius,
            },
            _ => Caster::Nothing,
        }
    }
}

/// Coordinates with the light as third axis: a point's first two are its position
/// across the light, the third how far along it. A shadow test is then 2-D (how far
/// across the light from the occluder's axis) plus one subtraction, instead of
/// projecting 3-D vectors onto the plane across the light for every pixel.
#[derive(Clone, Copy, Debug)]
struct LightFrame {
    across: [Vector3<f64>; 2],
    light: Vector3<f64>,
}

impl LightFrame {
    /// `light`: unit, towards the lamp.
    fn new(light: Vector3<f64>) -> Self {
        let helper = if light.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let first = light.cross(&helper).normalize();
        Self {
            across: [first, light.cross(&first)],
            light,
        }
    }

    fn coords(&self, p: &Point3<f64>) -> [f64; 3] {
        [
            p.coords.dot(&self.across[0]),
            p.coords.dot(&self.across[1]),
            p.coords.dot(&self.light),
        ]
    }
}

/// What casts a soft shadow, in [`LightFrame`] coordinates.
#[derive(Clone, Copy, Debug)]
enum Caster {
    /// A sphere, or the sphere standing for a box or a cylinder.
    Sphere {
        centre: [f64; 3],
        radius: f64,
    },
    Capsule {
        a: [f64; 3],
        b: [f64; 3],
        radius: f64,
    },
    Nothing,
}

impl Caster {
    /// How much of the light reaches the point `p` (light coordinates) past this
    /// occluder, 0..1.
    fn light_passing(&self, p: [f64; 3]) -> f32 {
        let (across_sq, along, radius) = match *self {
            Caster::Sphere { centre, radius } => {
                let (du, dv) = (centre[0] - p[0], centre[1] - p[1]);
                (du * du + dv * dv, centre[2] - p[2], radius)
            }
            Caster::Capsule { a, b, radius } => {
                // The point of the axis nearest to p across the light.
                let (au, av) = (a[0] - p[0], a[1] - p[1]);
                let (abu, abv) = (b[0] - a[0], b[1] - a[1]);
                let h = (-(au * abu + av * abv) / (abu * abu + abv * abv).max(f64::MIN_POSITIVE))
                    .clamp(0.0, 1.0);
                let (cu, cv) = (au + abu * h, av + abv * h);
                (cu * cu + cv * cv, (a[2] - p[2]) + (b[2] - a[2]) * h, radius)
            }
            Caster::Nothing => return 1.0,
        };
        if along <= 0.0 {
            return 1.0;
        }
        let width = radius * PENUMBRA_AT_OCCLUDER + along * PENUMBRA_SPREAD;
        let edge = radius + width;
        // Beyond the penumbra's outer edge: fully lit, no square root needed.
        if across_sq >= edge * edge {
            return 1.0;
        }
        let lit = smoothstep(radius - width, edge, across_sq.sqrt()) as f32;
        1.0 - SHADOW_DARKNESS * (1.0 - lit)
    }
}

fn smoothstep(edge0: f64, edge1: f64, x: f64) -> f64 {
    let t = ((x - edge0) / (edge1 - edge0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn ray_sphere(o: &Point3<f64>, d: &Vector3<f64>, c: &Point3<f64>, r: f64) -> Option<f64> {
    let oc = o - c;
    let b = oc.dot(d);
    let h = b * b - (oc.norm_squared() - r * r);
    if h < 0.0 {
        return None;
    }
    let t = -b - h.sqrt();
    (t > MIN_HIT_DISTANCE_M).then_some(t)
}

fn ray_capsule(o: &Point3<f64>, d: &Vector3<f64>, c: &Capsule) -> Option<f64> {
    let ba = c.b - c.a;
    let oa = o - c.a;
    let baba = ba.norm_squared();
    let bard = ba.dot(d);
    let baoa = ba.dot(&oa);
    let qa = baba - bard * bard;
    let mut best: Option<f64> = None;
    if qa > 1e-12 {
        let qb = baba * d.dot(&oa) - baoa * bard;
        let qc = baba * oa.norm_squared() - baoa * baoa - c.radius * c.radius * baba;
        let h = qb * qb - qa * qc;
        if h >= 0.0 {
            let t = (-qb - h.sqrt()) / qa;
            let y = baoa + t * bard;
            if t > MIN_HIT_DISTANCE_M && y > 0.0 && y < baba {
                best = Some(t);
            }
        }
    }
    for end in [c.a, c.b] {
        if let Some(t) = ray_sphere(o, d, &end, c.radius) {
            best = Some(best.map_or(t, |b| b.min(t)));
        }
    }
    best
}

fn ray_box(o: &Point3<f64>, d: &Vector3<f64>, min: &Point3<f64>, max: &Point3<f64>) -> Option<f64> {
    let mut near = f64::NEG_INFINITY;
    let mut far = f64::INFINITY;
    for axis in 0..3 {
        let inv = 1.0 / d[axis];
        let (a, b) = ((min[axis] - o[axis]) * inv, (max[axis] - o[axis]) * inv);
        near = near.max(a.min(b));
        far = far.min(a.max(b));
    }
    (near <= far && near > MIN_HIT_DISTANCE_M).then_some(near)
}

fn ray_cylinder(
    o: &Point3<f64>,
    d: &Vector3<f64>,
    centre: &Point3<f64>,
    radius: f64,
    z0: f64,
    z1: f64,
) -> Option<f64> {
    let (ox, oy) = (o.x - centre.x, o.y - centre.y);
    let a = d.x * d.x + d.y * d.y;
    let mut best: Option<f64> = None;
    let mut keep = |t: f64| {
        if t > MIN_HIT_DISTANCE_M {
            best = Some(best.map_or(t, |b: f64| b.min(t)));
        }
    };
    if a > 1e-12 {
        let b = ox * d.x + oy * d.y;
        let c = ox * ox + oy * oy - radius * radius;
        let h = b * b - a * c;
        if h >= 0.0 {
            let t = (-b - h.sqrt()) / a;
            let z = o.z + t * d.z;
            if (z0..=z1).contains(&z) {
                keep(t);
            }
        }
    }
    if d.z.abs() > 1e-12 {
        for z in [z0, z1] {
            let t = (z - o.z) / d.z;
            let (px, py) = (ox + t * d.x, oy + t * d.y);
            if px * px + py * py <= radius * radius {
                keep(t);
            }
        }
    }
    best
}

/// One thing to draw.
#[derive(Clone, Copy, Debug)]
struct Primitive {
    solid: Solid,
    class: u8,
    /// Linear RGB.
    albedo: [f32; 3],
    specular: f32,
    rect: Option<PixelRect>,
    shadow_rect: Option<PixelRect>,
    /// Its shadow, in the light's coordinates.
    caster: Caster,
}

/// One eye's rendered frame and its ground-truth class mask.
#[derive(Clone, Debug)]
pub struct RenderedView {
    /// The image, as a camera would deliver it.
    pub frame: Frame,
    /// Per pixel, row-major: [`CLASS_TABLE`], [`CLASS_HAND`] or [`object_class`]`(i)`.
    pub classes: Vec<u8>,
}

impl RenderedView {
    /// A 255/0 mask of the pixels whose class satisfies `keep` (one byte a pixel).
    pub fn mask_where(&self, keep: impl Fn(u8) -> bool) -> Vec<u8> {
        self.classes
            .iter()
            .map(|&c| if keep(c) { u8::MAX } else { 0 })
            .collect()
    }

    /// 255 where the hand is.
    pub fn hand_mask(&self) -> Vec<u8> {
        self.mask_where(|c| c == CLASS_HAND)
    }

    /// 255 where any object is.
    pub fn objects_mask(&self) -> Vec<u8> {
        self.mask_where(|c| c >= CLASS_FIRST_OBJECT)
    }

    /// How many pixels have this class.
    pub fn count(&self, class: u8) -> usize {
        self.classes.iter().filter(|&&c| c == class).count()
    }
}

/// Converts sRGB bytes to linear light.
fn srgb_to_linear(c: Rgb8) -> [f32; 3] {
    let f = |v: u8| {
        let s = v as f32 / 255.0;
        if s <= 0.04045 {
            s / 12.92
        } else {
            ((s + 0.055) / 1.055).powf(2.4)
        }
    };
    [f(c.r), f(c.g), f(c.b)]
}

fn linear_to_srgb(l: f32) -> f32 {
    let s = if l <= 0.003_130_8 {
        l * 12.92
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    };
    s * 255.0
}

/// Smooth, seeded value noise in 0..1 over the table plane (or any two coordinates).
fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    let (fx, fy) = (x.floor(), y.floor());
    let (tx, ty) = (x - fx, y - fy);
    let (ix, iy) = (fx as i64, fy as i64);
    let lattice = |i: i64, j: i64| {
        // SplitMix64 finaliser over the lattice coordinates and the seed.
        let mut z = seed
            ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    };
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let top = lattice(ix, iy) * (1.0 - sx) + lattice(ix + 1, iy) * sx;
    let bottom = lattice(ix, iy + 1) * (1.0 - sx) + lattice(ix + 1, iy + 1) * sx;
    top * (1.0 - sy) + bottom * sy
}

/// Brightness of the lamp's pool of light at a table position, 0..1.
fn light_pool(x: f64, y: f64) -> f32 {
    // sqrt, not hypot: no overflow to guard against at table scale, and hypot is a
    // library call per surface pixel.
    let (dx, dy) = (x - LIGHT_POOL_CENTRE[0], y - LIGHT_POOL_CENTRE[1]);
    let r = (dx * dx + dy * dy).sqrt() / LIGHT_POOL_RADIUS_M;
    (1.0 - (1.0 - LIGHT_POOL_EDGE) * r * r).max(LIGHT_POOL_EDGE * 0.5) as f32
}

/// The sensor noise's random stream (SplitMix64): one 64-bit draw a pixel, a few
/// instructions each — a cryptographic generator spent more time than the shading.
struct NoiseStream(u64);

impl NoiseStream {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

fn mix_seed(seed: u64, salt: u64) -> u64 {
    let mut z = seed ^ salt.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 33)).wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    z ^ (z >> 33)
}

/// Salts that keep the random streams apart.
const SALT_CLOTH_BLOTCH: u64 = 1;
const SALT_CLOTH_GRAIN: u64 = 2;
const SALT_SKIN: u64 = 3;
const SALT_NOISE: u64 = 4;

/// Renders one eye's view of scenes. Holds the per-eye tables and the per-frame
/// buffers, so it is built once and asked for frame after frame.
pub struct EyeRenderer {
    /// The rig at the pose the per-pixel tables are for.
    rig: Rig,
    /// The head the eye sits on: scripted poses turn the rig about its neck.
    mount: HeadMount,
    /// The pose of scenes that script no head.
    default_pose: HeadPose,
    /// The pose the per-pixel tables are for.
    pose: HeadPose,
    camera: CameraId,
    width: usize,
    height: usize,
    eye: Point3<f64>,
    /// Unit viewing ray per pixel, table frame.
    rays: Vec<Vector3<f64>>,
    /// Distance to the table per pixel (infinite where the ray misses it).
    table_depth: Vec<f64>,
    /// The cloth's light per pixel, linear RGB: what the ambient and what the lamp give.
    table_ambient: Vec<[f32; 3]>,
    table_direct: Vec<[f32; 3]>,
    /// Per pixel, the cloth's texture and the lamp's share there (`None`: the wall),
    /// so that another cloth is laid without casting the rays again.
    table_shading: Vec<Option<(f32, f32)>>,
    /// The cloth the table buffers are for.
    cloth: Cloth,
    /// The configured gains of this camera (R, G, B).
    base_gains: [f64; 3],
    /// The configured sensor noise, 8-bit levels.
    base_noise_sigma: f64,
    /// The noise the noise table is for.
    noise_sigma: f64,
    /// Per pixel, the table point it sees in [`LightFrame`] coordinates (for the
    /// shadows cast on the table; meaningless where the ray misses the table).
    table_light: Vec<[f32; 3]>,
    /// Towards the lamp, unit, table frame.
    light: Vector3<f64>,
    light_frame: LightFrame,
    ambient: f32,
    /// Per channel, the camera's gain times the last index of `gamma_lut`.
    gain_steps: [f32; 3],
    shadows: bool,
    seed: u64,
    skin: [f32; 3],
    /// Linear light → sRGB level, fixed point ([`FIXED_BITS`]); an array, so that a
    /// masked index needs no bounds check.
    gamma_lut: Box<[u16; GAMMA_LUT_SIZE]>,
    /// Sum of two noise bytes → noise in sRGB levels, fixed point ([`FIXED_BITS`]).
    noise_lut: Box<[i32; NOISE_LUT_SIZE]>,
    /// Per pixel, the sRGB levels (fixed point) of the unshadowed table through this
    /// camera: most pixels of most frames are just that plus noise.
    table_lit: Vec<[u16; 3]>,
    depth: Vec<f64>,
    owner: Vec<u16>,
    shadow: Vec<f32>,
    primitives: Vec<Primitive>,
    capsules: Vec<Capsule>,
    /// The human's portrait in the scene being drawn (`[human]`).
    portrait: Option<super::portrait::Portrait>,
    /// Per pixel the board covers, the share of its footprint on dark squares (only
    /// pixels the board owns are meaningful).
    board_dark: Vec<f32>,
}

impl EyeRenderer {
    /// Prepares one eye's renderer for scenes seeded with `seed` (the cloth's texture
    /// and the sensor noise follow the seed).
    pub fn new(rig: &Rig, camera: CameraId, config: &SyntheticConfig, seed: u64) -> Self {
        let width = rig.intrinsics.width as usize;
        let height = rig.intrinsics.height as usize;
        let pixels = width * height;
        let light = Vector3::from(config.light_direction)
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::z);
        let gains = match camera {
            CameraId::Left => config.left_gain,
            CameraId::Right => config.right_gain,
        };
        let fixed_one = (1u32 << FIXED_BITS) as f32;
        let gamma_lut = Box::new(std::array::from_fn(|i| {
            let srgb = linear_to_srgb(i as f32 / (GAMMA_LUT_SIZE - 1) as f32);
            (srgb * fixed_one).round() as u16
        }));
        let lut_top = (GAMMA_LUT_SIZE - 1) as f32;
        let mut renderer = Self {
            rig: rig.clone(),
            mount: HeadMount::new(rig.clone(), None),
            default_pose: HeadPose::default(),
            pose: HeadPose::default(),
            camera,
            width,
            height,
            eye: rig.eye_position(camera).to_na(),
            rays: Vec::with_capacity(pixels),
            table_depth: Vec::with_capacity(pixels),
            table_ambient: Vec::with_capacity(pixels),
            table_direct: Vec::with_capacity(pixels),
            table_shading: Vec::with_capacity(pixels),
            cloth: Cloth::Navy,
            base_gains: gains,
            base_noise_sigma: config.noise_sigma,
            noise_sigma: config.noise_sigma,
            table_light: Vec::with_capacity(pixels),
            light,
            light_frame: LightFrame::new(light),
            ambient: config.ambient as f32,
            gain_steps: gains.map(|g| g as f32 * lut_top),
            shadows: config.shadows,
            seed,
            skin: srgb_to_linear(SKIN_COLOUR),
            gamma_lut,
            noise_lut: noise_table(config.noise_sigma),
            table_lit: Vec::with_capacity(pixels),
            depth: vec![f64::INFINITY; pixels],
            owner: vec![NO_OWNER; pixels],
            shadow: vec![1.0; pixels],
            primitives: Vec::new(),
            capsules: Vec::new(),
            portrait: None,
            board_dark: vec![0.0; pixels],
        };
        renderer.cast_table_rays();
        renderer
    }

    /// The rig at pan = tilt = 0 this renderer was made with.
    pub fn rest_rig(&self) -> &Rig {
        self.mount.rest()
    }

    /// Renders through a head on `mount` (its rest rig must be this renderer's),
    /// turned to `default_pose` unless a scene scripts the head (`[[head]]`).
    pub fn set_mount(&mut self, mount: HeadMount, default_pose: HeadPose) {
        self.mount = mount;
        self.default_pose = default_pose;
        // At pan = tilt = 0 every mount gives its rest rig: the tables may still hold.
        let rig = self.mount.rig_at(self.pose);
        if rig != self.rig {
            self.rig = rig;
            self.eye = self.rig.eye_position(self.camera).to_na();
            self.cast_table_rays();
        }
        self.aim(default_pose);
    }

    /// Turns the eye to `pose`: the per-pixel rays and the table they see are cast again.
    fn aim(&mut self, pose: HeadPose) {
        if pose == self.pose {
            return;
        }
        self.pose = pose;
        self.rig = self.mount.rig_at(pose);
        self.eye = self.rig.eye_position(self.camera).to_na();
        self.cast_table_rays();
    }

    /// Every pixel's viewing ray through the current rig, where it meets the table, and
    /// the cloth's lit colour there under the current cloth and gains.
    fn cast_table_rays(&mut self) {
        let (rig, camera, eye, seed) = (&self.rig, self.camera, self.eye, self.seed);
        let cloth = srgb_to_linear(self.cloth.colour());
        let wall = srgb_to_linear(WALL_COLOUR);
        let ambient = self.ambient;
        let lamp_on_table = self.light.z.max(0.0) as f32;
        self.rays.clear();
        self.table_depth.clear();
        self.table_shading.clear();
        self.table_light.clear();
        self.table_ambient.clear();
        self.table_direct.clear();
        for y in 0..self.height {
            for x in 0..self.width {
                let (_, dir) = rig.pixel_ray(camera, PixelPoint::new(x as f64, y as f64));
                self.rays.push(dir);
                if dir.z < -1e-9 {
                    let t = -eye.z / dir.z;
                    let hit = eye + dir * t;
                    let blotch = value_noise(
                        mix_seed(seed, SALT_CLOTH_BLOTCH),
                        hit.x / CLOTH_BLOTCH_M,
                        hit.y / CLOTH_BLOTCH_M,
                    );
                    let grain = value_noise(
                        mix_seed(seed, SALT_CLOTH_GRAIN),
                        hit.x / CLOTH_GRAIN_M,
                        hit.y / CLOTH_GRAIN_M,
                    );
                    let texture = (1.0
                        + CLOTH_BLOTCH_DEPTH * (blotch - 0.5) * 2.0
                        + CLOTH_GRAIN_DEPTH * (grain - 0.5) * 2.0)
                        as f32;
                    let pool = light_pool(hit.x, hit.y);
                    self.table_shading.push(Some((texture, pool)));
                    self.table_light
                        .push(self.light_frame.coords(&hit).map(|v| v as f32));
                    self.table_depth.push(t);
                    self.table_ambient
                        .push(cloth.map(|c| c * texture * ambient));
                    self.table_direct
                        .push(cloth.map(|c| c * texture * lamp_on_table * pool));
                } else {
                    self.table_depth.push(f64::INFINITY);
                    self.table_shading.push(None);
                    self.table_light.push([0.0; 3]);
                    self.table_ambient.push(wall);
                    self.table_direct.push([0.0; 3]);
                }
            }
        }
        self.light_table();
    }

    /// The unshadowed table's sRGB levels under the current gains.
    fn light_table(&mut self) {
        let (lut, steps) = (&self.gamma_lut, self.gain_steps);
        self.table_lit.clear();
        self.table_lit.extend(
            self.table_ambient
                .iter()
                .zip(&self.table_direct)
                .map(|(a, d)| {
                    srgb_levels(lut, steps, [0, 1, 2].map(|c| a[c] + d[c])).map(|v| v as u16)
                }),
        );
    }

    /// Which eye this renderer draws.
    pub fn camera(&self) -> CameraId {
        self.camera
    }

    /// Renders `state` (of `scenario`) as frame number `frame_index`, captured at `captured_at`.
    pub fn render(
        &mut self,
        scenario: &Scenario,
        state: &SceneState,
        frame_index: u64,
        captured_at: SessionTime,
    ) -> Result<RenderedView, FrameError> {
        let mut rgb = vec![0u8; self.width * self.height * 3];
        let mut classes = vec![CLASS_TABLE; self.width * self.height];
        self.render_into(scenario, state, frame_index, &mut rgb, &mut classes);
        let frame = Frame::new(
            self.camera,
            frame_index,
            captured_at,
            self.width as u32,
            self.height as u32,
            rgb,
        )?;
        Ok(RenderedView { frame, classes })
    }

    /// Renders into caller-owned buffers (`rgb`: width·height·3 bytes, `classes`:
    /// width·height); shorter buffers are filled as far as they go. The scenario's
    /// `[conditions]` set the cloth, the light at `state`'s time, the camera's tinge,
    /// the noise and the exposure (a blurred frame averages sub-frames over it).
    pub fn render_into(
        &mut self,
        scenario: &Scenario,
        state: &SceneState,
        frame_index: u64,
        rgb: &mut [u8],
        classes: &mut [u8],
    ) {
        let conditions = &scenario.conditions;
        self.apply_conditions(conditions, state.t, scenario.duration);
        if conditions.exposure_s <= 0.0 {
            self.render_state(scenario, state, frame_index, rgb, classes);
            return;
        }
        let mut sum = vec![0u16; rgb.len()];
        let mut sub = vec![0u8; rgb.len()];
        for k in 0..BLUR_SUBFRAMES {
            // The last sub-frame is the one at the capture time: its classes are the frame's.
            let back = conditions.exposure_s * (BLUR_SUBFRAMES - 1 - k) as f64
                / (BLUR_SUBFRAMES - 1) as f64;
            let t = crate::units::Seconds((state.t.0 - back).max(0.0));
            let earlier;
            let at = if k + 1 == BLUR_SUBFRAMES {
                state
            } else {
                earlier = scenario.state_at(t);
                &earlier
            };
            self.render_state(scenario, at, frame_index, &mut sub, classes);
            for (acc, &v) in sum.iter_mut().zip(&sub) {
                *acc += u16::from(v);
            }
        }
        let n = BLUR_SUBFRAMES as u16;
        for (out, acc) in rgb.iter_mut().zip(&sum) {
            *out = ((acc + n / 2) / n) as u8;
        }
    }

    fn render_state(
        &mut self,
        scenario: &Scenario,
        state: &SceneState,
        frame_index: u64,
        rgb: &mut [u8],
        classes: &mut [u8],
    ) {
        self.aim(state.head.unwrap_or(self.default_pose));
        self.collect_primitives(scenario, state);
        self.depth.copy_from_slice(&self.table_depth);
        self.owner.fill(NO_OWNER);
        self.rasterise();
        self.portrait = state
            .human
            .and_then(|head| super::portrait::Portrait::at(head.to_na()));
        self.rasterise_portrait();
        if let (Some(board), Some(view)) = (&scenario.board, &state.board) {
            self.rasterise_board(board, &view.board_to_table(board));
        }
        self.shadow.fill(1.0);
        if self.shadows {
            self.cast_table_shadows();
        }
        self.shade(frame_index, rgb, classes);
    }

    /// Lays the cloth, sets the gains for the light at `t` and the noise, rebuilding
    /// only the tables whose inputs changed (the default conditions change nothing).
    fn apply_conditions(
        &mut self,
        conditions: &Conditions,
        t: crate::units::Seconds,
        duration: crate::units::Seconds,
    ) {
        let mut table_changed = false;
        if conditions.cloth != self.cloth {
            self.cloth = conditions.cloth;
            let cloth = srgb_to_linear(self.cloth.colour());
            let lamp_on_table = self.light.z.max(0.0) as f32;
            let ambient = self.ambient;
            for ((shading, a), d) in self
                .table_shading
                .iter()
                .zip(self.table_ambient.iter_mut())
                .zip(self.table_direct.iter_mut())
            {
                if let Some((texture, pool)) = *shading {
                    *a = cloth.map(|c| c * texture * ambient);
                    *d = cloth.map(|c| c * texture * lamp_on_table * pool);
                }
            }
            table_changed = true;
        }
        let tinge = match self.camera {
            CameraId::Left => conditions.left_tinge,
            CameraId::Right => conditions.right_tinge,
        };
        let light = conditions.illumination(t, duration);
        let lut_top = (GAMMA_LUT_SIZE - 1) as f32;
        let gain_steps: [f32; 3] =
            std::array::from_fn(|c| (self.base_gains[c] * tinge[c] * light[c]) as f32 * lut_top);
        if gain_steps != self.gain_steps {
            self.gain_steps = gain_steps;
            table_changed = true;
        }
        if table_changed {
            self.light_table();
        }
        let sigma = conditions.noise_sigma.unwrap_or(self.base_noise_sigma);
        if sigma != self.noise_sigma {
            self.noise_sigma = sigma;
            self.noise_lut = noise_table(sigma);
        }
    }

    fn collect_primitives(&mut self, scenario: &Scenario, state: &SceneState) {
        self.primitives.clear();
        for (index, (object, placement)) in scenario.objects.iter().zip(&state.objects).enumerate()
        {
            let (solid, specular) = object_solid(object, placement.centre.to_na());
            self.push_primitive(
                solid,
                object_class(index),
                srgb_to_linear(object.color),
                specular,
            );
        }
        let mut capsules = std::mem::take(&mut self.capsules);
        for pose in state.hands() {
            hand_capsules(pose, &mut capsules);
            for capsule in &capsules {
                self.push_primitive(
                    Solid::Capsule(*capsule),
                    CLASS_HAND,
                    self.skin,
                    SPECULAR_SKIN,
                );
            }
        }
        self.capsules = capsules;
    }

    fn push_primitive(&mut self, solid: Solid, class: u8, albedo: [f32; 3], specular: f32) {
        let (lo, hi) = solid.bounds();
        let corners = box_corners(&lo, &hi);
        let rect = self.screen_rect(&corners);
        // The shadow falls along the light onto the table: the box's corners slid down
        // to z = 0, widened by the penumbra.
        let shadow_rect = (self.light.z > 1e-6).then(|| {
            let thickness = solid.thickness();
            let reach = thickness * (1.0 + PENUMBRA_AT_OCCLUDER)
                + (hi.z.max(0.0) / self.light.z) * PENUMBRA_SPREAD;
            let mut ground = corners;
            for p in &mut ground {
                *p -= self.light * (p.z / self.light.z);
                p.z = 0.0;
            }
            let (glo, ghi) = ground.iter().fold(
                (
                    Point3::from([f64::INFINITY; 3]),
                    Point3::from([f64::NEG_INFINITY; 3]),
                ),
                |(a, b), p| (a.inf(p), b.sup(p)),
            );
            let spread = Vector3::new(reach, reach, 0.0);
            self.screen_rect(&box_corners(&(glo - spread), &(ghi + spread)))
        });
        self.primitives.push(Primitive {
            solid,
            class,
            albedo,
            specular,
            rect,
            shadow_rect: shadow_rect.flatten(),
            caster: solid.caster(&self.light_frame),
        });
    }

    /// The clipped screen rectangle that holds the projections of `corners`; the whole
    /// image when one is behind the eye, `None` when it falls outside the image.
    fn screen_rect(&self, corners: &[Point3<f64>; 8]) -> Option<PixelRect> {
        let (mut x0, mut y0, mut x1, mut y1) = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for p in corners {
            match self.rig.project(self.camera, TablePoint::from_na(*p)) {
                Some(px) => {
                    x0 = x0.min(px.x);
                    y0 = y0.min(px.y);
                    x1 = x1.max(px.x);
                    y1 = y1.max(px.y);
                }
                None => {
                    return Some(PixelRect {
                        x0: 0,
                        y0: 0,
                        x1: self.width,
                        y1: self.height,
                    });
                }
            }
        }
        // A pixel's footprint reaches half a pixel beyond its centre: one pixel of slack.
        let clip = |v: f64, limit: usize| v.clamp(0.0, limit as f64) as usize;
        let rect = PixelRect {
            x0: clip((x0 - 1.0).floor(), self.width),
            y0: clip((y0 - 1.0).floor(), self.height),
            x1: clip((x1 + 2.0).ceil(), self.width),
            y1: clip((y1 + 2.0).ceil(), self.height),
        };
        (rect.x0 < rect.x1 && rect.y0 < rect.y1).then_some(rect)
    }

    fn rasterise(&mut self) {
        for (index, primitive) in self.primitives.iter().enumerate() {
            let Some(rect) = primitive.rect else { continue };
            let owner = index as u16;
            for y in rect.y0..rect.y1 {
                let row = y * self.width;
                for i in row + rect.x0..row + rect.x1 {
                    if let Some(t) = primitive.solid.intersect(&self.eye, &self.rays[i])
                        && t < self.depth[i]
                    {
                        self.depth[i] = t;
                        self.owner[i] = owner;
                    }
                }
            }
        }
    }

    /// The portrait wherever it is nearer than what was drawn (it casts no shadow: it
    /// stands beyond the table's far edge).
    fn rasterise_portrait(&mut self) {
        let Some(portrait) = self.portrait else {
            return;
        };
        let [a, b, c, d] = portrait.corners();
        let Some(rect) = self.screen_rect(&[a, b, c, d, a, b, c, d]) else {
            return;
        };
        for y in rect.y0..rect.y1 {
            let row = y * self.width;
            for i in row + rect.x0..row + rect.x1 {
                if let Some(t) = portrait.intersect(&self.eye, &self.rays[i])
                    && t < self.depth[i]
                {
                    self.depth[i] = t;
                    self.owner[i] = PORTRAIT_OWNER;
                }
            }
        }
    }

    /// A chessboard held in the scene wherever it is nearer than what was drawn. Its
    /// squares are anti-aliased analytically: each pixel's footprint on the board (from
    /// where its neighbours' rays meet the board's plane) box-filters the checker, so
    /// the corner finder's sub-pixel refinement has the grey levels a real camera gives,
    /// without casting more rays than one a pixel.
    fn rasterise_board(
        &mut self,
        board: &crate::calibration::Board,
        board_to_table: &nalgebra::Isometry3<f64>,
    ) {
        let table_to_board = board_to_table.inverse();
        let eye = table_to_board * self.eye;
        let square = board.square_m;
        let (columns, rows) = (f64::from(board.columns), f64::from(board.rows));
        // The board with its white margin of one square, in squares of the board frame.
        let (lo, hi) = (-2.0, [columns + 1.0, rows + 1.0]);
        let corners = [(lo, lo), (hi[0], lo), (hi[0], hi[1]), (lo, hi[1])]
            .map(|(u, v)| board_to_table * Point3::new(u * square, v * square, 0.0));
        let [a, b, c, d] = corners;
        let Some(rect) = self.screen_rect(&[a, b, c, d, a, b, c, d]) else {
            return;
        };
        // Where pixel `i`'s ray meets the board's plane, in squares; `None` when it
        // runs parallel or away.
        let on_board = |ray: &Vector3<f64>| -> Option<(f64, f64, f64)> {
            let dir = table_to_board.rotation * ray;
            if dir.z.abs() < 1e-12 {
                return None;
            }
            let t = -eye.z / dir.z;
            (t > MIN_HIT_DISTANCE_M).then(|| {
                let p = eye + dir * t;
                (p.x / square, p.y / square, t)
            })
        };
        let (w, h) = (self.width, self.height);
        for y in rect.y0..rect.y1 {
            for x in rect.x0..rect.x1 {
                let i = y * w + x;
                let Some((u, v, t)) = on_board(&self.rays[i]) else {
                    continue;
                };
                if !(lo..hi[0]).contains(&u) || !(lo..hi[1]).contains(&v) || t >= self.depth[i] {
                    continue;
                }
                let across = if x + 1 < w { i + 1 } else { i - 1 };
                let down = if y + 1 < h { i + w } else { i - w };
                let (du, dv) = [across, down]
                    .iter()
                    .filter_map(|&j| on_board(&self.rays[j]))
                    .fold((0.0, 0.0), |(du, dv), (uj, vj, _)| {
                        (du + (uj - u).abs(), dv + (vj - v).abs())
                    });
                let inside = |at: f64, width: f64, from: f64, to: f64| {
                    if width <= 1e-9 {
                        return f64::from(u8::from((from..to).contains(&at)));
                    }
                    ((at + width / 2.0).min(to) - (at - width / 2.0).max(from)).max(0.0) / width
                };
                let squares = inside(u, du, -1.0, columns) * inside(v, dv, -1.0, rows);
                let dark = squares
                    * (1.0 + filtered_square_wave(u, du) * filtered_square_wave(v, dv))
                    / 2.0;
                self.depth[i] = t;
                self.owner[i] = BOARD_OWNER;
                self.board_dark[i] = dark as f32;
            }
        }
    }

    fn cast_table_shadows(&mut self) {
        for primitive in &self.primitives {
            let Some(rect) = primitive.shadow_rect else {
                continue;
            };
            for y in rect.y0..rect.y1 {
                let row = y * self.width;
                for i in row + rect.x0..row + rect.x1 {
                    if self.owner[i] != NO_OWNER || !self.table_depth[i].is_finite() {
                        continue;
                    }
                    let p = self.table_light[i].map(f64::from);
                    self.shadow[i] *= primitive.caster.light_passing(p);
                }
            }
        }
    }

    fn shade(&self, frame_index: u64, rgb: &mut [u8], classes: &mut [u8]) {
        let mut rng = NoiseStream(mix_seed(
            mix_seed(self.seed, SALT_NOISE),
            frame_index.wrapping_mul(2) + self.camera as u64,
        ));
        let half = 1i32 << (FIXED_BITS - 1);
        let skin_seed = mix_seed(self.seed, SALT_SKIN);
        let pixels = rgb
            .chunks_exact_mut(3)
            .zip(classes.iter_mut())
            .zip(&self.owner)
            .zip(&self.table_lit)
            .zip(&self.shadow)
            .enumerate();
        for (i, ((((out, class), &owner), lit), &shadow)) in pixels {
            let level = match self.primitives.get(owner as usize) {
                None if owner == PORTRAIT_OWNER => {
                    *class = CLASS_HUMAN;
                    let p = self.eye + self.rays[i] * self.depth[i];
                    let colour = self.portrait.map_or([0; 3], |q| q.colour_at(&p));
                    let linear = srgb_to_linear(Rgb8::new(colour[0], colour[1], colour[2]));
                    srgb_levels(
                        &self.gamma_lut,
                        self.gain_steps,
                        linear.map(|l| l * PORTRAIT_EXPOSURE),
                    )
                }
                None if owner == BOARD_OWNER => {
                    // The board is neither hand nor object: background in the truth.
                    *class = CLASS_TABLE;
                    let dark = self.board_dark[i];
                    let [d, l] =
                        [BOARD_DARK, BOARD_LIGHT].map(|v| srgb_to_linear(Rgb8::new(v, v, v))[0]);
                    let level = d * dark + l * (1.0 - dark);
                    srgb_levels(&self.gamma_lut, self.gain_steps, [level; 3])
                }
                None => {
                    *class = CLASS_TABLE;
                    if shadow == 1.0 {
                        lit.map(i32::from)
                    } else {
                        let (a, d) = (self.table_ambient[i], self.table_direct[i]);
                        let light = [0, 1, 2].map(|c| a[c] + d[c] * shadow);
                        srgb_levels(&self.gamma_lut, self.gain_steps, light)
                    }
                }
                Some(primitive) => {
                    *class = primitive.class;
                    let light = self.shade_surface(primitive, i, skin_seed);
                    srgb_levels(&self.gamma_lut, self.gain_steps, light)
                }
            };
            let noise = rng.next().to_le_bytes();
            let px: [u8; 3] = std::array::from_fn(|c| {
                let sum = usize::from(noise[2 * c]) + usize::from(noise[2 * c + 1]);
                let n = self.noise_lut[sum & (NOISE_LUT_SIZE - 1)];
                ((level[c] + n + half) >> FIXED_BITS).clamp(0, 255) as u8
            });
            out.copy_from_slice(&px);
        }
    }

    fn shade_surface(&self, primitive: &Primitive, i: usize, skin_seed: u64) -> [f32; 3] {
        let dir = self.rays[i];
        let p = self.eye + dir * self.depth[i];
        let n = primitive.solid.normal(&p);
        let mut lit = 1.0f32;
        if self.shadows && primitive.class != CLASS_HAND {
            // Only the hand shadows the objects: it is the one thing that moves above them.
            let q = self.light_frame.coords(&p);
            for other in &self.primitives {
                if other.class == CLASS_HAND {
                    lit *= other.caster.light_passing(q);
                }
            }
        }
        let diffuse = n.dot(&self.light).max(0.0) as f32 * light_pool(p.x, p.y) * lit;
        let half = (self.light - dir).normalize();
        let highlight = primitive.specular * (n.dot(&half).max(0.0) as f32).powi(SHININESS) * lit;
        let texture = if primitive.class == CLASS_HAND {
            let m = value_noise(skin_seed, p.x / SKIN_MOTTLE_M, (p.y + p.z) / SKIN_MOTTLE_M);
            (1.0 + SKIN_MOTTLE_DEPTH * (m - 0.5) * 2.0) as f32
        } else {
            1.0
        };
        primitive
            .albedo
            .map(|a| a * texture * (self.ambient + diffuse) + highlight)
    }
}

/// The square wave that is +1 on squares of even index (0 ≤ u < 1, 2 ≤ u < 3, …) and
/// −1 on odd ones, box-filtered over `width` around `u` (squares): its integral is the
/// triangle wave `1 − |(u mod 2) − 1|`.
fn filtered_square_wave(u: f64, width: f64) -> f64 {
    let integral = |u: f64| 1.0 - (u.rem_euclid(2.0) - 1.0).abs();
    if width <= 1e-9 {
        return if u.floor().rem_euclid(2.0) == 0.0 {
            1.0
        } else {
            -1.0
        };
    }
    (integral(u + width / 2.0) - integral(u - width / 2.0)) / width
}

/// Sum of two noise bytes → noise of standard deviation `sigma` (8-bit levels), fixed point.
fn noise_table(sigma: f64) -> Box<[i32; NOISE_LUT_SIZE]> {
    let fixed_one = (1u32 << FIXED_BITS) as f32;
    let noise_scale = sigma as f32 / TRIANGULAR_BYTE_SUM_SIGMA;
    Box::new(std::array::from_fn(|sum| {
        ((sum as f32 - 255.0) * noise_scale * fixed_one).round() as i32
    }))
}

/// Linear light per channel → fixed-point sRGB levels through a camera's gains
/// (`gain_steps`: gain × the table's last index).
fn srgb_levels(
    gamma_lut: &[u16; GAMMA_LUT_SIZE],
    gain_steps: [f32; 3],
    light: [f32; 3],
) -> [i32; 3] {
    let top = (GAMMA_LUT_SIZE - 1) as f32;
    // Through i32, not straight to usize: the float-to-u64 conversion is several
    // instructions more, three times a pixel. The mask lets the compiler see the
    // index in range (the clamp already keeps it there).
    [0, 1, 2].map(|c| {
        let index = (light[c] * gain_steps[c]).clamp(0.0, top) as i32 as usize;
        i32::from(gamma_lut[index & (GAMMA_LUT_SIZE - 1)])
    })
}

fn box_corners(lo: &Point3<f64>, hi: &Point3<f64>) -> [Point3<f64>; 8] {
    let mut corners = [*lo; 8];
    for (k, corner) in corners.iter_mut().enumerate() {
        *corner = Point3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        );
    }
    corners
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intersections_hit_where_the_surface_is() {
        let o = Point3::new(0.0, 0.0, 1.0);
        let down = -Vector3::z();
        let sphere = Solid::Sphere {
            centre: Point3::new(0.0, 0.0, 0.03),
            radius: 0.03,
        };
        assert!((sphere.intersect(&o, &down).unwrap() - 0.94).abs() < 1e-12);
        let cube = Solid::Cuboid {
            min: Point3::new(-0.02, -0.02, 0.0),
            max: Point3::new(0.02, 0.02, 0.04),
        };
        assert!((cube.intersect(&o, &down).unwrap() - 0.96).abs() < 1e-12);
        assert_eq!(cube.normal(&Point3::new(0.0, 0.0, 0.04)), Vector3::z());
        let cylinder = Solid::Cylinder {
            centre: Point3::new(0.0, 0.0, 0.02),
            radius: 0.02,
            z0: 0.0,
            z1: 0.04,
        };
        assert!((cylinder.intersect(&o, &down).unwrap() - 0.96).abs() < 1e-12);
        let side = Point3::new(1.0, 0.0, 0.02);
        assert!((cylinder.intersect(&side, &-Vector3::x()).unwrap() - 0.98).abs() < 1e-12);
        let capsule = Solid::Capsule(Capsule {
            a: Point3::new(-0.1, 0.0, 0.05),
            b: Point3::new(0.1, 0.0, 0.05),
            radius: 0.01,
        });
        assert!((capsule.intersect(&o, &down).unwrap() - 0.94).abs() < 1e-12);
        assert!(
            capsule
                .intersect(&Point3::new(0.0, 0.5, 1.0), &down)
                .is_none()
        );
        // Looking along the capsule's axis hits its near cap.
        assert!(
            (capsule
                .intersect(&Point3::new(1.0, 0.0, 0.05), &-Vector3::x())
                .unwrap()
                - 0.89)
                .abs()
                < 1e-12
        );
    }

    #[test]
    fn shadows_fall_under_an_occluder_and_not_beside_it() {
        let frame = LightFrame::new(Vector3::z());
        let ball = Solid::Sphere {
            centre: Point3::new(0.0, 0.0, 0.2),
            radius: 0.03,
        }
        .caster(&frame);
        let at = |x, y, z| frame.coords(&Point3::new(x, y, z));
        assert!(ball.light_passing(at(0.0, 0.0, 0.0)) < 0.3);
        assert_eq!(ball.light_passing(at(0.2, 0.0, 0.0)), 1.0);
        // A point above the occluder is not shadowed by it.
        assert_eq!(ball.light_passing(at(0.0, 0.0, 0.5)), 1.0);
        // A slanted light moves the shadow; a capsule shadows along its whole axis.
        let slanted = LightFrame::new(Vector3::new(1.0, 0.0, 1.0).normalize());
        let ball = Solid::Sphere {
            centre: Point3::new(0.0, 0.0, 0.2),
            radius: 0.03,
        }
        .caster(&slanted);
        let on = |x, y| slanted.coords(&Point3::new(x, y, 0.0));
        assert!(ball.light_passing(on(-0.2, 0.0)) < 0.3);
        assert_eq!(ball.light_passing(on(0.0, 0.0)), 1.0);
        let arm = Solid::Capsule(Capsule {
            a: Point3::new(-0.1, 0.0, 0.2),
            b: Point3::new(0.1, 0.0, 0.2),
            radius: 0.02,
        })
        .caster(&frame);
        for x in [-0.1, 0.0, 0.1] {
            assert!(arm.light_passing(at(x, 0.0, 0.0)) < 0.3, "{x}");
        }
        assert_eq!(arm.light_passing(at(0.0, 0.15, 0.0)), 1.0);
    }
}
