//! Quantities that carry their unit or frame of reference in their type, so that a
//! pixel coordinate cannot be added to a table coordinate by accident.
//!
//! Frames (see docs/ARCHITECTURE.md):
//! * **pixel**: full-frame image coordinates of one camera; `x` is the column, `y` the
//!   row, pixel centres at integer coordinates, origin at the top-left pixel.
//! * **head**: the virtual middle eye between the two cameras; `x` to the right in the
//!   image, `y` down in the image, `z` forward along the optical axis; metres.
//! * **table**: origin at the table centre on its surface, `x` to the robot's right,
//!   `y` away from the robot towards the human, `z` up; metres.

use serde::{Deserialize, Serialize};
use std::ops::{Add, Div, Mul, Sub};

/// A length in metres.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, PartialOrd, Serialize, Deserialize, utoipa::ToSchema,
)]
#[serde(transparent)]
pub struct Meters(pub f64);

/// A duration or time offset in seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, PartialOrd, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Seconds(pub f64);

macro_rules! scalar_ops {
    ($t:ident) => {
        impl Add for $t {
            type Output = $t;
            fn add(self, o: $t) -> $t {
                $t(self.0 + o.0)
            }
        }
        impl Sub for $t {
            type Output = $t;
            fn sub(self, o: $t) -> $t {
                $t(self.0 - o.0)
            }
        }
        impl Mul<f64> for $t {
            type Output = $t;
            fn mul(self, k: f64) -> $t {
                $t(self.0 * k)
            }
        }
        impl Div<f64> for $t {
            type Output = $t;
            fn div(self, k: f64) -> $t {
                $t(self.0 / k)
            }
        }
    };
}
scalar_ops!(Meters);
scalar_ops!(Seconds);

/// A point in one camera's full-frame pixel coordinates (column `x`, row `y`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PixelPoint {
    pub x: f64,
    pub y: f64,
}

impl PixelPoint {
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// The distance to another point, pixels.
    pub fn distance(self, o: Self) -> f64 {
        (self.x - o.x).hypot(self.y - o.y)
    }
}

macro_rules! point3 {
    ($(#[$doc:meta])* $t:ident) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
        pub struct $t {
            /// metres
            pub x: f64,
            /// metres
            pub y: f64,
            /// metres
            pub z: f64,
        }

        impl $t {
            pub const fn new(x: f64, y: f64, z: f64) -> Self {
                Self { x, y, z }
            }
            pub fn to_na(self) -> nalgebra::Point3<f64> {
                nalgebra::Point3::new(self.x, self.y, self.z)
            }
            pub fn from_na(p: nalgebra::Point3<f64>) -> Self {
                Self::new(p.x, p.y, p.z)
            }
            /// Euclidean distance to another point of the same frame.
            pub fn distance(self, o: Self) -> Meters {
                Meters(((self.x - o.x).powi(2) + (self.y - o.y).powi(2) + (self.z - o.z).powi(2)).sqrt())
            }
        }
    };
}

point3!(
    /// A point in the table frame, metres.
    TablePoint
);
point3!(
    /// A point in the head (middle-eye) frame, metres.
    HeadPoint
);

/// An sRGB colour, 8 bits a channel.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema,
)]
pub struct Rgb8 {
    pub r: u8,
    pub g: u8,
    pub b: u8,
}

impl Rgb8 {
    pub const fn new(r: u8, g: u8, b: u8) -> Self {
        Self { r, g, b }
    }

    /// Parses `#rrggbb` (the scenario files' colour form).
    pub fn from_hex(s: &str) -> Option<Self> {
        let h = s.strip_prefix('#')?;
        if h.len() != 6 || !h.is_ascii() {
            return None;
        }
        let byte = |i: usize| u8::from_str_radix(&h[i..i + 2], 16).ok();
        Some(Self::new(byte(0)?, byte(2)?, byte(4)?))
    }

    pub fn to_hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.r, self.g, self.b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_round_trip() {
        let c = Rgb8::from_hex("#2e9e4a").unwrap();
        assert_eq!(c, Rgb8::new(0x2e, 0x9e, 0x4a));
        assert_eq!(c.to_hex(), "#2e9e4a");
        assert_eq!(Rgb8::from_hex("2e9e4a"), None);
        assert_eq!(Rgb8::from_hex("#2e9e4"), None);
        assert_eq!(Rgb8::from_hex("#zz9e4a"), None);
    }
}
