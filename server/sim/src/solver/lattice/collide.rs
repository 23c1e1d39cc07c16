//! Collisions (mirrors `shaders/collide.wgsl`), with the rows that cannot touch a collider skipped.

use glam::Vec3;
use rayon::prelude::*;

use super::*;

impl Lattice {
    /// Push weave points of `next` out of colliders, with friction against
    /// the displacement of this substep. A pair moves as one: the midpoint is
    /// kept `gap` clear and both particles get its correction, so contact
    /// never squeezes the crimp out of a pair or slides one yarn off the other.
    /// Friction acts on the motion relative to the collider's surface.
    pub fn collide(&mut self, colliders: &[Placed], gap: f32, friction: f32) {
        if colliders.is_empty() {
            return;
        }
        let dims = self.dims;
        let m = dims.m;
        let species = dims.species;
        let pos = &self.pos;
        let absent = &self.absent;
        let min_len = self.min_len();
        self.next
            .par_chunks_mut(dims.row_len())
            .with_min_len(min_len)
            .enumerate()
            .for_each(|(t, row)| {
                if !row_may_touch(row, m, species, colliders, gap) {
                    return;
                }
                for s in 0..m {
                    if !absent.is_empty() && absent[t * m + s] {
                        continue;
                    }
                    let idx = |sp: usize, c: usize| (sp * 3 + c) * m + s;
                    let mut mid = Vec3::ZERO;
                    let mut before = Vec3::ZERO;
                    for sp in 0..species {
                        mid += Vec3::new(row[idx(sp, 0)], row[idx(sp, 1)], row[idx(sp, 2)]);
                        before += Vec3::new(
                            pos[dims.at(t, sp, 0) + s],
                            pos[dims.at(t, sp, 1) + s],
                            pos[dims.at(t, sp, 2) + s],
                        );
                    }
                    mid /= species as f32;
                    before /= species as f32;
                    let start = mid;
                    for placed in colliders {
                        let col = placed.collider;
                        let clearance = col.thickness_m + gap;
                        let (d, normal) = placed.distance(t * m + s, mid, clearance);
                        if d < clearance {
                            let depth = clearance - d;
                            mid += normal * depth;
                            // Coulomb friction on the tangential part of this
                            // substep's motion relative to the surface.
                            let mu = (friction * col.friction).sqrt();
                            let motion = mid - before - placed.surface_shift(t * m + s, mid);
                            let tangential = motion - normal * motion.dot(normal);
                            let tl = tangential.length();
                            if tl > 0.0 {
                                mid -= tangential * (mu * depth / tl).min(1.0);
                            }
                        }
                    }
                    let shift = mid - start;
                    if shift != Vec3::ZERO {
                        for sp in 0..species {
                            row[idx(sp, 0)] += shift.x;
                            row[idx(sp, 1)] += shift.y;
                            row[idx(sp, 2)] += shift.z;
                        }
                    }
                }
            });
    }
}

/// Whether any point of a row of `next` (species planes of x, y, z) may
/// come within reach of a collider: false when, for every collider, the
/// distance at the centre of the row's bounding box exceeds the collider's
/// clearance by more than the box's half diagonal. Collider distances are
/// exact signed distances, so they change by at most the distance moved,
/// and no point of the box (nor any pair midpoint, which lies in it) can
/// be closer; the per-point pass would leave the row as it is. A row that
/// is not finite goes to that pass, as before. (A hanging curtain over
/// the demo's floor: the pass was a scalar loop over every point of every
/// substep.)
pub(super) fn row_may_touch(
    row: &[f32],
    m: usize,
    species: usize,
    colliders: &[Placed],
    gap: f32,
) -> bool {
    let mut bounds = [0.0f32; 6];
    row_bounds_dispatch(row, m, species, &mut bounds);
    let (lo, hi) = (
        Vec3::from_slice(&bounds[..3]),
        Vec3::from_slice(&bounds[3..]),
    );
    if !(lo.is_finite() && hi.is_finite()) {
        return true;
    }
    let center = 0.5 * (lo + hi);
    // A little over the half diagonal and the clearance, for rounding.
    let reach = 0.5 * (hi - lo).length() * (1.0 + 1e-4) + 1e-5;
    colliders.iter().any(|placed| {
        let d = placed.bound_distance(center);
        // A distance that is NaN may touch: only a sure miss skips the row.
        d.is_nan() || d <= placed.collider.thickness_m + gap + reach
    })
}

simd_dispatch! {
    /// [`row_bounds`], vectorized 16 or 8 lanes wide where the CPU can.
    pub(super) fn row_bounds_dispatch => row_bounds(row: &[f32], m: usize, species: usize, out: &mut [f32; 6])
}

/// Lanes of the running minima and maxima in [`row_bounds`].
pub(super) const BOUNDS_LANES: usize = 16;

/// The bounding box of a row of `next` (species planes of x, y, z) into
/// `out` (`[lo; 3]` then `[hi; 3]`), skipping NaNs as `f32::min` does.
/// Lane-wise minima and maxima, reduced at the end: a running `f32::min`
/// over the row is a chain the compiler cannot vectorize, and it was a
/// tenth of a 256² session's tick over its floor.
#[inline(always)]
pub(super) fn row_bounds(row: &[f32], m: usize, species: usize, out: &mut [f32; 6]) {
    const L: usize = BOUNDS_LANES;
    // `x < lo` is false for a NaN x, so a NaN never enters the box.
    let lower = |lo: f32, x: f32| if x < lo { x } else { lo };
    let upper = |hi: f32, x: f32| if x > hi { x } else { hi };
    for c in 0..3 {
        let mut lo = [f32::INFINITY; L];
        let mut hi = [f32::NEG_INFINITY; L];
        for sp in 0..species {
            let xs = &row[(sp * 3 + c) * m..][..m];
            let mut chunks = xs.chunks_exact(L);
            for chunk in &mut chunks {
                for j in 0..L {
                    lo[j] = lower(lo[j], chunk[j]);
                    hi[j] = upper(hi[j], chunk[j]);
                }
            }
            for (j, &x) in chunks.remainder().iter().enumerate() {
                lo[j] = lower(lo[j], x);
                hi[j] = upper(hi[j], x);
            }
        }
        out[c] = lo.into_iter().fold(f32::INFINITY, lower);
        out[3 + c] = hi.into_iter().fold(f32::NEG_INFINITY, upper);
    }
}
