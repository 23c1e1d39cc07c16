//! Stretch, one yarn at a time: each weft yarn (a row of weft particles)
//! and each warp yarn (a column of warp particles) solved directly.

use rayon::prelude::*;

use super::*;

impl Lattice {
    /// Every weft yarn's stretch, solved directly along its row.
    pub(super) fn weft_yarns(&mut self, f: &mut FaithfulScratch, alpha: f32) {
        let d = self.dims;
        let m = d.m;
        let inv_mass = &f.w_aug;
        let (rest, gain) = (&f.weft_rest, &f.weft_gain);
        let min_len = self.min_len();
        self.next
            .par_chunks_mut(d.row_len())
            .zip(f.lam_yarn[0].par_chunks_mut(m))
            .enumerate()
            .with_min_len(min_len)
            .for_each_init(Vec::new, |scratch, (t, (row, lam))| {
                let (x, rest_row) = row[..3 * m].split_at_mut(m);
                let (y, z) = rest_row.split_at_mut(m);
                let w = &inv_mass[d.scalar(0, t, 0)..][..m];
                let line = t * m..(t + 1) * m;
                solve_yarn(
                    [x, y, z],
                    w,
                    &rest[line.clone()],
                    &gain[line],
                    alpha,
                    lam,
                    scratch,
                );
            });
    }

    /// Every warp yarn's stretch, solved directly down its column (on a
    /// column-major copy of the warp particles).
    pub(super) fn warp_yarns(&mut self, f: &mut FaithfulScratch, alpha: f32) {
        let d = self.dims;
        let (m, n, sp) = (d.m, d.n, self.warp_species());
        for (c, col) in f.col.iter_mut().enumerate() {
            col.resize(m * n, 0.0);
            for t in 0..n {
                let row = &self.next[d.at(t, sp, c)..][..m];
                for (s, &v) in row.iter().enumerate() {
                    col[s * n + t] = v;
                }
            }
        }
        f.col_w.resize(m * n, 0.0);
        for t in 0..n {
            for s in 0..m {
                f.col_w[s * n + t] = f.w_aug[d.scalar(s, t, sp)];
            }
        }
        let [cx, cy, cz] = &mut f.col;
        let (rest, gain, w) = (&f.warp_rest, &f.warp_gain, &f.col_w);
        let min_len = self.min_len();
        cx.par_chunks_mut(n)
            .zip(cy.par_chunks_mut(n))
            .zip(cz.par_chunks_mut(n))
            .zip(f.lam_yarn[1].par_chunks_mut(n))
            .enumerate()
            .with_min_len(min_len)
            .for_each_init(Vec::new, |scratch, (s, (((x, y), z), lam))| {
                let line = s * n..(s + 1) * n;
                solve_yarn(
                    [x, y, z],
                    &w[line.clone()],
                    &rest[line.clone()],
                    &gain[line],
                    alpha,
                    lam,
                    scratch,
                );
            });
        for (c, col) in f.col.iter().enumerate() {
            for t in 0..n {
                let at = d.at(t, sp, c);
                for s in 0..m {
                    self.next[at + s] = col[s * n + t];
                }
            }
        }
    }
}

/// One yarn's stretch links, solved together: the links `i` (particles `i`
/// and `i+1`) with `gain[i] > 0`, linearised at the current positions,
/// `(J·W̃·Jᵀ + α̃)·Δλ = −C − α̃·λ` by the Thomas algorithm (the matrix is
/// symmetric positive definite and tridiagonal), then `x += W̃·Jᵀ·Δλ`.
/// `rest`, `gain` and `lam` hold a value per particle (the last unused).
///
/// `W̃` is the augmented inverse mass of [`Lattice::augment_masses`].
fn solve_yarn(
    [x, y, z]: [&mut [f32]; 3],
    w: &[f32],
    rest: &[f32],
    gain: &[f32],
    alpha: f32,
    lam: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    let count = x.len();
    let links = count - 1;
    // Per link: direction (3), constraint, diagonal, off-diagonal to the
    // next link, and the forward sweep's two coefficients.
    const F: usize = 8;
    scratch.resize(links * F, 0.0);
    let sc = scratch.as_mut_slice();
    let link = |x: &[f32], y: &[f32], z: &[f32], i: usize| {
        Vec3::new(x[i + 1] - x[i], y[i + 1] - y[i], z[i + 1] - z[i])
    };
    let live = |i: usize, len: f32| gain[i] > 0.0 && len > 1e-12 && w[i] + w[i + 1] > 0.0;
    let shift = |x: &mut [f32], y: &mut [f32], z: &mut [f32], i: usize, v: Vec3| {
        let (a, b) = (-w[i] * v, w[i + 1] * v);
        x[i] += a.x;
        y[i] += a.y;
        z[i] += a.z;
        x[i + 1] += b.x;
        y[i + 1] += b.y;
        z[i + 1] += b.z;
    };
    for i in 0..links {
        let d = link(x, y, z, i);
        let len = d.length();
        let o = i * F;
        let n = if live(i, len) { d / len } else { Vec3::ZERO };
        sc[o..o + 3].copy_from_slice(&n.to_array());
        sc[o + 3] = if live(i, len) {
            -(len - rest[i]) - alpha * lam[i]
        } else {
            0.0
        };
    }
    for i in 0..links {
        let o = i * F;
        let live = sc[o..o + 3] != [0.0; 3];
        sc[o + 4] = if live { w[i] + w[i + 1] + alpha } else { 1.0 };
        sc[o + 5] = if i + 1 < links {
            let (a, b) = (
                Vec3::from_slice(&sc[o..o + 3]),
                Vec3::from_slice(&sc[o + F..o + F + 3]),
            );
            -w[i + 1] * a.dot(b)
        } else {
            0.0
        };
    }
    // Δλ into slot 3, then the moves.
    solve_tridiagonal(
        sc,
        F,
        links,
        Slots {
            diag: 4,
            off: 5,
            rhs: 3,
            sweep: 6,
        },
    );
    for (i, lam) in lam.iter_mut().enumerate().take(links) {
        let o = i * F;
        let dl = sc[o + 3];
        if dl != 0.0 {
            *lam += dl;
            shift(x, y, z, i, Vec3::from_slice(&sc[o..o + 3]) * dl);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A yarn pinned at both ends and drawn 2 % longer (a 10 mm cotton
    /// yarn's real stiffness and mass at 480 substeps/s): repeated solves
    /// (as substeps do, with no motion in between) settle every link at the
    /// same strain, the 2 % the ends impose, and leave the pins where they
    /// are.
    #[test]
    fn direct_solves_stretch_a_drawn_yarn_evenly() {
        let n = 21;
        let l = 0.01f32;
        let mut x: Vec<f32> = (0..n).map(|i| i as f32 * l).collect();
        x[n - 1] = 1.02 * (n - 1) as f32 * l;
        let (mut y, mut z) = (vec![0.0f32; n], vec![0.0f32; n]);
        let mut w = vec![8.3e4f32; n];
        w[0] = 0.0;
        w[n - 1] = 0.0;
        let (rest, gain) = (vec![l; n], vec![1.0f32; n]);
        let mut scratch = Vec::new();
        for _ in 0..30 {
            let mut lam = vec![0.0f32; n];
            solve_yarn(
                [&mut x, &mut y, &mut z],
                &w,
                &rest,
                &gain,
                21.0,
                &mut lam,
                &mut scratch,
            );
        }
        for i in 0..n - 1 {
            let strain = (x[i + 1] - x[i]) / l - 1.0;
            assert!((strain - 0.02).abs() < 2e-4, "link {i}: {strain}");
        }
        assert_eq!((x[0], x[n - 1]), (0.0, 1.02 * (n - 1) as f32 * l));
    }
}
