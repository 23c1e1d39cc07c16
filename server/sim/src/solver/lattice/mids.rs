//! The pair midpoints (mirrors `shaders/mids.wgsl`): where the interlace and aerodynamic forces act.

use glam::Vec3;
use rayon::prelude::*;

use super::*;

impl Lattice {
    /// Pass 0: pair midpoints and their motion, and the wind grid.
    pub(super) fn compute_mids(&mut self, ctx: &StepCtx) {
        let dims = self.dims;
        let m = dims.m;
        let (pos, prev) = (&self.pos, &self.prev);
        let min_len = self.min_len();
        self.mids
            .par_chunks_mut(6 * m)
            .with_min_len(min_len)
            .enumerate()
            .for_each(|(t, row)| mid_row_dispatch(dims, pos, prev, t, row));
        // The wind field varies over eddies (tens of centimetres), not over
        // yarns: sample it on a coarse grid and interpolate per cell, instead
        // of evaluating its sines at every cell.
        self.wind_grid.clear();
        if ctx.air_density > 0.0 && ctx.wind.velocity != Vec3::ZERO {
            let (gm, gn) = (wind_grid_len(m), wind_grid_len(dims.n));
            for j in 0..gn {
                for i in 0..gm {
                    let (s, t) = ((i * WIND_GRID).min(m - 1), (j * WIND_GRID).min(dims.n - 1));
                    let row = &self.mids[t * 6 * m..];
                    let p = Vec3::new(row[s], row[m + s], row[2 * m + s]);
                    self.wind_grid.push(ctx.wind.at(p, ctx.time_s));
                }
            }
        }
        self.interpolate_wind_rows();
    }
}

simd_dispatch! {
    /// [`mid_row`], vectorized 16 or 8 lanes wide where the CPU can.
    pub(super) fn mid_row_dispatch => mid_row(dims: Dims, pos: &[f32], prev: &[f32], t: usize, row: &mut [f32])
}

/// Row `t` of [`Lattice::mids`]: the pair midpoints' x, y, z, then their
/// motion over the last substep (the particle itself in the single model).
#[inline(always)]
pub(super) fn mid_row(dims: Dims, pos: &[f32], prev: &[f32], t: usize, row: &mut [f32]) {
    let m = dims.m;
    for c in 0..3 {
        let (p_out, rest) = row[c * m..].split_at_mut(m);
        let (p_out, d_out) = (&mut p_out[..m], &mut rest[2 * m..3 * m]);
        let p0 = &pos[dims.at(t, 0, c)..][..m];
        let q0 = &prev[dims.at(t, 0, c)..][..m];
        if dims.species == 2 {
            let p1 = &pos[dims.at(t, 1, c)..][..m];
            let q1 = &prev[dims.at(t, 1, c)..][..m];
            for i in 0..m {
                p_out[i] = 0.5 * (p0[i] + p1[i]);
                d_out[i] = 0.5 * ((p0[i] - q0[i]) + (p1[i] - q1[i]));
            }
        } else {
            for i in 0..m {
                p_out[i] = p0[i];
                d_out[i] = p0[i] - q0[i];
            }
        }
    }
}
