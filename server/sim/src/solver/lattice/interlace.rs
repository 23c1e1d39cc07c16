//! The interlace spring: the warp particle held at `±h·n̂` from the weft one, by the 5-bit code.

use glam::Vec3;

use super::*;

impl Lattice {
    /// The interlace normal of every pair of `buf`, row-major (empty for the
    /// single model), computed by the force kernel's own function.
    pub(super) fn interlace_normal_field(&self, buf: &[f32]) -> Vec<Vec3> {
        let dims = self.dims;
        let m = dims.m;
        let Some(g) = self
            .groups
            .iter()
            .position(|g| g.kind == GroupKind::Interlace)
        else {
            return Vec::new();
        };
        // Pair midpoints of `buf`, as x, y, z runs per row.
        let mut mids = vec![0.0f32; dims.n * 3 * m];
        for t in 0..dims.n {
            for c in 0..3 {
                let (w, r) = (&buf[dims.at(t, 0, c)..][..m], &buf[dims.at(t, 1, c)..][..m]);
                for s in 0..m {
                    mids[(t * 3 + c) * m + s] = 0.5 * (w[s] + r[s]);
                }
            }
        }
        let gains =
            |kind: GroupKind, t: usize| match self.groups.iter().position(|g| g.kind == kind) {
                Some(i) => &self.link_static[self.static_at(i, 0, t) + m..][..m],
                None => &self.ones[..],
            };
        let row = |t: usize| &mids[t * 3 * m..(t + 1) * 3 * m];
        let mut scratch = vec![0.0f32; SCRATCH_PER_POINT * m];
        let mut out = Vec::with_capacity(dims.n * m);
        for t in 0..dims.n {
            let near = InterlaceRows {
                above: (t > 0)
                    .then(|| (row(t - 1), gains(GroupKind::Stretch(LinkDir::Warp), t - 1))),
                here: row(t),
                below: (t + 1 < dims.n)
                    .then(|| (row(t + 1), gains(GroupKind::Stretch(LinkDir::Warp), t))),
                cw: gains(GroupKind::Stretch(LinkDir::Weft), t),
            };
            let rest = &self.link_static[self.static_at(g, 0, t)..][..m];
            interlace_normals(dims, buf, t, rest, &near, &mut scratch);
            out.extend((0..m).map(|s| Vec3::new(scratch[s], scratch[m + s], scratch[2 * m + s])));
        }
        out
    }
}

simd_dispatch! {
    /// [`interlace_row`], AVX2 where available.
    pub(super) fn interlace_row_dispatch => interlace_row(dims: Dims, pos: &[f32], prev: &[f32], t: usize, rest: &[f32], gain: &[f32], near: &InterlaceRows<'_>, out: &mut [f32], scratch: &mut [f32], coeff: SpringCoeff, slide: f32, inv_tau: f32)
}

/// Rows of midpoints and gains around row `t` that the interlace normals need.
pub(crate) struct InterlaceRows<'a> {
    /// Row `t − 1` and `cr(·, t − 1)`.
    pub(super) above: Option<(&'a [f32], &'a [f32])>,
    pub(super) here: &'a [f32],
    /// Row `t + 1` and `cr(·, t)`.
    pub(super) below: Option<(&'a [f32], &'a [f32])>,
    /// `cw(·, t)`.
    pub(super) cw: &'a [f32],
}

/// Floats of scratch the row kernels need, per weave point of a row.
pub(crate) const SCRATCH_PER_POINT: usize = 6;

/// The interlace spring of each pair in row `t`: the warp particle is held
/// at the signed crimp offset `L0·n̂` from the weft particle along the local
/// normal (`L0 = +h` where the warp is on top), stiffly across the fabric and
/// `slide` times as stiffly along it. A distance spring alone could not tell
/// which yarn is on top, so the crimp could flip and a weave edit could not
/// move it; with the offset along the normal both work. The normal comes from
/// the pair midpoints of intact neighbours (central differences where both
/// sides hold), falling back to the pair's own axis where a tear leaves none.
/// Written as plain loops over `s` on component slices so they vectorise.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn interlace_row(
    dims: Dims,
    pos: &[f32],
    prev: &[f32],
    t: usize,
    rest: &[f32],
    gain: &[f32],
    near: &InterlaceRows,
    out: &mut [f32],
    scratch: &mut [f32],
    coeff: SpringCoeff,
    slide: f32,
    inv_tau: f32,
) {
    let m = dims.m;
    let (k, c) = (coeff.k, coeff.c * inv_tau);
    interlace_normals(dims, pos, t, rest, near, scratch);
    let (nxs, rest_scratch) = scratch[..3 * m].split_at_mut(m);
    let (nys, nzs) = rest_scratch.split_at_mut(m);
    let (nxs, nys, nzs) = (&nxs[..m], &nys[..m], &nzs[..m]);
    let [wx, wy, wz] = dims.xyz(pos, t, 0);
    let [rx, ry, rz] = dims.xyz(pos, t, 1);
    let [qwx, qwy, qwz] = dims.xyz(prev, t, 0);
    let [qrx, qry, qrz] = dims.xyz(prev, t, 1);
    let (fx, rest_out) = out[..3 * m].split_at_mut(m);
    let (fy, fz) = rest_out.split_at_mut(m);
    let (rest, gain) = (&rest[..m], &gain[..m]);
    for i in 0..m {
        let (dx, dy, dz) = (rx[i] - wx[i], ry[i] - wy[i], rz[i] - wz[i]);
        let (nx, ny, nz) = (nxs[i], nys[i], nzs[i]);
        // Relative velocity × τ.
        let (vx, vy, vz) = (
            (rx[i] - qrx[i]) - (wx[i] - qwx[i]),
            (ry[i] - qry[i]) - (wy[i] - qwy[i]),
            (rz[i] - qrz[i]) - (wz[i] - qwz[i]),
        );
        let dn = dx * nx + dy * ny + dz * nz;
        let vn = vx * nx + vy * ny + vz * nz;
        // slide·x + (1 − slide)·(x·n̂)n̂: stiff across, soft along.
        let along = k * ((1.0 - slide) * dn - rest[i]) + c * (1.0 - slide) * vn;
        let g = gain[i];
        fx[i] = g * (k * slide * dx + c * slide * vx + along * nx);
        fy[i] = g * (k * slide * dy + c * slide * vy + along * ny);
        fz[i] = g * (k * slide * dz + c * slide * vz + along * nz);
    }
}

/// The interlace normal of every pair in row `t` of `pos`, left in
/// `scratch[..3m]` as x, y, z runs: from the pair midpoints of intact
/// neighbours (central differences where both sides hold), falling back to
/// the pair's own axis, oriented by the draft's sign in `rest`, where a tear
/// leaves no tangent. The force and the energy both read it from here.
#[inline(always)]
pub(super) fn interlace_normals(
    dims: Dims,
    pos: &[f32],
    t: usize,
    rest: &[f32],
    near: &InterlaceRows,
    scratch: &mut [f32],
) {
    let m = dims.m;
    // Tangents along s (through intact weft links) and along t (warp links).
    let (tsx, rest_scratch) = scratch[..6 * m].split_at_mut(m);
    let (tsy, rest_scratch) = rest_scratch.split_at_mut(m);
    let (tsz, rest_scratch) = rest_scratch.split_at_mut(m);
    let (ttx, rest_scratch) = rest_scratch.split_at_mut(m);
    let (tty, ttz) = rest_scratch.split_at_mut(m);
    let here = near.here;
    let cw = &near.cw[..m];
    for (comp, ts) in [&mut *tsx, &mut *tsy, &mut *tsz].into_iter().enumerate() {
        let h = &here[comp * m..(comp + 1) * m];
        // Forward difference through cw(i), backward through cw(i − 1); the
        // ends have one side only. Written per point (no carried sum) so the
        // interior vectorises.
        ts[0] = (h[1] - h[0]) * cw[0];
        ts[m - 1] = (h[m - 1] - h[m - 2]) * cw[m - 2];
        let (ts_in, h_prev, h_here, h_next, cw_fwd, cw_back) = (
            &mut ts[1..m - 1],
            &h[..m - 2],
            &h[1..m - 1],
            &h[2..],
            &cw[1..m - 1],
            &cw[..m - 2],
        );
        for i in 0..m - 2 {
            ts_in[i] = (h_next[i] - h_here[i]) * cw_fwd[i] + (h_here[i] - h_prev[i]) * cw_back[i];
        }
    }
    for (comp, tt) in [&mut *ttx, &mut *tty, &mut *ttz].into_iter().enumerate() {
        let h = &here[comp * m..(comp + 1) * m];
        tt.fill(0.0);
        if let Some((row, cr)) = near.below {
            let (b, cr) = (&row[comp * m..(comp + 1) * m], &cr[..m]);
            for i in 0..m {
                tt[i] += (b[i] - h[i]) * cr[i];
            }
        }
        if let Some((row, cr)) = near.above {
            let (a, cr) = (&row[comp * m..(comp + 1) * m], &cr[..m]);
            for i in 0..m {
                tt[i] += (h[i] - a[i]) * cr[i];
            }
        }
    }
    let [wx, wy, wz] = dims.xyz(pos, t, 0);
    let [rx, ry, rz] = dims.xyz(pos, t, 1);
    let rest = &rest[..m];
    let (tsx, tsy, tsz, ttx, tty, ttz) = (
        &mut tsx[..m],
        &mut tsy[..m],
        &mut tsz[..m],
        &ttx[..m],
        &tty[..m],
        &ttz[..m],
    );
    for i in 0..m {
        let (dx, dy, dz) = (rx[i] - wx[i], ry[i] - wy[i], rz[i] - wz[i]);
        // n = ts × tt, normalised; where no tangent survives, the pair's axis
        // oriented by the draft. Written over ts (n at i needs only ts, tt at i).
        let (nx, ny, nz) = (
            tsy[i] * ttz[i] - tsz[i] * tty[i],
            tsz[i] * ttx[i] - tsx[i] * ttz[i],
            tsx[i] * tty[i] - tsy[i] * ttx[i],
        );
        let n2 = nx * nx + ny * ny + nz * nz;
        let d2 = dx * dx + dy * dy + dz * dz;
        let use_n = n2 > 1e-30;
        let inv = if use_n {
            1.0 / n2.sqrt()
        } else {
            rest[i].signum() / d2.sqrt().max(1e-30)
        };
        (tsx[i], tsy[i], tsz[i]) = if use_n {
            (nx * inv, ny * inv, nz * inv)
        } else {
            (dx * inv, dy * inv, dz * inv)
        };
    }
}
