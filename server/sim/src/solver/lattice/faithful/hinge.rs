//! Bending, one line of weave points at a time: the vector hinges
//! `u_i = p_i − (p_{i−1} + p_{i+1})/2` of a line solved together.
//!
//! `u` is linear in the positions, so `∇u` does not depend on them and the
//! system `(J·W·Jᵀ + α̃)·Δλ = −u − α̃·λ` is the same symmetric pentadiagonal
//! matrix for each of x, y and z: hinge `i` touches points `i−1, i, i+1`
//! with weights `−½, 1, −½`, so hinges `i` and `i+1` share two points and
//! `i` and `i+2` one. It is factored as `L·D·Lᵀ` (banded, O(N)) once per
//! line and solved for three right-hand sides. (No crate solves banded
//! systems without pulling in a dense linear-algebra stack; the
//! factorisation is twenty lines.)

use rayon::prelude::*;

use super::*;

/// The hinges of lines of `len` points (the rows of the point buffer).
pub(super) struct Lines<'a> {
    pub len: usize,
    /// `α̃ = 1/(k·τ²)`.
    pub alpha: f32,
    /// 1 where the hinge centred at that point exists.
    pub present: &'a [f32],
}

impl Lines<'_> {
    /// Solve every line (in parallel) in place.
    pub fn solve(&self, pts: &mut [Vec3], w: &[f32], lam: &mut [Vec3], min_len: usize) {
        let len = self.len;
        pts.par_chunks_mut(len)
            .zip(lam.par_chunks_mut(len))
            .enumerate()
            .with_min_len(min_len)
            .for_each_init(Vec::new, |scratch, (line, (p, lam))| {
                let at = line * len..(line + 1) * len;
                solve_line(
                    p,
                    &w[at.clone()],
                    &self.present[at],
                    self.alpha,
                    lam,
                    scratch,
                );
            });
    }
}

/// One line's hinges (centred at `1..len−1`), exactly for its linear system.
fn solve_line(
    p: &mut [Vec3],
    w: &[f32],
    present: &[f32],
    alpha: f32,
    lam: &mut [Vec3],
    scratch: &mut Vec<Vec3>,
) {
    let len = p.len();
    if len < 3 {
        return;
    }
    let live = |i: usize| i >= 1 && i + 1 < len && present[i] > 0.0;
    // Per hinge i: d (pivot), l1 (L[i+1][i]), l2 (L[i+2][i]) in x, y, z of
    // one Vec3, then the right-hand side.
    scratch.clear();
    scratch.resize(2 * len, Vec3::ZERO);
    let (fac, rhs) = scratch.split_at_mut(len);
    let a = |i: usize| {
        if live(i) {
            0.25 * w[i - 1] + w[i] + 0.25 * w[i + 1] + alpha
        } else {
            1.0
        }
    };
    let b = |i: usize| {
        if live(i) && live(i + 1) {
            -0.5 * (w[i] + w[i + 1])
        } else {
            0.0
        }
    };
    let c = |i: usize| {
        if live(i) && live(i + 2) {
            0.25 * w[i + 1]
        } else {
            0.0
        }
    };
    for i in 0..len {
        let (l1m, dm) = if i >= 1 {
            (fac[i - 1].y, fac[i - 1].x)
        } else {
            (0.0, 0.0)
        };
        let (l2mm, dmm) = if i >= 2 {
            (fac[i - 2].z, fac[i - 2].x)
        } else {
            (0.0, 0.0)
        };
        let l2m = if i >= 1 { fac[i - 1].z } else { 0.0 };
        let d = a(i) - l1m * l1m * dm - l2mm * l2mm * dmm;
        let l1 = (b(i) - l2m * l1m * dm) / d;
        let l2 = c(i) / d;
        fac[i] = Vec3::new(d, l1, l2);
        rhs[i] = if live(i) {
            -(p[i] - 0.5 * (p[i - 1] + p[i + 1])) - alpha * lam[i]
        } else {
            Vec3::ZERO
        };
    }
    // L·y = r, forward.
    for i in 0..len {
        let mut y = rhs[i];
        if i >= 1 {
            y -= fac[i - 1].y * rhs[i - 1];
        }
        if i >= 2 {
            y -= fac[i - 2].z * rhs[i - 2];
        }
        rhs[i] = y;
    }
    // D·Lᵀ·Δλ = y, backward.
    for i in (0..len).rev() {
        let mut x = rhs[i] / fac[i].x;
        if i + 1 < len {
            x -= fac[i].y * rhs[i + 1];
        }
        if i + 2 < len {
            x -= fac[i].z * rhs[i + 2];
        }
        rhs[i] = x;
    }
    for i in 1..len - 1 {
        let dl = rhs[i];
        if !live(i) || dl == Vec3::ZERO {
            continue;
        }
        lam[i] += dl;
        move_by(p, w, i, dl);
    }
}

/// `p += W·∇uᵢᵀ·dl`.
fn move_by(p: &mut [Vec3], w: &[f32], i: usize, dl: Vec3) {
    p[i - 1] -= (0.5 * w[i - 1]) * dl;
    p[i] += w[i] * dl;
    p[i + 1] -= (0.5 * w[i + 1]) * dl;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bent line of free points, solved once with stiff hinges: every
    /// hinge straight (u = 0) at once, which one-by-one projection needs
    /// many sweeps for; the centre of mass does not move.
    #[test]
    fn one_solve_straightens_a_whole_line() {
        let n = 30;
        let mut p: Vec<Vec3> = (0..n)
            .map(|i| {
                let x = i as f32 * 0.01;
                Vec3::new(x, (x * 20.0).sin() * 0.01, 0.0)
            })
            .collect();
        let before: Vec3 = p.iter().sum::<Vec3>() / n as f32;
        let w = vec![1e4f32; n];
        let present = vec![1.0f32; n];
        let mut lam = vec![Vec3::ZERO; n];
        solve_line(&mut p, &w, &present, 1e-6, &mut lam, &mut Vec::new());
        for i in 1..n - 1 {
            let u = p[i] - 0.5 * (p[i - 1] + p[i + 1]);
            assert!(u.length() < 1e-6, "hinge {i}: {u}");
        }
        let after: Vec3 = p.iter().sum::<Vec3>() / n as f32;
        assert!((after - before).length() < 1e-6, "{before} → {after}");
    }
}
