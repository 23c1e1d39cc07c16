//! Shear, one row of cells at a time: `C = (|d₁|² − |d₂|²)/(4A)` per cell,
//! `d₁ = p(s+1,t+1) − p(s,t)` and `d₂ = p(s,t+1) − p(s+1,t)` its diagonals
//! and `A` its rest area. `|d₁|² − |d₂|² = 4·e_s·e_t` for the cell's mean
//! edge vectors, so `C = sin γ·(|e_s||e_t|/A)`: the sine of the shear angle
//! while the yarns keep their length, zero for any rectangle. The energy
//! `½·G·A·C²` is the continuum's `½·G·A·γ²`.
//!
//! Neighbouring cells of a row share two corners, so a row's linearised
//! system is tridiagonal and solved exactly (Thomas algorithm); rows of
//! one parity share no points and run in parallel.

use rayon::prelude::*;

use super::*;

/// The cells of a lattice `m` points wide.
pub(super) struct CellRows {
    pub m: usize,
    /// Rest area of a cell, m².
    pub area: f32,
    /// `α̃ = 1/(G·A·τ²)`.
    pub alpha: f32,
}

impl CellRows {
    /// Solve every cell row `t ≡ parity (mod 2)` in place.
    pub fn solve(
        &self,
        pts: &mut [Vec3],
        w: &[f32],
        present: &[f32],
        lam: &mut [f32],
        parity: usize,
        min_len: usize,
    ) {
        let m = self.m;
        let skip = parity * m;
        pts[skip..]
            .par_chunks_mut(2 * m)
            .zip(lam[skip..].par_chunks_mut(2 * m))
            .enumerate()
            .with_min_len(min_len)
            .for_each_init(Vec::new, |scratch, (k, (rows, lam))| {
                if rows.len() < 2 * m {
                    return; // the last row of points has no cells
                }
                let t = 2 * k + parity;
                let at = t * m..(t + 2) * m;
                self.solve_row(rows, &w[at], &present[t * m..(t + 1) * m], lam, scratch);
            });
    }

    /// One row of cells: `rows` holds its two rows of points, `w` theirs.
    fn solve_row(
        &self,
        rows: &mut [Vec3],
        w: &[f32],
        present: &[f32],
        lam: &mut [f32],
        scratch: &mut Vec<f32>,
    ) {
        let m = self.m;
        let cells = m - 1;
        let inv = 1.0 / (2.0 * self.area);
        // Corners of cell s: a (s,t), b (s+1,t), c (s,t+1), d (s+1,t+1).
        let corners = |s: usize| (s, s + 1, m + s, m + s + 1);
        // Per cell: ∇ along d₁ and d₂ (already / 2A), diagonal, off-diagonal
        // to the next cell, right-hand side, sweep coefficients.
        const F: usize = 11;
        scratch.clear();
        scratch.resize(cells * F, 0.0);
        let sc = scratch.as_mut_slice();
        for s in 0..cells {
            let (a, b, c, d) = corners(s);
            let o = s * F;
            let live = present[s] > 0.0 && w[a] + w[b] + w[c] + w[d] > 0.0;
            if !live {
                sc[o + 6] = 1.0;
                continue;
            }
            let (d1, d2) = (rows[d] - rows[a], rows[c] - rows[b]);
            let (g1, g2) = (d1 * inv, d2 * inv);
            sc[o..o + 3].copy_from_slice(&g1.to_array());
            sc[o + 3..o + 6].copy_from_slice(&g2.to_array());
            let cons = (d1.length_squared() - d2.length_squared()) * 0.5 * inv;
            sc[o + 6] = (w[a] + w[d]) * g1.length_squared()
                + (w[b] + w[c]) * g2.length_squared()
                + self.alpha;
            sc[o + 8] = -cons - self.alpha * lam[s];
        }
        for s in 0..cells.saturating_sub(1) {
            let (o, q) = (s * F, (s + 1) * F);
            let g1 = Vec3::from_slice(&sc[o..o + 3]);
            let g2 = Vec3::from_slice(&sc[o + 3..o + 6]);
            let h1 = Vec3::from_slice(&sc[q..q + 3]);
            let h2 = Vec3::from_slice(&sc[q + 3..q + 6]);
            // Shared corners: this cell's b is the next one's a, its d the
            // next one's c (∇ of a is −g1, of b +g2, of c −g2, of d +g1).
            let (_, b, _, d) = corners(s);
            sc[o + 7] = -w[b] * g2.dot(h1) - w[d] * g1.dot(h2);
        }
        solve_tridiagonal(
            sc,
            F,
            cells,
            Slots {
                diag: 6,
                off: 7,
                rhs: 8,
                sweep: 9,
            },
        );
        for s in 0..cells {
            let o = s * F;
            let dl = sc[o + 8];
            if dl == 0.0 || present[s] == 0.0 {
                continue;
            }
            lam[s] += dl;
            let g1 = Vec3::from_slice(&sc[o..o + 3]) * dl;
            let g2 = Vec3::from_slice(&sc[o + 3..o + 6]) * dl;
            let (a, b, c, d) = corners(s);
            rows[a] -= w[a] * g1;
            rows[d] += w[d] * g1;
            rows[b] += w[b] * g2;
            rows[c] -= w[c] * g2;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sheared row of stiff cells comes back square in one solve, its
    /// yarns' lengths (the edges) left as they were.
    #[test]
    fn one_solve_unshears_a_row() {
        let m = 12;
        let l = 0.01;
        let gamma = 0.2f32;
        let mut rows: Vec<Vec3> = (0..2 * m)
            .map(|i| {
                let (s, t) = (i % m, i / m);
                Vec3::new(
                    s as f32 * l + t as f32 * l * gamma.sin(),
                    t as f32 * l * gamma.cos(),
                    0.0,
                )
            })
            .collect();
        let w = vec![1e4f32; 2 * m];
        let present = vec![1.0f32; m];
        let mut lam = vec![0.0f32; m];
        let cells = CellRows {
            m,
            area: l * l,
            alpha: 1e-6,
        };
        let c_of = |r: &[Vec3], s: usize| {
            let d1 = r[m + s + 1] - r[s];
            let d2 = r[m + s] - r[s + 1];
            (d1.length_squared() - d2.length_squared()) / (4.0 * l * l)
        };
        assert!(c_of(&rows, 3) > 0.15);
        cells.solve_row(&mut rows, &w, &present, &mut lam, &mut Vec::new());
        for s in 0..m - 1 {
            // Linearised: one solve leaves the quadratic remainder.
            assert!(c_of(&rows, s).abs() < 0.02, "cell {s}: {}", c_of(&rows, s));
        }
    }
}
