//! The interlace as a constraint (pair model): the warp particle held at
//! the signed crimp offset `L0·n̂` from the weft one, at the material's real
//! contact stiffness `α0` times the point's class multiplier across the
//! fabric and `slide` times that along it, as the capped solver's spring
//! (`lattice/interlace.rs`) does with a capped stiffness. Capped, the
//! interlace is the one soft link left between the two lattices: a warp
//! column hung from a weft yarn slid centimetres down it. Each pair is its
//! own constraint, so rows run in parallel and each pair is solved exactly:
//! first across (along `n̂`), then along the fabric.

use rayon::prelude::*;

use super::*;

impl Lattice {
    /// One iteration over every pair of `next`; `alpha` is `1/(α0·τ²)`.
    pub(super) fn interlace_constraints(
        &mut self,
        f: &mut FaithfulScratch,
        alpha: f32,
        slide: f32,
    ) {
        let Some(g) = self.group_of(GroupKind::Interlace) else {
            return;
        };
        let d = self.dims;
        let m = d.m;
        let normals = self.interlace_normal_field(&self.next);
        let (stat, stat_row) = (&self.link_static, self.static_row_len());
        let w = &f.w_aug;
        let min_len = self.min_len();
        self.next
            .par_chunks_mut(d.row_len())
            .zip(f.lam_interlace.par_chunks_mut(m))
            .enumerate()
            .with_min_len(min_len)
            .for_each(|(t, (row, lam))| {
                let st = &stat[t * stat_row + g * 2 * m..][..2 * m];
                let (rest, gain) = st.split_at(m);
                let at = |row: &[f32], sp: usize, s: usize| {
                    Vec3::new(
                        row[(sp * 3) * m + s],
                        row[(sp * 3 + 1) * m + s],
                        row[(sp * 3 + 2) * m + s],
                    )
                };
                let put = |row: &mut [f32], sp: usize, s: usize, p: Vec3| {
                    for (c, v) in p.to_array().into_iter().enumerate() {
                        row[(sp * 3 + c) * m + s] = v;
                    }
                };
                for s in 0..m {
                    let (wa, wb) = (w[d.scalar(s, t, 0)], w[d.scalar(s, t, 1)]);
                    if gain[s] <= 0.0 || wa + wb == 0.0 {
                        continue;
                    }
                    let n = normals[t * m + s];
                    let (mut a, mut b) = (at(row, 0, s), at(row, 1, s));
                    let across = alpha / gain[s];
                    let c = (b - a).dot(n) - rest[s];
                    let dl = (-c - across * lam[s].w) / (wa + wb + across);
                    lam[s].w += dl;
                    a -= (wa * dl) * n;
                    b += (wb * dl) * n;
                    if slide > 0.0 {
                        let along = across / slide;
                        let dv = b - a;
                        let ct = dv - dv.dot(n) * n;
                        let dl = (-ct - along * lam[s].truncate()) / (wa + wb + along);
                        let l = lam[s].truncate() + dl;
                        lam[s] = l.extend(lam[s].w);
                        a -= wa * dl;
                        b += wb * dl;
                    }
                    put(row, 0, s, a);
                    put(row, 1, s, b);
                }
            });
    }
}
