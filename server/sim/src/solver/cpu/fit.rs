//! A garment's fit map ([`crate::fit::FitMap`]) from the solver's state.

use super::CpuSolver;
use crate::fit::{CONTACT_M, FitMap, GAP_REACH_M, Mean};
use crate::scene::Scene;

impl CpuSolver {
    /// The fit map now, gaps to `scene`'s colliders.
    pub fn fit(&self, scene: &Scene) -> FitMap {
        let dims = self.dims();
        let (m, n) = (dims.m, dims.n);
        let points = self.lattice.points_of(&self.lattice.pos);
        let [ls, lt] = [self.spec.warp_spacing_m, self.spec.weft_spacing_m];
        let diagonal = (ls * ls + lt * lt).sqrt();
        let (mut weft, mut warp, mut bias) = (Mean::new(m * n), Mean::new(m * n), Mean::new(m * n));
        let strain = |a: usize, b: usize, rest: f32| points[a].distance(points[b]) / rest - 1.0;
        for t in 0..n {
            for s in 0..m {
                let i = t * m + s;
                if self.conn.weft(s, t) {
                    weft.add(i, i + 1, strain(i, i + 1, ls));
                }
                if self.conn.warp(s, t) {
                    warp.add(i, i + m, strain(i, i + m, lt));
                }
                if s + 1 < m && t + 1 < n && self.conn.cell_intact(s, t) {
                    bias.add(i, i + m + 1, strain(i, i + m + 1, diagonal));
                    bias.add(i + 1, i + m, strain(i + 1, i + m, diagonal));
                }
            }
        }
        let absent = |i: usize| self.lattice.absent.get(i).copied().unwrap_or(false);
        let nearest = |p: glam::Vec3| {
            (scene.colliders.iter())
                .map(|c| {
                    let (d, normal) = c.distance_within(p, GAP_REACH_M);
                    (d - c.thickness_m, normal)
                })
                .fold((GAP_REACH_M, glam::Vec3::ZERO), |a, b| {
                    if b.0 < a.0 { b } else { a }
                })
        };
        let near: Vec<(f32, glam::Vec3)> = points.iter().map(|&p| nearest(p)).collect();
        let gap_m: Vec<f32> = (0..m * n)
            .map(|i| if absent(i) { 0.0 } else { near[i].0 })
            .collect();
        let strain_weft = weft.finish();
        let strain_warp = warp.finish();
        // Where it touches, the body holds the cloth's tension round its
        // curve (a membrane's equilibrium): p = −Σ T·κ over both yarn
        // directions, T the tension (tensile stiffness × strain) and κ the
        // curvature along the yarn toward the body's outward normal.
        let mat = &self.spec.material;
        let pressure_pa = (0..m * n)
            .map(|i| {
                let (s, t) = (i % m, i / m);
                let (gap, out) = near[i];
                if absent(i) || gap > CONTACT_M || out == glam::Vec3::ZERO {
                    return 0.0;
                }
                // Over the chords as they are (stretched), not at rest.
                let bend = |a: Option<usize>, b: Option<usize>| match (a, b) {
                    (Some(a), Some(b)) => {
                        let chords = points[a].distance(points[i]) * points[b].distance(points[i]);
                        (points[a] + points[b] - 2.0 * points[i]).dot(out) / chords.max(1e-12)
                    }
                    _ => 0.0,
                };
                let across =
                    (s > 0 && s + 1 < m && self.conn.weft(s - 1, t) && self.conn.weft(s, t))
                        .then_some((i - 1, i + 1));
                let down = (t > 0 && t + 1 < n && self.conn.warp(s, t - 1) && self.conn.warp(s, t))
                    .then_some((i - m, i + m));
                let k_weft = bend(across.map(|a| a.0), across.map(|a| a.1));
                let k_warp = bend(down.map(|d| d.0), down.map(|d| d.1));
                let tension = |k: f32, e: f32| k * e.max(0.0);
                let p = -(tension(mat.weft.tensile_stiffness_n_per_m, strain_weft[i]) * k_weft
                    + tension(mat.warp.tensile_stiffness_n_per_m, strain_warp[i]) * k_warp);
                p.max(0.0)
            })
            .collect();
        FitMap {
            m,
            n,
            strain_warp,
            strain_weft,
            strain_bias: bias.finish(),
            pressure_pa,
            gap_m,
        }
    }
}
