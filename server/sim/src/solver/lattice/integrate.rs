//! The force pass and the Verlet step (mirrors `shaders/integrate.wgsl`):
//! every spring's force once by group and origin row, the aerodynamic and
//! interlace forces, then the gather per particle and the step into `next`,
//! band by band so the link buffers stay in cache.

use rayon::prelude::*;

use super::*;

impl Lattice {
    /// Passes 1 and 2, fused by bands of [`BAND`] rows: each rayon task
    /// computes the force of every link starting in its rows (and in the
    /// [`HALO`] rows above whose links reach down into them) and the
    /// aerodynamic force of their cells into a band-local buffer that stays in
    /// cache, then gathers forces per particle (`+f` of links it starts, `−f`
    /// of links it ends) and takes the Verlet step into `next`. Halo links are
    /// computed twice, by the same arithmetic, so the result does not depend
    /// on how the rows are split.
    pub fn step_forces(&mut self, ctx: &StepCtx) {
        self.compute_mids(ctx);
        let dims = self.dims;
        let m = dims.m;
        let inputs = LinkInputs {
            dims,
            pos: &self.pos,
            prev: &self.prev,
            stat: &self.link_static,
            groups: &self.groups,
            mids: &self.mids,
            wind_rows: &self.wind_rows,
            ctx,
            stat_row: self.groups.len() * 2 * m,
            weft_stretch: self
                .groups
                .iter()
                .position(|g| g.kind == GroupKind::Stretch(LinkDir::Weft)),
            warp_stretch: self
                .groups
                .iter()
                .position(|g| g.kind == GroupKind::Stretch(LinkDir::Warp)),
            shear: self.groups.iter().position(|g| g.kind == GroupKind::Shear),
            ones: &self.ones,
        };
        let out_row = self.out_row_len();
        let (inv_mass, particle_mass) = (&self.inv_mass, self.particle_mass);
        let min_len = self.min_len();
        self.next
            .par_chunks_mut(BAND * dims.row_len())
            .with_min_len(min_len)
            .enumerate()
            .for_each_init(
                || {
                    (
                        vec![0.0f32; (BAND + HALO) * out_row],
                        vec![0.0f32; 3 * m],
                        vec![0.0f32; SCRATCH_PER_POINT * m],
                    )
                },
                |(links, acc, scratch), (b, next_band)| {
                    let t0 = b * BAND;
                    let t1 = (t0 + BAND).min(dims.n);
                    let base = t0.saturating_sub(HALO);
                    for r in base..t1 {
                        // A halo row only needs the links that reach into the band.
                        let min_dt = t0.saturating_sub(r);
                        inputs.link_row(
                            r,
                            &mut links[(r - base) * out_row..(r - base + 1) * out_row],
                            scratch,
                            min_dt,
                        );
                    }
                    for t in t0..t1 {
                        let row = &mut next_band
                            [(t - t0) * dims.row_len()..(t - t0 + 1) * dims.row_len()];
                        let band = BandLinks {
                            links,
                            first_row: base,
                            row_len: out_row,
                        };
                        integrate_row_dispatch(
                            &inputs,
                            t,
                            row,
                            &band,
                            acc,
                            inv_mass,
                            particle_mass,
                        );
                    }
                },
            );
    }
}

simd_dispatch! {
    /// [`spring_row`], AVX2 where available.
    pub(super) fn spring_row_dispatch => spring_row(o: [&[f32]; 3], op: [&[f32]; 3], q: [&[f32]; 3], qp: [&[f32]; 3], rest: &[f32], gain: &[f32], out: [&mut [f32]; 3], coeff: SpringCoeff, inv_tau: f32)
}

/// Spring-damper force on each link's origin (the target gets the opposite):
/// `gain·(k·(|x| − L0) + c·(Δv·x̂))·x̂`, stiffness times the compression
/// ratio while shorter than rest. All slices have the same length.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn spring_row(
    o: [&[f32]; 3],
    op: [&[f32]; 3],
    q: [&[f32]; 3],
    qp: [&[f32]; 3],
    rest: &[f32],
    gain: &[f32],
    out: [&mut [f32]; 3],
    coeff: SpringCoeff,
    inv_tau: f32,
) {
    let n = rest.len();
    let [ox, oy, oz] = o.map(|a| &a[..n]);
    let [opx, opy, opz] = op.map(|a| &a[..n]);
    let [qx, qy, qz] = q.map(|a| &a[..n]);
    let [qpx, qpy, qpz] = qp.map(|a| &a[..n]);
    let gain = &gain[..n];
    let [fx, fy, fz] = out;
    let (fx, fy, fz) = (&mut fx[..n], &mut fy[..n], &mut fz[..n]);
    let (k, c, kc) = (
        coeff.k,
        coeff.c * inv_tau,
        coeff.k * coeff.compression_ratio,
    );
    for i in 0..n {
        let (dx, dy, dz) = (qx[i] - ox[i], qy[i] - oy[i], qz[i] - oz[i]);
        let len = (dx * dx + dy * dy + dz * dz).sqrt();
        let inv = if len > 1e-12 { 1.0 / len } else { 0.0 };
        let (ux, uy, uz) = (dx * inv, dy * inv, dz * inv);
        let e = len - rest[i];
        let kk = if e < 0.0 { kc } else { k };
        // Relative velocity along the link, times τ (divided out via `c`).
        let dv = ((qx[i] - qpx[i]) - (ox[i] - opx[i])) * ux
            + ((qy[i] - qpy[i]) - (oy[i] - opy[i])) * uy
            + ((qz[i] - qpz[i]) - (oz[i] - opz[i])) * uz;
        let f = gain[i] * (kk * e + c * dv);
        fx[i] = f * ux;
        fy[i] = f * uy;
        fz[i] = f * uz;
    }
}

/// Rows in a band of the fused force pass: small enough that a band's link
/// forces stay in L2 (8 rows of a 256-wide pair fabric: ~0.3 MB).
pub(crate) const BAND: usize = 8;

/// Rows above a band whose links end in it (bend springs span two rows).
pub(crate) const HALO: usize = 2;

/// What computing a row of link forces reads.
pub(crate) struct LinkInputs<'a> {
    pub(super) dims: Dims,
    pub(super) pos: &'a [f32],
    pub(super) prev: &'a [f32],
    pub(super) stat: &'a [f32],
    pub(super) groups: &'a [Group],
    pub(super) mids: &'a [f32],
    pub(super) wind_rows: &'a [f32],
    pub(super) ctx: &'a StepCtx,
    pub(super) stat_row: usize,
    pub(super) weft_stretch: Option<usize>,
    pub(super) warp_stretch: Option<usize>,
    pub(super) shear: Option<usize>,
    /// `m` ones: the gain of a group a model does not have.
    pub(super) ones: &'a [f32],
}

impl LinkInputs<'_> {
    pub(super) fn gain_row(&self, g: Option<usize>, t: usize) -> Option<&[f32]> {
        let m = self.dims.m;
        g.map(|i| &self.stat[t * self.stat_row + (i * 2 + 1) * m..][..m])
    }

    pub(super) fn mid_row(&self, t: usize) -> &[f32] {
        let m = self.dims.m;
        &self.mids[t * 6 * m..(t + 1) * 6 * m]
    }

    /// The force of every link starting in row `t` whose groups span at
    /// least `min_dt` rows, into `out` (`[g or cell][x, y, z][m]`); the cells
    /// of row `t` too when they touch row `t + min_dt`.
    pub(super) fn link_row(&self, t: usize, out: &mut [f32], scratch: &mut [f32], min_dt: usize) {
        let dims = self.dims;
        let m = dims.m;
        let inv_tau = 1.0 / self.ctx.tau;
        for (g, group) in self.groups.iter().enumerate() {
            if group.solved || !group.has_row(t, dims.n) || group.dt < min_dt {
                continue;
            }
            let st = &self.stat[t * self.stat_row + g * 2 * m..][..2 * m];
            let (rest, gain) = st.split_at(m);
            let out_g = &mut out[g * 3 * m..(g + 1) * 3 * m];
            if group.kind == GroupKind::Interlace {
                // Missing groups (never, in the pair model) count as intact.
                let gain_or_ones =
                    |g: Option<usize>, row: usize| self.gain_row(g, row).unwrap_or(self.ones);
                let near = InterlaceRows {
                    above: (t > 0)
                        .then(|| (self.mid_row(t - 1), gain_or_ones(self.warp_stretch, t - 1))),
                    here: self.mid_row(t),
                    below: (t + 1 < dims.n)
                        .then(|| (self.mid_row(t + 1), gain_or_ones(self.warp_stretch, t))),
                    cw: gain_or_ones(self.weft_stretch, t),
                };
                interlace_row_dispatch(
                    dims,
                    self.pos,
                    self.prev,
                    t,
                    rest,
                    gain,
                    &near,
                    out_g,
                    scratch,
                    group.coeff,
                    self.ctx.slide,
                    inv_tau,
                );
            } else {
                let (s0, s1) = group.s_range(m);
                let len = s1 - s0;
                let tt = t + group.dt;
                let ts0 = (s0 as isize + group.ds) as usize;
                let o = |c| dims.at(t, group.from, c) + s0;
                let q = |c| dims.at(tt, group.to, c) + ts0;
                let (ox, rest_out) = out_g.split_at_mut(m);
                let (oy, oz) = rest_out.split_at_mut(m);
                spring_row_dispatch(
                    xyz(self.pos, [o(0), o(1), o(2)], len),
                    xyz(self.prev, [o(0), o(1), o(2)], len),
                    xyz(self.pos, [q(0), q(1), q(2)], len),
                    xyz(self.prev, [q(0), q(1), q(2)], len),
                    &rest[s0..s1],
                    &gain[s0..s1],
                    [&mut ox[s0..s1], &mut oy[s0..s1], &mut oz[s0..s1]],
                    group.coeff,
                    inv_tau,
                );
            }
        }
        if t + 1 < dims.n && min_dt <= 1 && self.ctx.air_density > 0.0 {
            let cells = &mut out[self.groups.len() * 3 * m..];
            aero_row_dispatch(
                dims,
                self.mid_row(t),
                self.mid_row(t + 1),
                t,
                self.gain_row(self.shear, t).unwrap_or(self.ones),
                self.wind_rows,
                cells,
                scratch,
                self.ctx,
                inv_tau,
            );
        }
    }
}

simd_dispatch! {
    /// [`integrate_row`], vectorized 16 or 8 lanes wide where the CPU can.
    pub(super) fn integrate_row_dispatch => integrate_row(inp: &LinkInputs, t: usize, next_row: &mut [f32], band: &BandLinks, acc: &mut [f32], inv_mass: &[f32], particle_mass: f32)
}

/// A band's link output: rows of `row_len` floats from origin row `first_row` on.
pub(super) struct BandLinks<'a> {
    pub(super) links: &'a [f32],
    pub(super) first_row: usize,
    pub(super) row_len: usize,
}

/// Gather the forces on every particle of row `t` and take the Verlet step
/// into `next_row`, the link output of origin rows coming from `band`.
#[inline(always)]
pub(super) fn integrate_row(
    inp: &LinkInputs,
    t: usize,
    next_row: &mut [f32],
    band: &BandLinks,
    acc: &mut [f32],
    inv_mass: &[f32],
    particle_mass: f32,
) {
    let link_rows = |r: usize| {
        let i = r - band.first_row;
        &band.links[i * band.row_len..(i + 1) * band.row_len]
    };
    let dims = inp.dims;
    let m = dims.m;
    let ctx = inp.ctx;
    let g_count = inp.groups.len();
    let weight = ctx.gravity * particle_mass;
    let tau2 = ctx.tau * ctx.tau;
    let keep = 1.0 - ctx.damping;
    let cell_share = 1.0 / (4.0 * dims.species as f32);
    let airy = ctx.air_density > 0.0;
    for sp in 0..dims.species {
        let (ax, rest) = acc.split_at_mut(m);
        let (ay, az) = rest.split_at_mut(m);
        ax.fill(weight.x);
        ay.fill(weight.y);
        az.fill(weight.z);
        for (g, group) in inp.groups.iter().enumerate().filter(|(_, g)| !g.solved) {
            let (s0, s1) = group.s_range(m);
            if group.from == sp && group.has_row(t, dims.n) {
                let f = &link_rows(t)[g * 3 * m..];
                add(&mut ax[s0..s1], &f[s0..s1]);
                add(&mut ay[s0..s1], &f[m + s0..m + s1]);
                add(&mut az[s0..s1], &f[2 * m + s0..2 * m + s1]);
            }
            if group.to == sp && t >= group.dt {
                // Links ending here start at (s − ds, t − dt).
                let f = &link_rows(t - group.dt)[g * 3 * m..];
                let (d0, d1) = (
                    (s0 as isize + group.ds) as usize,
                    (s1 as isize + group.ds) as usize,
                );
                sub(&mut ax[d0..d1], &f[s0..s1]);
                sub(&mut ay[d0..d1], &f[m + s0..m + s1]);
                sub(&mut az[d0..d1], &f[2 * m + s0..2 * m + s1]);
            }
        }
        // Each cell's force is shared by its four corners' particles; cells
        // of row ct touch rows ct and ct + 1.
        if airy {
            for ct in [t.checked_sub(1), (t + 1 < dims.n).then_some(t)]
                .into_iter()
                .flatten()
            {
                let f = &link_rows(ct)[g_count * 3 * m..];
                for ds in [0usize, 1] {
                    // Cell (cs, ct) touches particles cs and cs + 1.
                    let (lo, hi) = (ds, m - 1 + ds);
                    add_scaled(&mut ax[lo..hi], &f[..m - 1], cell_share);
                    add_scaled(&mut ay[lo..hi], &f[m..2 * m - 1], cell_share);
                    add_scaled(&mut az[lo..hi], &f[2 * m..3 * m - 1], cell_share);
                }
            }
        }
        let w = &inv_mass[dims.scalar(0, t, sp)..][..m];
        for (c, a) in [&*ax, &*ay, &*az].into_iter().enumerate() {
            let p = &inp.pos[dims.at(t, sp, c)..][..m];
            let q = &inp.prev[dims.at(t, sp, c)..][..m];
            let base = (sp * 3 + c) * m;
            let nx = &mut next_row[base..base + m];
            for i in 0..m {
                nx[i] = p[i] + keep * (p[i] - q[i]) + tau2 * w[i] * a[i];
            }
        }
    }
}
