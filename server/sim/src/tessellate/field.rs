//! Per-frame fields every unit reads: pair midpoints and smooth normals.

use glam::Vec3;

use super::*;

/// Per-frame fields every unit reads, kept to reuse their allocations.
#[derive(Default)]
pub(super) struct Field {
    /// Pair midpoints, row-major.
    pub(super) mids: Vec<Vec3>,
    /// Per cell: the face vectors of its two triangles (zero where torn).
    pub(super) faces: Vec<[Vec3; 2]>,
    /// Per weave point: the area-weighted normal of the intact cells around it.
    pub(super) normals: Vec<Vec3>,
    /// Per particle: the length of its yarn's intact links before it
    /// (weft yarns along `s`, warp yarns along `t`); only with fibers.
    pub(super) weft_arc: Vec<f32>,
    pub(super) warp_arc: Vec<f32>,
}

impl Field {
    /// Midpoints, cell faces and per-point normals.
    pub(super) fn normal_field(&mut self, fabric: &FabricView) {
        use rayon::prelude::*;
        let (m, n) = (fabric.m(), fabric.n());
        let (c, p) = (fabric.connectivity, fabric.particles);
        self.mids.resize(m * n, Vec3::ZERO);
        self.mids
            .par_chunks_mut(m)
            .enumerate()
            .for_each(|(t, row)| {
                for (s, out) in row.iter_mut().enumerate() {
                    *out = p.point(s, t);
                }
            });
        let mids = &self.mids;
        let cells = (m - 1) * (n - 1);
        self.faces.resize(cells, [Vec3::ZERO; 2]);
        if m > 1 {
            self.faces
                .par_chunks_mut(m - 1)
                .enumerate()
                .for_each(|(t, row)| {
                    for (s, out) in row.iter_mut().enumerate() {
                        *out = if c.cell_intact(s, t) {
                            let [a, b, cc, d] = [
                                mids[t * m + s],
                                mids[t * m + s + 1],
                                mids[(t + 1) * m + s + 1],
                                mids[(t + 1) * m + s],
                            ];
                            [(b - a).cross(cc - a), (cc - a).cross(d - a)]
                        } else {
                            [Vec3::ZERO; 2]
                        };
                    }
                });
        }
        let faces = &self.faces;
        self.normals.resize(m * n, Vec3::ZERO);
        self.normals
            .par_chunks_mut(m)
            .enumerate()
            .for_each(|(t, row)| {
                let face = |cs: usize, ct: usize| faces[ct * (m - 1) + cs];
                for (s, out) in row.iter_mut().enumerate() {
                    let mut sum = Vec3::ZERO;
                    // The point is corner a of cell (s,t): both triangles; b of
                    // (s−1,t): the first; c of (s−1,t−1): both; d of (s,t−1): the second.
                    if s + 1 < m && t + 1 < n {
                        let f = face(s, t);
                        sum += f[0] + f[1];
                    }
                    if s > 0 && t + 1 < n {
                        sum += face(s - 1, t)[0];
                    }
                    if s > 0 && t > 0 {
                        let f = face(s - 1, t - 1);
                        sum += f[0] + f[1];
                    }
                    if s + 1 < m && t > 0 {
                        sum += face(s, t - 1)[1];
                    }
                    *out = sum.try_normalize().unwrap_or_else(|| fabric.normal(s, t));
                }
            });
    }

    /// The fields a plan reads: midpoints and normals unless it is all
    /// ribbons, arc lengths only with fibers.
    pub(super) fn compute(&mut self, fabric: &FabricView, normals: bool, arcs: bool) {
        use rayon::prelude::*;
        let (m, n) = (fabric.m(), fabric.n());
        let c = fabric.connectivity;
        if normals {
            self.normal_field(fabric);
        }
        if !arcs {
            return;
        }
        self.weft_arc.resize(m * n, 0.0);
        self.weft_arc
            .par_chunks_mut(m)
            .enumerate()
            .for_each(|(t, row)| {
                let mut length = 0.0;
                for (s, out) in row.iter_mut().enumerate() {
                    *out = length;
                    if c.weft(s, t) {
                        length += fabric.weft(s, t).distance(fabric.weft(s + 1, t));
                    }
                }
            });
        // Warp yarns run down columns: one pass per column, written by row
        // afterwards (columns in parallel would write strided).
        let columns: Vec<Vec<f32>> = (0..m)
            .into_par_iter()
            .map(|s| {
                let mut length = 0.0;
                (0..n)
                    .map(|t| {
                        let here = length;
                        if c.warp(s, t) {
                            length += fabric.warp(s, t).distance(fabric.warp(s, t + 1));
                        }
                        here
                    })
                    .collect()
            })
            .collect();
        self.warp_arc.resize(m * n, 0.0);
        for (s, column) in columns.iter().enumerate() {
            for (t, &a) in column.iter().enumerate() {
                self.warp_arc[t * m + s] = a;
            }
        }
    }
}

/// Split `slice` into consecutive pieces of the given lengths.
pub(super) fn split_lengths<T>(
    mut rest: &mut [T],
    lengths: impl Iterator<Item = usize>,
) -> Vec<&mut [T]> {
    let mut out = Vec::new();
    for len in lengths {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(len);
        out.push(head);
        rest = tail;
    }
    out
}

/// Uniform Catmull–Rom weights at `u = k / per_link`: the position's and
/// the derivative's, for the control points `p0..p3`.
pub(super) fn catmull_rom_weights(per_link: usize) -> Vec<([f32; 4], [f32; 4])> {
    (0..per_link)
        .map(|k| {
            let u = k as f32 / per_link as f32;
            let (u2, u3) = (u * u, u * u * u);
            (
                [
                    0.5 * (-u + 2.0 * u2 - u3),
                    0.5 * (2.0 - 5.0 * u2 + 3.0 * u3),
                    0.5 * (u + 4.0 * u2 - 3.0 * u3),
                    0.5 * (u3 - u2),
                ],
                [
                    0.5 * (-1.0 + 4.0 * u - 3.0 * u2),
                    0.5 * (-10.0 * u + 9.0 * u2),
                    0.5 * (1.0 + 8.0 * u - 9.0 * u2),
                    0.5 * (3.0 * u2 - 2.0 * u),
                ],
            )
        })
        .collect()
}
