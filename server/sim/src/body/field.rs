//! A body's signed-distance grid: exact distances (parry3d's point
//! projection, with its pseudo-normal inside test) at the samples within a
//! narrow band of the surface, and the band's value, signed by a flood fill
//! from the grid's border, everywhere else. The solver reads it by
//! trilinear interpolation (distance and its gradient), a few loads per
//! particle instead of a BVH walk.
//!
//! Stored sparse, in bricks of 4³ cells: only bricks the band reaches keep
//! samples (5³, their far faces shared with the next brick, so a lookup
//! reads one brick's 500 bytes); the rest are one flag, out or in. A dense
//! grid (28 MiB for the mannequin at 4 mm) made every lookup of a draped
//! fabric miss the cache four times: a 64² square on the mannequin ticked
//! at 0.07× the speed it had with no body.

use std::collections::VecDeque;

use glam::{UVec3, Vec3};
use parry3d::query::PointQueryWithLocation;
use parry3d::shape::TriMesh;
use rayon::prelude::*;

use super::mesh::{BodyError, BodyMesh, BodyResult};

/// Samples in the narrow band on each side of the surface.
pub const BAND_CELLS: f32 = 3.0;

/// The most samples a field may hold (4 bytes each: 64 MiB).
pub const MAX_FIELD_SAMPLES: usize = 16 << 20;

/// A signed-distance grid in the body's frame, metres; negative inside.
#[derive(Clone)]
pub struct DistanceField {
    /// Position of sample (0,0,0).
    pub origin: Vec3,
    /// Sample spacing, m.
    pub cell: f32,
    /// Samples along x, y, z.
    pub dims: UVec3,
    /// Half-width of the band of exact samples, m; samples past it hold ±band.
    pub band: f32,
    /// Bricks along x, y, z.
    pub bricks: UVec3,
    /// Per brick (x fastest): its slot in `samples`, or [`FAR_OUT`] /
    /// [`FAR_IN`] for a brick the band does not reach.
    pub brick_slots: Vec<u32>,
    /// [`BRICK_SAMPLES`] per stored brick, x fastest within it.
    pub samples: Vec<f32>,
    /// How many samples were computed exactly (the band).
    pub exact_samples: usize,
}

/// Cells along a brick's edge.
pub const BRICK: u32 = 4;
/// Samples along a stored brick's edge, and in all.
const BRICK_EDGE: usize = BRICK as usize + 1;
pub const BRICK_SAMPLES: usize = BRICK_EDGE * BRICK_EDGE * BRICK_EDGE;
/// A brick wholly outside the band, outside the body.
pub const FAR_OUT: u32 = u32::MAX;
/// A brick wholly outside the band, inside the body.
pub const FAR_IN: u32 = u32::MAX - 1;

/// The coarsest cell, m, at which `mesh` fits the sample budget, or
/// `wanted` where that is finer.
pub fn cell_for(mesh: &BodyMesh, wanted: f32) -> f32 {
    let (lo, hi) = mesh.bounds();
    let mut cell = wanted;
    loop {
        let pad = 2.0 * (BAND_CELLS + 1.0) * cell;
        let n = ((hi - lo + Vec3::splat(pad)) / cell).ceil() + Vec3::ONE;
        if (n.x as f64) * (n.y as f64) * (n.z as f64) <= MAX_FIELD_SAMPLES as f64 {
            return cell;
        }
        cell *= 1.25;
    }
}

impl DistanceField {
    pub fn build(mesh: &BodyMesh, exact: &TriMesh, cell: f32) -> BodyResult<DistanceField> {
        if !(cell.is_finite() && cell > 0.0) {
            return Err(BodyError::Field(format!("cell {cell} m must be positive")));
        }
        let band = BAND_CELLS * cell;
        let (lo, hi) = mesh.bounds();
        let pad = band + cell;
        let origin = lo - Vec3::splat(pad);
        let n = ((hi - lo + Vec3::splat(2.0 * pad)) / cell).ceil() + Vec3::ONE;
        let count = (n.x as f64) * (n.y as f64) * (n.z as f64);
        if count > MAX_FIELD_SAMPLES as f64 {
            return Err(BodyError::Field(format!(
                "{count} samples at {cell} m; at most {MAX_FIELD_SAMPLES}"
            )));
        }
        let dims = n.as_uvec3();
        let index = |i: UVec3| ((i.z * dims.y + i.y) * dims.x + i.x) as usize;
        let total = dims.x as usize * dims.y as usize * dims.z as usize;

        // The band: every sample within `band` of some triangle's box.
        let mut in_band = vec![false; total];
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            let lo = ((a.min(b).min(c) - Vec3::splat(band) - origin) / cell)
                .floor()
                .max(Vec3::ZERO)
                .as_uvec3();
            let hi = ((a.max(b).max(c) + Vec3::splat(band) - origin) / cell)
                .ceil()
                .as_uvec3()
                .min(dims - UVec3::ONE);
            for z in lo.z..=hi.z {
                for y in lo.y..=hi.y {
                    let row = index(UVec3::new(lo.x, y, z));
                    in_band[row..=row + (hi.x - lo.x) as usize].fill(true);
                }
            }
        }
        let band_samples: Vec<usize> = (0..total).filter(|&i| in_band[i]).collect();
        let at = |i: usize| {
            let x = i % dims.x as usize;
            let y = (i / dims.x as usize) % dims.y as usize;
            let z = i / (dims.x as usize * dims.y as usize);
            origin + UVec3::new(x as u32, y as u32, z as u32).as_vec3() * cell
        };
        let exact_values: Vec<f32> = band_samples
            .par_iter()
            .map(|&i| signed_distance(exact, at(i)).0)
            .collect();

        // Outside: reachable from the border without crossing the band.
        let mut values = vec![-band; total];
        let mut queue = VecDeque::new();
        let mut seen = in_band;
        for z in 0..dims.z {
            for y in 0..dims.y {
                for x in 0..dims.x {
                    let border = x == 0
                        || y == 0
                        || z == 0
                        || x + 1 == dims.x
                        || y + 1 == dims.y
                        || z + 1 == dims.z;
                    let i = index(UVec3::new(x, y, z));
                    if border && !seen[i] {
                        seen[i] = true;
                        queue.push_back(UVec3::new(x, y, z));
                    }
                }
            }
        }
        while let Some(p) = queue.pop_front() {
            values[index(p)] = band;
            for (axis, step) in [(0, -1i32), (0, 1), (1, -1), (1, 1), (2, -1), (2, 1)] {
                let mut q = p.as_ivec3();
                q[axis] += step;
                if q.min_element() < 0 || q.cmpge(dims.as_ivec3()).any() {
                    continue;
                }
                let q = q.as_uvec3();
                if !seen[index(q)] {
                    seen[index(q)] = true;
                    queue.push_back(q);
                }
            }
        }
        for (&i, &d) in band_samples.iter().zip(&exact_values) {
            values[i] = d;
        }
        let (bricks, brick_slots, samples) = pack(&values, dims, band);
        Ok(DistanceField {
            origin,
            cell,
            dims,
            band,
            bricks,
            brick_slots,
            samples,
            exact_samples: band_samples.len(),
        })
    }

    /// Trilinear distance and its gradient at `p` (body frame); `None`
    /// outside the grid, which lies more than the band from the surface.
    #[inline]
    pub fn sample(&self, p: Vec3) -> Option<(f32, Vec3)> {
        let g = (p - self.origin) / self.cell;
        let top = (self.dims - UVec3::ONE).as_vec3();
        if !(g.cmpge(Vec3::ZERO).all() && g.cmplt(top).all()) {
            return None;
        }
        let i = g.floor();
        let f = g - i;
        let i = i.as_uvec3();
        let b = i / BRICK;
        let slot = self.brick_slots[((b.z * self.bricks.y + b.y) * self.bricks.x + b.x) as usize];
        if slot >= FAR_IN {
            let d = if slot == FAR_OUT {
                self.band
            } else {
                -self.band
            };
            return Some((d, Vec3::ZERO));
        }
        let l = i - b * BRICK;
        let (dx, dy, dz) = (1usize, BRICK_EDGE, BRICK_EDGE * BRICK_EDGE);
        let base = slot as usize * BRICK_SAMPLES
            + (l.z as usize) * dz
            + (l.y as usize) * dy
            + l.x as usize;
        let v = |o: usize| self.samples[base + o];
        let (c000, c100, c010, c110) = (v(0), v(dx), v(dy), v(dx + dy));
        let (c001, c101, c011, c111) = (v(dz), v(dx + dz), v(dy + dz), v(dx + dy + dz));
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        let x00 = lerp(c000, c100, f.x);
        let x10 = lerp(c010, c110, f.x);
        let x01 = lerp(c001, c101, f.x);
        let x11 = lerp(c011, c111, f.x);
        let y0 = lerp(x00, x10, f.y);
        let y1 = lerp(x01, x11, f.y);
        let d = lerp(y0, y1, f.z);
        let gx = lerp(
            lerp(c100 - c000, c110 - c010, f.y),
            lerp(c101 - c001, c111 - c011, f.y),
            f.z,
        );
        let gy = lerp(x10 - x00, x11 - x01, f.z);
        let gz = y1 - y0;
        Some((d, Vec3::new(gx, gy, gz) / self.cell))
    }

    /// Bytes held by the samples and the brick table.
    pub fn bytes(&self) -> usize {
        (self.samples.len() + self.brick_slots.len()) * std::mem::size_of::<f32>()
    }
}

/// The dense `values` (`dims` samples, x fastest) as bricks: those with a
/// sample inside the band stored whole, the rest flagged out or in.
fn pack(values: &[f32], dims: UVec3, band: f32) -> (UVec3, Vec<u32>, Vec<f32>) {
    let cells = dims - UVec3::ONE;
    let bricks = (cells + UVec3::splat(BRICK - 1)) / BRICK;
    let mut slots = Vec::with_capacity((bricks.x * bricks.y * bricks.z) as usize);
    let mut samples = Vec::new();
    let at = |x: u32, y: u32, z: u32| {
        // Past the grid's last sample (a partial brick): the last sample.
        let (x, y, z) = (x.min(dims.x - 1), y.min(dims.y - 1), z.min(dims.z - 1));
        values[((z * dims.y + y) * dims.x + x) as usize]
    };
    let mut brick = [0.0f32; BRICK_SAMPLES];
    for bz in 0..bricks.z {
        for by in 0..bricks.y {
            for bx in 0..bricks.x {
                let mut k = 0;
                for z in 0..BRICK_EDGE as u32 {
                    for y in 0..BRICK_EDGE as u32 {
                        for x in 0..BRICK_EDGE as u32 {
                            brick[k] = at(bx * BRICK + x, by * BRICK + y, bz * BRICK + z);
                            k += 1;
                        }
                    }
                }
                if brick.iter().all(|&d| d == band) {
                    slots.push(FAR_OUT);
                } else if brick.iter().all(|&d| d == -band) {
                    slots.push(FAR_IN);
                } else {
                    slots.push((samples.len() / BRICK_SAMPLES) as u32);
                    samples.extend_from_slice(&brick);
                }
            }
        }
    }
    (bricks, slots, samples)
}

/// The exact signed distance from `p` to the mesh and the outward unit
/// direction there (parry3d: nearest point on the BVH'd triangles; inside
/// by the angle-weighted pseudo-normal of the nearest feature).
pub fn signed_distance(mesh: &TriMesh, p: Vec3) -> (f32, Vec3) {
    let q = parry3d::math::Vector::from_array(p.to_array());
    let (proj, _) = mesh.project_local_point_and_get_location(q, false);
    let on = Vec3::from_array(proj.point.to_array());
    let away = p - on;
    let len = away.length();
    let sign = if proj.is_inside { -1.0 } else { 1.0 };
    let normal = if len > 1e-9 {
        away / len * sign
    } else {
        Vec3::Y
    };
    (len * sign, normal)
}
