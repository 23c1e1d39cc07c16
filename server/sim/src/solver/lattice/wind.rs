//! Wind on a coarse grid and the aerodynamic force of every cell (mirrors `shaders/wind.wgsl`).

use super::*;

impl Lattice {
    /// Fill [`Lattice::wind_rows`] from the wind grid: the weft-wise half of
    /// the bilinear interpolation, done once per grid row instead of once per
    /// row of cells ([`WIND_GRID`] times fewer scalar gathers; the per-row
    /// half left to [`aero_row`] is a plain blend that vectorises). Same
    /// arithmetic, in the same order, as interpolating at each cell.
    pub(super) fn interpolate_wind_rows(&mut self) {
        self.wind_rows.clear();
        let cells = self.dims.m - 1;
        if self.wind_grid.is_empty() || cells == 0 {
            return;
        }
        let m = self.dims.m;
        let gm = wind_grid_len(m);
        let gn = self.wind_grid.len() / gm;
        self.wind_rows.resize(gn * 3 * cells, 0.0);
        for (j, out) in self.wind_rows.chunks_exact_mut(3 * cells).enumerate() {
            let grid_row = &self.wind_grid[j * gm..(j + 1) * gm];
            let at = |i: usize| grid_row[i.min(gm - 1)];
            for s in 0..cells {
                let (gi, fi) = grid_cell((s as f32 + 0.5) / WIND_GRID as f32, gm);
                let air = at(gi).lerp(at(gi + 1), fi);
                (out[s], out[cells + s], out[2 * cells + s]) = (air.x, air.y, air.z);
            }
        }
    }
}

simd_dispatch! {
    /// [`aero_row`], AVX2 where available.
    pub(super) fn aero_row_dispatch => aero_row(dims: Dims, upper: &[f32], lower: &[f32], t: usize, cell_gain: &[f32], wind_rows: &[f32], out: &mut [f32], scratch: &mut [f32], ctx: &StepCtx, inv_tau: f32)
}

/// Weave points between samples of the wind grid.
pub(crate) const WIND_GRID: usize = 8;

pub(super) fn wind_grid_len(points: usize) -> usize {
    (points - 1).div_ceil(WIND_GRID) + 1
}

/// Aerodynamic force on each cell `(s,t)`–`(s+1,t+1)` of row `t`: drag along
/// the cell normal `½ρ·C_d·A·(u·n̂)|u·n̂|` and lift `½ρ·C_l·A·|u|²·cosθ·sinθ`
/// across the flow, `u` the air velocity relative to the cell. Torn cells feel
/// none. `upper`/`lower` are the midpoint rows `t` and `t + 1`. The wind is
/// interpolated from the grid into `scratch` first, then one plain loop over
/// the cells does the rest, so it vectorises.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn aero_row(
    dims: Dims,
    upper: &[f32],
    lower: &[f32],
    t: usize,
    cell_gain: &[f32],
    wind_rows: &[f32],
    out: &mut [f32],
    scratch: &mut [f32],
    ctx: &StepCtx,
    inv_tau: f32,
) {
    let m = dims.m;
    let cells = m - 1;
    let (ax, rest_scratch) = scratch[..3 * m].split_at_mut(m);
    let (ay, az) = rest_scratch.split_at_mut(m);
    if wind_rows.is_empty() {
        ax.fill(0.0);
        ay.fill(0.0);
        az.fill(0.0);
    } else {
        // Blend the two interpolated grid rows around this row of cells
        // (`Vec3::lerp`'s arithmetic: a·(1 − f) + b·f).
        let gn = wind_rows.len() / (3 * cells);
        let (gj, fj) = grid_cell((t as f32 + 0.5) / WIND_GRID as f32, gn);
        let grid_row = |j: usize| &wind_rows[j.min(gn - 1) * 3 * cells..][..3 * cells];
        let (top, bottom) = (grid_row(gj), grid_row(gj + 1));
        for (c, a) in [&mut *ax, &mut *ay, &mut *az].into_iter().enumerate() {
            let (top, bottom) = (&top[c * cells..][..cells], &bottom[c * cells..][..cells]);
            for s in 0..cells {
                a[s] = top[s] * (1.0 - fj) + bottom[s] * fj;
            }
        }
    }
    let half_rho = 0.5 * ctx.air_density;
    let (drag, lift) = (half_rho * ctx.drag, half_rho * ctx.lift);
    fn span(row: &[f32], m: usize, c: usize, shift: usize) -> &[f32] {
        &row[c * m + shift..c * m + shift + m - 1]
    }
    let comp = |row, c, shift| span(row, m, c, shift);
    let (ux0, uy0, uz0) = (comp(upper, 0, 0), comp(upper, 1, 0), comp(upper, 2, 0));
    let (ux1, uy1, uz1) = (comp(upper, 0, 1), comp(upper, 1, 1), comp(upper, 2, 1));
    let (lx0, ly0, lz0) = (comp(lower, 0, 0), comp(lower, 1, 0), comp(lower, 2, 0));
    let (lx1, ly1, lz1) = (comp(lower, 0, 1), comp(lower, 1, 1), comp(lower, 2, 1));
    let (uvx0, uvy0, uvz0) = (comp(upper, 3, 0), comp(upper, 4, 0), comp(upper, 5, 0));
    let (uvx1, uvy1, uvz1) = (comp(upper, 3, 1), comp(upper, 4, 1), comp(upper, 5, 1));
    let (lvx0, lvy0, lvz0) = (comp(lower, 3, 0), comp(lower, 4, 0), comp(lower, 5, 0));
    let (lvx1, lvy1, lvz1) = (comp(lower, 3, 1), comp(lower, 4, 1), comp(lower, 5, 1));
    let (fx, rest_out) = out[..3 * m].split_at_mut(m);
    let (fy, fz) = rest_out.split_at_mut(m);
    let (fx, fy, fz) = (&mut fx[..cells], &mut fy[..cells], &mut fz[..cells]);
    let (ax, ay, az) = (&ax[..cells], &ay[..cells], &az[..cells]);
    let cell_gain = &cell_gain[..cells];
    let quarter = 0.25 * inv_tau;
    for s in 0..cells {
        let g = cell_gain[s];
        // Area vector ½ (p11 − p00) × (p01 − p10).
        let (d1x, d1y, d1z) = (lx1[s] - ux0[s], ly1[s] - uy0[s], lz1[s] - uz0[s]);
        let (d2x, d2y, d2z) = (lx0[s] - ux1[s], ly0[s] - uy1[s], lz0[s] - uz1[s]);
        let (avx, avy, avz) = (
            0.5 * (d1y * d2z - d1z * d2y),
            0.5 * (d1z * d2x - d1x * d2z),
            0.5 * (d1x * d2y - d1y * d2x),
        );
        let area = (avx * avx + avy * avy + avz * avz).sqrt();
        let inv_area = if area > 0.0 { 1.0 / area } else { 0.0 };
        let (nx, ny, nz) = (avx * inv_area, avy * inv_area, avz * inv_area);
        // Air velocity relative to the cell's mean velocity.
        let vx = ax[s] - (uvx0[s] + uvx1[s] + lvx0[s] + lvx1[s]) * quarter;
        let vy = ay[s] - (uvy0[s] + uvy1[s] + lvy0[s] + lvy1[s]) * quarter;
        let vz = az[s] - (uvz0[s] + uvz1[s] + lvz0[s] + lvz1[s]) * quarter;
        let un = vx * nx + vy * ny + vz * nz;
        let speed2 = vx * vx + vy * vy + vz * vz;
        let inv_speed = if speed2 > 1e-12 {
            1.0 / speed2.sqrt()
        } else {
            0.0
        };
        let cos = un * inv_speed;
        // Drag along n̂; lift along n̂ − (n̂·û)û, which has length sinθ.
        let fd = drag * area * un * un.abs();
        let fl = lift * area * speed2 * cos;
        let k = g * (fd + fl);
        let ku = g * fl * cos * inv_speed;
        fx[s] = k * nx - ku * vx;
        fy[s] = k * ny - ku * vy;
        fz[s] = k * nz - ku * vz;
    }
}

/// A grid coordinate's cell index and fraction, clamped to `len` samples.
pub(super) fn grid_cell(x: f32, len: usize) -> (usize, f32) {
    let x = x.clamp(0.0, (len - 1) as f32);
    let i = x.floor();
    (i as usize, x - i)
}
