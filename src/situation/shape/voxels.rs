//! The visual hull on a voxel grid: every voxel above the table that projects into the
//! object's silhouette in both eyes is a vote for it; over the frames an object stands
//! still a voxel is part of the hull when most views voted for it (a frame whose
//! segmentation lost a pixel does not carve the object away). Voxels are in the table
//! frame, so views from a head at other poses add to the same grid.

use super::silhouette::SilhouetteMask;
use crate::frame::CameraId;
use crate::geometry::Rig;
use crate::units::TablePoint;
use base64::Engine;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// A voxel is in the hull when at least this share of the views voted for it.
pub const CONSENSUS: f64 = 0.8;

/// The grid a hull is carved on, with each voxel's votes.
#[derive(Clone, Debug, PartialEq)]
pub struct VoxelHull {
    /// The corner of voxel (0, 0, 0) with the lowest coordinates, table frame.
    origin: Point3<f64>,
    /// Edge of a voxel, metres.
    voxel: f64,
    /// Voxels along x, y, z.
    dims: [usize; 3],
    /// Views that voted for each voxel, x fastest, then y, then z.
    votes: Vec<u16>,
    /// Views carved.
    views: u16,
}

impl VoxelHull {
    /// A grid of `voxel`-metre voxels over the box `centre ± half_width` horizontally,
    /// from the table plane `table_z` up `height` metres. Nothing is in it before the
    /// first view.
    pub fn around(
        centre: TablePoint,
        half_width: f64,
        height: f64,
        table_z: f64,
        voxel: f64,
    ) -> Self {
        let across = ((2.0 * half_width / voxel).ceil() as usize).max(1);
        let up = ((height / voxel).ceil() as usize).max(1);
        let dims = [across, across, up];
        Self {
            origin: Point3::new(centre.x - half_width, centre.y - half_width, table_z),
            voxel,
            dims,
            votes: vec![0; dims[0] * dims[1] * dims[2]],
            views: 0,
        }
    }

    /// Views carved so far.
    pub fn views(&self) -> u16 {
        self.views
    }

    /// Voxels along x, y, z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// The centre of voxel (i, j, k), table frame.
    pub fn centre(&self, i: usize, j: usize, k: usize) -> Point3<f64> {
        let h = self.voxel / 2.0;
        Point3::new(
            self.origin.x + i as f64 * self.voxel + h,
            self.origin.y + j as f64 * self.voxel + h,
            self.origin.z + k as f64 * self.voxel + h,
        )
    }

    /// Carves one view: each voxel whose centre projects into both silhouettes (with
    /// the rig of that view) gets a vote.
    pub fn carve(&mut self, rig: &Rig, left: &SilhouetteMask, right: &SilhouetteMask) {
        if self.views == u16::MAX {
            return;
        }
        let [nx, ny, nz] = self.dims;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let p = TablePoint::from_na(self.centre(i, j, k));
                    let seen = |camera, mask: &SilhouetteMask| {
                        rig.project(camera, p).is_some_and(|px| mask.contains(px))
                    };
                    if seen(CameraId::Left, left) && seen(CameraId::Right, right) {
                        self.votes[(k * ny + j) * nx + i] += 1;
                    }
                }
            }
        }
        self.views += 1;
    }

    /// Whether voxel (i, j, k) is in the hull: most views voted for it.
    pub fn in_hull(&self, i: usize, j: usize, k: usize) -> bool {
        let [nx, ny, _] = self.dims;
        self.views > 0
            && f64::from(self.votes[(k * ny + j) * nx + i]) >= CONSENSUS * f64::from(self.views)
    }

    /// The hull's voxels that `keep` accepts (by their centres), bit-packed.
    pub fn grid(&self, keep: impl Fn(&Point3<f64>) -> bool) -> VoxelGrid {
        let [nx, ny, nz] = self.dims;
        let mut bits = vec![0u8; (nx * ny * nz).div_ceil(8)];
        let mut occupied = 0;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    if self.in_hull(i, j, k) && keep(&self.centre(i, j, k)) {
                        let index = (k * ny + j) * nx + i;
                        bits[index / 8] |= 1 << (index % 8);
                        occupied += 1;
                    }
                }
            }
        }
        VoxelGrid {
            origin: self.origin,
            voxel: self.voxel,
            dims: self.dims,
            bits,
            occupied,
        }
    }
}

/// A voxel model: which voxels of a grid are occupied.
#[derive(Clone, Debug, PartialEq)]
pub struct VoxelGrid {
    origin: Point3<f64>,
    voxel: f64,
    dims: [usize; 3],
    /// Bit `n` of the voxel with flat index `n = (k·ny + j)·nx + i` is bit `n % 8`
    /// (least significant first) of byte `n / 8`.
    bits: Vec<u8>,
    occupied: usize,
}

impl VoxelGrid {
    /// Whether voxel (i, j, k) is occupied (false outside the grid).
    pub fn is_occupied(&self, i: usize, j: usize, k: usize) -> bool {
        let [nx, ny, nz] = self.dims;
        if i >= nx || j >= ny || k >= nz {
            return false;
        }
        let index = (k * ny + j) * nx + i;
        self.bits[index / 8] & (1 << (index % 8)) != 0
    }

    /// Occupied voxels.
    pub fn occupied(&self) -> usize {
        self.occupied
    }

    /// The occupied voxels' volume, cubic metres.
    pub fn volume(&self) -> f64 {
        self.occupied as f64 * self.voxel.powi(3)
    }

    /// The occupied voxels' table-frame axis-aligned extent [x, y, z], metres (whole
    /// voxels; zeros when none is occupied).
    pub fn extent(&self) -> [f64; 3] {
        let [nx, ny, nz] = self.dims;
        let (mut lo, mut hi) = ([usize::MAX; 3], [0usize; 3]);
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    if self.is_occupied(i, j, k) {
                        for (axis, v) in [i, j, k].into_iter().enumerate() {
                            lo[axis] = lo[axis].min(v);
                            hi[axis] = hi[axis].max(v);
                        }
                    }
                }
            }
        }
        if self.occupied == 0 {
            return [0.0; 3];
        }
        [0, 1, 2].map(|axis| (hi[axis] - lo[axis] + 1) as f64 * self.voxel)
    }

    /// The compact form the API serves.
    pub fn encoded(&self) -> EncodedVoxels {
        EncodedVoxels {
            origin_m: [self.origin.x, self.origin.y, self.origin.z],
            voxel_m: self.voxel,
            dims: self.dims,
            occupied: self.occupied,
            occupancy: base64::engine::general_purpose::STANDARD.encode(&self.bits),
        }
    }
}

/// A voxel grid as served: origin, voxel edge, dimensions and the occupancy bits in
/// base64 (docs/ARCHITECTURE.md, "Shapes in 3-D").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct EncodedVoxels {
    /// The corner of voxel (0, 0, 0) with the lowest coordinates, table frame, metres.
    pub origin_m: [f64; 3],
    /// Edge of a voxel, metres.
    pub voxel_m: f64,
    /// Voxels along x, y, z: `[nx, ny, nz]`.
    pub dims: [usize; 3],
    /// How many voxels are occupied.
    pub occupied: usize,
    /// Standard base64 (with padding) of `ceil(nx·ny·nz / 8)` bytes: voxel (i, j, k)
    /// has flat index `n = (k·ny + j)·nx + i` (x fastest, then y, then z) and is
    /// occupied when bit `n % 8` (least significant first) of byte `n / 8` is set.
    pub occupancy: String,
}

impl EncodedVoxels {
    /// Decodes the occupancy bits (clients, tests).
    pub fn decode(&self) -> Result<Vec<bool>, String> {
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(&self.occupancy)
            .map_err(|e| format!("occupancy is not base64: {e}"))?;
        let count = self.dims.iter().product::<usize>();
        if bytes.len() != count.div_ceil(8) {
            return Err(format!(
                "occupancy holds {} bytes, {} voxels need {}",
                bytes.len(),
                count,
                count.div_ceil(8)
            ));
        }
        Ok((0..count)
            .map(|n| bytes[n / 8] & (1 << (n % 8)) != 0)
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::RigConfig;
    use crate::vision::region::PixelBox;

    #[test]
    fn a_view_votes_for_what_projects_into_both_silhouettes_and_the_bits_round_trip() {
        let rig = Rig::from_config(&RigConfig::default()).expect("rig");
        let centre = TablePoint::new(0.02, 0.05, 0.02);
        let mut hull = VoxelHull::around(centre, 0.04, 0.06, 0.0, 0.005);
        // Silhouettes: every pixel within 12 px of where the centre projects.
        let mask = |camera| {
            let c = rig.project(camera, centre).expect("in front");
            let bbox = PixelBox {
                x: (c.x - 20.0) as u32,
                y: (c.y - 20.0) as u32,
                width: 40,
                height: 40,
            };
            SilhouetteMask::from_fn(bbox, |x, y| (x as f64 - c.x).hypot(y as f64 - c.y) <= 12.0)
        };
        let (left, right) = (mask(CameraId::Left), mask(CameraId::Right));
        hull.carve(&rig, &left, &right);
        let grid = hull.grid(|_| true);
        assert!(grid.occupied() > 0);
        let [nx, ny, nz] = hull.dims();
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let p = TablePoint::from_na(hull.centre(i, j, k));
                    let inside = |camera, m: &SilhouetteMask| {
                        m.contains(rig.project(camera, p).expect("front"))
                    };
                    assert_eq!(
                        grid.is_occupied(i, j, k),
                        inside(CameraId::Left, &left) && inside(CameraId::Right, &right)
                    );
                }
            }
        }
        let encoded = grid.encoded();
        let bits = encoded.decode().expect("decodes");
        assert_eq!(bits.iter().filter(|&&b| b).count(), grid.occupied());
        assert_eq!(
            bits[(nz / 2 * ny + ny / 2) * nx + nx / 2],
            grid.is_occupied(nx / 2, ny / 2, nz / 2)
        );
        // A second view that sees nothing leaves half the votes: below the consensus.
        let empty = SilhouetteMask::from_fn(left.bbox, |_, _| false);
        hull.carve(&rig, &empty, &empty);
        assert_eq!(hull.grid(|_| true).occupied(), 0);
    }
}
