//! The CPU engine both models share: particle lattices, spring groups and
//! the passes of one substep.
//!
//! **Layout.** Every per-particle buffer is *row-blocked SoA*: for each weave
//! row `t`, for each species (pair: weft, warp; single: one), the x, y and z
//! components as three runs of `m` floats. A row block is contiguous, so rayon
//! hands each task whole rows to write, and the inner loops run over `s` on
//! plain `f32` slices that the compiler vectorises.
//!
//! **Springs by gather, no atomics.** A spring group links particle `(s,t)`
//! of species `from` to `(s+ds, t+dt)` of species `to` (`dt ≥ 0`). Each
//! link's force is computed once into a buffer indexed by its origin row,
//! then each particle gathers `+f` of the links it starts and `−f` of those
//! it ends, and integrates; the two run band by band so the buffer stays in
//! cache (`step_forces`). Each row is written by one task and the arithmetic
//! does not depend on how rows are split, so the result is bit-identical for
//! any thread count. The force pass maps onto the GPU's `integrate` pass
//! (which gathers instead of buffering link forces); strain limiting is
//! Gauss–Seidel in place (`limit_strain`), sweeps along rows and down
//! columns, which the GPU runs as one invocation per row or column.

use glam::Vec3;
use rayon::prelude::*;

use super::coefficients::SpringCoeff;

use crate::connectivity::{Connectivity, LinkDir};
use crate::scene::{Collider, Wind};

/// Index arithmetic of the row-blocked layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Dims {
    pub m: usize,
    pub n: usize,
    pub species: usize,
}

impl Dims {
    /// Floats in one row block of a position buffer.
    pub fn row_len(&self) -> usize {
        self.species * 3 * self.m
    }

    pub fn len(&self) -> usize {
        self.row_len() * self.n
    }

    /// Start of component `c` of species `sp` in row `t`.
    #[inline]
    pub fn at(&self, t: usize, sp: usize, c: usize) -> usize {
        ((t * self.species + sp) * 3 + c) * self.m
    }

    /// Index of particle `(s,t)` of species `sp` in a per-particle scalar buffer.
    #[inline]
    pub fn scalar(&self, s: usize, t: usize, sp: usize) -> usize {
        (t * self.species + sp) * self.m + s
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum GroupKind {
    Stretch(LinkDir),
    Bend(LinkDir),
    Shear,
    Interlace,
}

/// One spring group: every link `(s,t)` → `(s+ds, t+dt)` between two species.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Group {
    pub from: usize,
    pub to: usize,
    pub ds: isize,
    pub dt: usize,
    pub kind: GroupKind,
    pub coeff: SpringCoeff,
}

impl Group {
    /// Origins `s` of links that exist (target inside the fabric).
    #[inline]
    pub fn s_range(&self, m: usize) -> (usize, usize) {
        if self.ds >= 0 {
            (0, m - self.ds as usize)
        } else {
            ((-self.ds) as usize, m)
        }
    }

    /// Does origin row `t` have links?
    #[inline]
    pub fn has_row(&self, t: usize, n: usize) -> bool {
        t + self.dt < n
    }

    /// The connectivity factor of link `(s,t)` (1 intact, 0 torn).
    pub fn connected(&self, conn: &Connectivity, s: usize, t: usize) -> bool {
        match self.kind {
            GroupKind::Stretch(LinkDir::Weft) => conn.weft(s, t),
            GroupKind::Stretch(LinkDir::Warp) => conn.warp(s, t),
            GroupKind::Bend(LinkDir::Weft) => conn.weft(s, t) && conn.weft(s + 1, t),
            GroupKind::Bend(LinkDir::Warp) => conn.warp(s, t) && conn.warp(s, t + 1),
            GroupKind::Shear => {
                // The cell the diagonal crosses: (s,t) for ds = +1, (s−1,t) for ds = −1.
                let cs = if self.ds > 0 { s } else { s - 1 };
                conn.cell_intact(cs, t)
            }
            GroupKind::Interlace => true,
        }
    }
}

/// Per-substep inputs of the passes.
#[derive(Clone, Copy, Debug)]
pub(crate) struct StepCtx {
    pub tau: f32,
    pub damping: f32,
    pub gravity: Vec3,
    pub strain_limit: f32,
    pub time_s: f32,
    pub wind: Wind,
    pub air_density: f32,
    pub drag: f32,
    pub lift: f32,
    /// Interlace sliding ratio (pair model).
    pub slide: f32,
}

/// The particle state and spring data of one fabric.
#[derive(Clone, Debug)]
pub(crate) struct Lattice {
    pub dims: Dims,
    pub groups: Vec<Group>,
    /// `[t][g][rest, gain][m]`: rest length (signed crimp offset for the
    /// interlace) and gain (connectivity × class multiplier) per link.
    pub link_static: Vec<f32>,
    pub pos: Vec<f32>,
    pub prev: Vec<f32>,
    pub next: Vec<f32>,
    /// `[t][px, py, pz, dx, dy, dz][m]`: pair midpoints (the particle, for the
    /// single model) and their displacement over the last substep, refreshed
    /// at the start of each force pass for the interlace normals and the wind.
    pub mids: Vec<f32>,
    /// Air velocity sampled every [`WIND_GRID`] weave points this substep.
    wind_grid: Vec<Vec3>,
    /// `[j][x, y, z][cell]`: the wind grid's row `j` interpolated to every
    /// cell centre along the weft, so a row of cells only blends two of
    /// these (see [`aero_row`]); empty without wind.
    wind_rows: Vec<f32>,
    /// `[t][sp][m]`: inverse mass, 0 where pinned. Call
    /// [`Lattice::statics_changed`] after writing it.
    pub inv_mass: Vec<f32>,
    /// `m` ones (see [`LinkInputs`]).
    ones: Vec<f32>,
    pub particle_mass: f32,
    /// Interlace sliding ratio (pair model), copied from the material.
    pub slide: f32,
    /// Counts changes of `link_static` and `inv_mass`: `set_rest`,
    /// `set_gain` and [`Lattice::statics_changed`] (which whoever writes
    /// `inv_mass` calls) bump it, and copies derived from them compare it.
    statics_version: u64,
    weft_statics: WeftStaticsCache,
    /// Whether the passes run on the calling thread alone (see
    /// [`SERIAL_BELOW_POINTS`]).
    serial: bool,
}

/// What one row contributes to a substep's measurements.
#[derive(Clone, Debug, Default)]
pub(crate) struct RowReport {
    pub broken: Vec<(LinkDir, usize, usize)>,
    pub max_strain: [f32; 2],
    pub kinetic: f64,
    pub finite: bool,
}

impl Lattice {
    pub fn new(dims: Dims, groups: Vec<Group>, particle_mass: f32) -> Lattice {
        let g = groups.len();
        Lattice {
            dims,
            link_static: vec![0.0; dims.n * g * 2 * dims.m],
            groups,
            pos: vec![0.0; dims.len()],
            prev: vec![0.0; dims.len()],
            next: vec![0.0; dims.len()],
            mids: vec![0.0; dims.n * 6 * dims.m],
            wind_grid: Vec::new(),
            wind_rows: Vec::new(),
            inv_mass: vec![1.0 / particle_mass; dims.n * dims.species * dims.m],
            ones: vec![1.0; dims.m],
            particle_mass,
            slide: 0.0,
            statics_version: 0,
            weft_statics: WeftStaticsCache::default(),
            serial: dims.m * dims.n < SERIAL_BELOW_POINTS,
        }
    }

    /// The least items a rayon task of a pass takes: all of them (no
    /// splitting, so the pass runs on the calling thread) for a serial
    /// lattice.
    fn min_len(&self) -> usize {
        if self.serial { usize::MAX } else { 1 }
    }

    /// The threads a pass may spread over.
    fn threads(&self) -> usize {
        if self.serial {
            1
        } else {
            rayon::current_num_threads()
        }
    }

    fn static_row_len(&self) -> usize {
        self.groups.len() * 2 * self.dims.m
    }

    fn out_row_len(&self) -> usize {
        (self.groups.len() + 1) * 3 * self.dims.m
    }

    /// Index of the rest length of link `(s,t)` of group `g`; the gain follows `m` later.
    #[inline]
    pub fn static_at(&self, g: usize, s: usize, t: usize) -> usize {
        t * self.static_row_len() + g * 2 * self.dims.m + s
    }

    pub fn rest(&self, g: usize, s: usize, t: usize) -> f32 {
        self.link_static[self.static_at(g, s, t)]
    }

    pub fn gain(&self, g: usize, s: usize, t: usize) -> f32 {
        self.link_static[self.static_at(g, s, t) + self.dims.m]
    }

    pub fn set_rest(&mut self, g: usize, s: usize, t: usize, rest: f32) {
        let i = self.static_at(g, s, t);
        self.link_static[i] = rest;
        self.statics_version += 1;
    }

    pub fn set_gain(&mut self, g: usize, s: usize, t: usize, gain: f32) {
        let i = self.static_at(g, s, t) + self.dims.m;
        self.link_static[i] = gain;
        self.statics_version += 1;
    }

    pub fn position(&self, buf: &[f32], s: usize, t: usize, sp: usize) -> Vec3 {
        let d = self.dims;
        Vec3::new(
            buf[d.at(t, sp, 0) + s],
            buf[d.at(t, sp, 1) + s],
            buf[d.at(t, sp, 2) + s],
        )
    }

    pub fn set_position(buf: &mut [f32], dims: Dims, s: usize, t: usize, sp: usize, p: Vec3) {
        buf[dims.at(t, sp, 0) + s] = p.x;
        buf[dims.at(t, sp, 1) + s] = p.y;
        buf[dims.at(t, sp, 2) + s] = p.z;
    }

    /// Pass 0: pair midpoints and their motion, and the wind grid.
    fn compute_mids(&mut self, ctx: &StepCtx) {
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

    /// Fill [`Lattice::wind_rows`] from the wind grid: the weft-wise half of
    /// the bilinear interpolation, done once per grid row instead of once per
    /// row of cells ([`WIND_GRID`] times fewer scalar gathers; the per-row
    /// half left to [`aero_row`] is a plain blend that vectorises). Same
    /// arithmetic, in the same order, as interpolating at each cell.
    fn interpolate_wind_rows(&mut self) {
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

    /// `iterations` of strain limiting on `next`, in place: Provot's
    /// projection of every stretch link longer than `(1 + strain_limit)·L0`
    /// back to that length, split by inverse mass, over-relaxed by `omega`.
    ///
    /// Gauss–Seidel rather than Jacobi, in place: weft links are swept along
    /// each row in turn (rows in parallel), warp links down each column in
    /// turn (columns in parallel), direction alternating with the
    /// iteration. Jacobi leaves a uniform overstretch
    /// almost untouched (each particle's two corrections cancel), which is
    /// exactly the load a hanging fabric puts on its yarns.
    pub fn limit_strain(&mut self, strain_limit: f32, omega: f32, iterations: u32) {
        let bound = 1.0 + strain_limit;
        let groups: Vec<(usize, Group)> = self
            .groups
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, g)| matches!(g.kind, GroupKind::Stretch(_)))
            .collect();
        let weft_sweeps = |lattice: &mut Lattice, first: u32, count: u32| {
            for (g, group) in groups
                .iter()
                .filter(|(_, g)| g.kind == GroupKind::Stretch(LinkDir::Weft))
            {
                lattice.project_weft(*g, group.from, first, count, bound, omega);
            }
        };
        let warp_sweeps = |lattice: &mut Lattice, first: u32, count: u32| {
            for (g, group) in groups
                .iter()
                .filter(|(_, g)| g.kind == GroupKind::Stretch(LinkDir::Warp))
            {
                lattice.project_warp(*g, group.from, first, count, bound, omega);
            }
        };
        let of = |dir| {
            let mut it = groups
                .iter()
                .filter(move |(_, g)| g.kind == GroupKind::Stretch(dir));
            match (it.next(), it.next()) {
                (Some(&(g, group)), None) => Some((g, group.from)),
                _ => None,
            }
        };
        if self.dims.species == 2
            && let (Some(weft), Some(warp)) = (of(LinkDir::Weft), of(LinkDir::Warp))
            && weft.1 != warp.1
        {
            // Pair model: weft links move only weft particles and warp links
            // only warp particles, so all weft iterations may run first, in
            // one transposition, with exactly the result of interleaving;
            // and the two sweeps, on disjoint particles, may run at once.
            // On two cores the warp sweep then runs as one task, all columns
            // on one core, while the weft sweep's chunks of rows balance the
            // threads (split by columns over two threads, the warp sweep took
            // 2.2× the CPU time per substep that it took on one).
            self.project_both(weft, warp, iterations, bound, omega);
        } else if self.dims.species == 2 {
            weft_sweeps(self, 0, iterations);
            warp_sweeps(self, 0, iterations);
        } else {
            for iteration in 0..iterations {
                weft_sweeps(self, iteration, 1);
                warp_sweeps(self, iteration, 1);
            }
        }
    }

    /// Weft links lie within a row: sweep each row in sequence (rows in
    /// parallel), forward or backward, so one sweep carries a correction the
    /// whole length of the yarn. A sweep is a dependency chain (each link
    /// waits for the last one's square root and division), so [`SWEEP_ROWS`]
    /// rows are transposed into lanes and swept together, one SIMD lane each.
    /// Runs `count` sweeps, iteration numbers `first..first + count` (odd
    /// ones backward), in one transposition.
    fn project_weft(
        &mut self,
        g: usize,
        sp: usize,
        first: u32,
        count: u32,
        bound: f32,
        omega: f32,
    ) {
        self.refresh_weft_statics(g, sp);
        let m = self.dims.m;
        let min_len = self.min_len();
        let mut rows = species_rows(&mut self.next, self.dims);
        weft_sweep_rows(
            &mut rows[sp],
            &self.weft_statics.lanes,
            m,
            first,
            count,
            bound,
            omega,
            min_len,
        );
    }

    /// `count` warp sweeps of group `g` on species `sp` (iterations
    /// `first..`) over this lattice's shape.
    fn warp_sweep(
        &self,
        g: usize,
        sp: usize,
        first: u32,
        count: u32,
        bound: f32,
        omega: f32,
    ) -> WarpSweep {
        let dims = self.dims;
        WarpSweep {
            m: dims.m,
            n: dims.n,
            g,
            sp,
            first,
            count,
            bound,
            omega,
            stat_row: self.static_row_len(),
            dims,
        }
    }

    /// The pair model's weft sweeps of group `weft.0` (on species `weft.1`)
    /// and warp sweeps of group `warp.0` (on species `warp.1`, another one),
    /// `iterations` each, side by side.
    fn project_both(
        &mut self,
        weft: (usize, usize),
        warp: (usize, usize),
        iterations: u32,
        bound: f32,
        omega: f32,
    ) {
        self.refresh_weft_statics(weft.0, weft.1);
        let dims = self.dims;
        let sweep = self.warp_sweep(warp.0, warp.1, 0, iterations, bound, omega);
        // The warp sweep's columns in runs for half the threads (one run on
        // two cores), so with many cores it does not become the long pole.
        let runs = (self.threads() / 2).clamp(1, dims.m.div_ceil(16));
        let (serial, min_len) = (self.serial, self.min_len());
        let mut rows = species_rows(&mut self.next, dims);
        let [a, b] = &mut rows[..] else {
            unreachable!("the pair model has two species")
        };
        let (weft_rows, warp_rows) = if weft.1 == 0 { (a, b) } else { (b, a) };
        let statics = &self.weft_statics.lanes;
        let (stat, inv_mass) = (&self.link_static, &self.inv_mass);
        let mut weft = || {
            weft_sweep_rows(
                weft_rows, statics, dims.m, 0, iterations, bound, omega, min_len,
            )
        };
        let mut warp = || warp_sweep_rows(warp_rows, &sweep, runs, stat, inv_mass);
        if serial {
            weft();
            warp();
        } else {
            rayon::join(weft, warp);
        }
    }

    /// Rebuild the transposed rest lengths, gains and inverse masses of the
    /// weft sweeps of group `g`, species `sp`, if they are not those of the
    /// current statics (see [`Lattice::statics_version`]).
    fn refresh_weft_statics(&mut self, g: usize, sp: usize) {
        let key = (self.statics_version, g, sp);
        if self.weft_statics.key == Some(key) {
            return;
        }
        let dims = self.dims;
        let m = dims.m;
        let stat_row = self.static_row_len();
        let chunks = dims.n.div_ceil(SWEEP_ROWS);
        let (stat, inv_mass) = (&self.link_static, &self.inv_mass);
        let lanes = &mut self.weft_statics.lanes;
        lanes.clear();
        // Missing rows of the last chunk stay inert (gain 0).
        lanes.resize(chunks * 3 * m, [0.0; SWEEP_ROWS]);
        lanes
            .par_chunks_mut(3 * m)
            .enumerate()
            .for_each(|(chunk, out)| {
                let (rest, others) = out.split_at_mut(m);
                let (gain, w_out) = others.split_at_mut(m);
                for k in 0..SWEEP_ROWS.min(dims.n - chunk * SWEEP_ROWS) {
                    let t = chunk * SWEEP_ROWS + k;
                    let st = &stat[t * stat_row + g * 2 * m..][..2 * m];
                    let w = &inv_mass[dims.scalar(0, t, sp)..][..m];
                    for s in 0..m {
                        rest[s][k] = st[s];
                        gain[s][k] = st[m + s];
                        w_out[s][k] = w[s];
                    }
                }
            });
        self.weft_statics.key = Some(key);
    }

    /// Record that rest lengths, gains or inverse masses changed, so the
    /// copies derived from them (the weft sweeps' lanes) are rebuilt.
    pub fn statics_changed(&mut self) {
        self.statics_version += 1;
    }

    /// Warp links join rows: sweep each column down (or up, on odd
    /// iterations) in sequence, so one sweep carries a correction the whole
    /// length of the warp yarn, as the weft sweeps do along rows. Columns
    /// are independent: each step projects one row pair's links for a
    /// whole run of columns (vectorised), and runs of columns go to
    /// different threads. The result does not depend on how columns are
    /// split. (Red-black passes, which this replaced, move a correction one
    /// link per iteration: a 256-row curtain tore itself in a breeze.)
    fn project_warp(
        &mut self,
        g: usize,
        sp: usize,
        first: u32,
        count: u32,
        bound: f32,
        omega: f32,
    ) {
        let dims = self.dims;
        let sweep = self.warp_sweep(g, sp, first, count, bound, omega);
        // Runs of at least 16 columns, one per thread.
        let runs = self.threads().clamp(1, dims.m.div_ceil(16));
        let mut rows = species_rows(&mut self.next, dims);
        warp_sweep_rows(
            &mut rows[sp],
            &sweep,
            runs,
            &self.link_static,
            &self.inv_mass,
        );
    }

    /// What the tether pass needs that holds for a whole tick: per slot and
    /// point the anchor (pins without a tether point at a sentinel past the
    /// last pin), and per species, slot and point the bound (`stretch·length
    /// + slack`, infinite where there is no tether or the particle is pinned).
    pub fn tether_plan(
        &self,
        tethers: &crate::connectivity::Tethers,
        pins: usize,
        stretch: f32,
        slack: f32,
    ) -> TetherPlan {
        const K: usize = crate::connectivity::TETHERS_PER_POINT;
        let dims = self.dims;
        let points = dims.m * dims.n;
        let mut plan = TetherPlan {
            index: vec![pins as u32; K * points],
            bound: vec![f32::INFINITY; dims.species * K * points],
            runs: Vec::new(),
        };
        if tethers.anchor.len() != points {
            plan.runs = plan.find_runs(dims);
            return plan;
        }
        for (i, (ids, lengths)) in tethers.anchor.iter().zip(&tethers.length).enumerate() {
            for slot in 0..K {
                if (ids[slot] as usize) < pins {
                    plan.index[slot * points + i] = ids[slot];
                    for sp in 0..dims.species {
                        if self.inv_mass[dims.scalar(i % dims.m, i / dims.m, sp)] != 0.0 {
                            plan.bound[(sp * K + slot) * points + i] =
                                stretch * lengths[slot] + slack;
                        }
                    }
                }
            }
        }
        plan.runs = plan.find_runs(dims);
        plan
    }

    /// Pull every free particle of `next` back within its bound of each of
    /// its tether anchors (see [`crate::connectivity::Tethers`]);
    /// `anchors[a][sp]` is where pin `a` holds species `sp`, with one more
    /// entry (any position) for the sentinel of [`Lattice::tether_plan`].
    pub fn tether(&mut self, anchors: &[[Vec3; 2]], plan: &TetherPlan) {
        const K: usize = crate::connectivity::TETHERS_PER_POINT;
        if anchors.len() <= 1 {
            return;
        }
        let dims = self.dims;
        let m = dims.m;
        let points = dims.m * dims.n;
        let min_len = self.min_len();
        // The anchors per species as x, y and z arrays, for runs of
        // consecutive anchors to read as slices.
        let columns: Vec<[Vec<f32>; 3]> = (0..dims.species)
            .map(|sp| [0, 1, 2].map(|c| anchors.iter().map(|a| a[sp][c]).collect()))
            .collect();
        self.next
            .par_chunks_mut(dims.row_len())
            .with_min_len(min_len)
            .enumerate()
            .for_each_init(
                || vec![0.0f32; 3 * m],
                |gathered, (t, row)| {
                    for slot in 0..K {
                        let ids = &plan.index[slot * points + t * m..][..m];
                        let runs = plan.runs[slot * dims.n + t].as_deref();
                        for sp in 0..dims.species {
                            let bound = &plan.bound[(sp * K + slot) * points + t * m..][..m];
                            let (x, rest_row) = row[sp * 3 * m..(sp + 1) * 3 * m].split_at_mut(m);
                            let (y, z) = rest_row.split_at_mut(m);
                            let xyz = [x, y, z];
                            match runs {
                                Some(runs) => {
                                    let [ax, ay, az] = &columns[sp];
                                    tether_runs_dispatch([ax, ay, az], runs, bound, xyz)
                                }
                                None => tether_row_dispatch(anchors, sp, ids, bound, xyz, gathered),
                            }
                        }
                    }
                },
            );
    }

    /// Push weave points of `next` out of colliders, with friction against
    /// the displacement of this substep. A pair moves as one: the midpoint is
    /// kept `gap` clear and both particles get its correction, so contact
    /// never squeezes the crimp out of a pair or slides one yarn off the other.
    pub fn collide(&mut self, colliders: &[Collider], gap: f32, friction: f32) {
        if colliders.is_empty() {
            return;
        }
        let dims = self.dims;
        let m = dims.m;
        let species = dims.species;
        let pos = &self.pos;
        let min_len = self.min_len();
        self.next
            .par_chunks_mut(dims.row_len())
            .with_min_len(min_len)
            .enumerate()
            .for_each(|(t, row)| {
                if !row_may_touch(row, m, species, colliders, gap) {
                    return;
                }
                for s in 0..m {
                    let idx = |sp: usize, c: usize| (sp * 3 + c) * m + s;
                    let mut mid = Vec3::ZERO;
                    let mut before = Vec3::ZERO;
                    for sp in 0..species {
                        mid += Vec3::new(row[idx(sp, 0)], row[idx(sp, 1)], row[idx(sp, 2)]);
                        before += Vec3::new(
                            pos[dims.at(t, sp, 0) + s],
                            pos[dims.at(t, sp, 1) + s],
                            pos[dims.at(t, sp, 2) + s],
                        );
                    }
                    mid /= species as f32;
                    before /= species as f32;
                    let start = mid;
                    for col in colliders {
                        let (d, normal) = col.distance(mid);
                        let clearance = col.thickness_m + gap;
                        if d < clearance {
                            let depth = clearance - d;
                            mid += normal * depth;
                            // Coulomb friction on the tangential part of this substep's motion.
                            let mu = (friction * col.friction).sqrt();
                            let motion = mid - before;
                            let tangential = motion - normal * motion.dot(normal);
                            let tl = tangential.length();
                            if tl > 0.0 {
                                mid -= tangential * (mu * depth / tl).min(1.0);
                            }
                        }
                    }
                    let shift = mid - start;
                    if shift != Vec3::ZERO {
                        for sp in 0..species {
                            row[idx(sp, 0)] += shift.x;
                            row[idx(sp, 1)] += shift.y;
                            row[idx(sp, 2)] += shift.z;
                        }
                    }
                }
            });
    }

    /// Strain of every stretch link in `next`; links over their tear strain are
    /// returned (not yet broken). With `stats`, also kinetic energy and finiteness.
    pub fn measure(&self, tau: f32, tear_strain: [f32; 2], stats: bool) -> Vec<RowReport> {
        let dims = self.dims;
        let m = dims.m;
        let stat_row = self.static_row_len();
        let (next, pos, stat, groups) = (&self.next, &self.pos, &self.link_static, &self.groups);
        let half_mass_over_tau2 = 0.5 * self.particle_mass as f64 / (tau as f64 * tau as f64);
        (0..dims.n)
            .into_par_iter()
            .with_min_len(self.min_len())
            .map_init(
                || vec![0.0f32; m],
                |strains, t| {
                    let mut report = RowReport {
                        finite: true,
                        ..RowReport::default()
                    };
                    for (g, group) in groups.iter().enumerate() {
                        let GroupKind::Stretch(dir) = group.kind else {
                            continue;
                        };
                        if !group.has_row(t, dims.n) {
                            continue;
                        }
                        let d = dir as usize;
                        let (s0, s1) = group.s_range(m);
                        let len = s1 - s0;
                        let tt = t + group.dt;
                        let ts0 = (s0 as isize + group.ds) as usize;
                        let st = &stat[t * stat_row + g * 2 * m..][..2 * m];
                        let (rest, gain) = st.split_at(m);
                        let from = [0, 1, 2].map(|c| dims.at(t, group.from, c) + s0);
                        let to = [0, 1, 2].map(|c| dims.at(tt, group.to, c) + ts0);
                        let strains = &mut strains[..len];
                        strain_row_dispatch(
                            xyz(next, from, len),
                            xyz(next, to, len),
                            &rest[s0..s1],
                            &gain[s0..s1],
                            strains,
                        );
                        for (i, &strain) in strains.iter().enumerate() {
                            if strain > report.max_strain[d] {
                                report.max_strain[d] = strain;
                            }
                            if strain > tear_strain[d] {
                                report.broken.push((dir, s0 + i, t));
                            }
                        }
                    }
                    if stats {
                        let mut sum = 0.0f64;
                        let base = t * dims.row_len();
                        let row_next = &next[base..base + dims.row_len()];
                        let row_pos = &pos[base..base + dims.row_len()];
                        for (a, b) in row_next.iter().zip(row_pos) {
                            let v = (a - b) as f64;
                            sum += v * v;
                            if !a.is_finite() {
                                report.finite = false;
                            }
                        }
                        report.kinetic = sum * half_mass_over_tau2;
                        if !sum.is_finite() {
                            report.finite = false;
                        }
                    }
                    report
                },
            )
            .collect()
    }

    /// Rotate the Verlet buffers: prev ← pos ← next.
    pub fn advance(&mut self) {
        std::mem::swap(&mut self.prev, &mut self.pos);
        std::mem::swap(&mut self.pos, &mut self.next);
    }

    /// The interlace normal of every pair of `buf`, row-major (empty for the
    /// single model), computed by the force kernel's own function.
    fn interlace_normal_field(&self, buf: &[f32]) -> Vec<Vec3> {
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

    /// Elastic energy of every spring, J, in the form Störmer–Verlet
    /// conserves for linear springs: `½·k·e(x_n)·e(x_{n−1})`, the product of
    /// a spring's extensions now and one substep ago (`e²` at rest). With the
    /// half-step kinetic energy it makes a discrete energy that damping can
    /// only lower, where `½·k·e(x_n)²` would oscillate by O(ω·τ).
    pub fn elastic_energy(&self) -> f64 {
        let dims = self.dims;
        let m = dims.m;
        let normals_now = self.interlace_normal_field(&self.pos);
        let normals_then = self.interlace_normal_field(&self.prev);
        let mut total = 0.0f64;
        for (g, group) in self.groups.iter().enumerate() {
            for t in 0..dims.n {
                if !group.has_row(t, dims.n) {
                    continue;
                }
                let (s0, s1) = group.s_range(m);
                for s in s0..s1 {
                    let gain = self.gain(g, s, t);
                    if gain == 0.0 {
                        continue;
                    }
                    let rest = self.rest(g, s, t);
                    let ts = (s as isize + group.ds) as usize;
                    let k = (group.coeff.k * gain) as f64;
                    let extension = |buf: &[f32], normals: &[Vec3]| {
                        let a = self.position(buf, s, t, group.from);
                        let b = self.position(buf, ts, t + group.dt, group.to);
                        if group.kind == GroupKind::Interlace {
                            let normal = normals[t * m + s];
                            let d = b - a;
                            let dn = d.dot(normal);
                            (dn - rest, d - normal * dn)
                        } else {
                            ((b - a).length() - rest, Vec3::ZERO)
                        }
                    };
                    let (e_now, t_now) = extension(&self.pos, &normals_now);
                    let (e_then, t_then) = extension(&self.prev, &normals_then);
                    let kk = if e_now < 0.0 {
                        k * group.coeff.compression_ratio as f64
                    } else {
                        k
                    };
                    total += 0.5 * kk * (e_now as f64 * e_then as f64)
                        + 0.5 * k * self.slide as f64 * t_now.dot(t_then) as f64;
                }
            }
        }
        total
    }
}

/// Whether any point of a row of `next` (species planes of x, y, z) may
/// come within reach of a collider: false when, for every collider, the
/// distance at the centre of the row's bounding box exceeds the collider's
/// clearance by more than the box's half diagonal. Collider distances are
/// exact signed distances, so they change by at most the distance moved,
/// and no point of the box (nor any pair midpoint, which lies in it) can
/// be closer; the per-point pass would leave the row as it is. A row that
/// is not finite goes to that pass, as before. (A hanging curtain over
/// the demo's floor: the pass was a scalar loop over every point of every
/// substep.)
fn row_may_touch(row: &[f32], m: usize, species: usize, colliders: &[Collider], gap: f32) -> bool {
    let mut bounds = [0.0f32; 6];
    row_bounds_dispatch(row, m, species, &mut bounds);
    let (lo, hi) = (
        Vec3::from_slice(&bounds[..3]),
        Vec3::from_slice(&bounds[3..]),
    );
    if !(lo.is_finite() && hi.is_finite()) {
        return true;
    }
    let center = 0.5 * (lo + hi);
    // A little over the half diagonal and the clearance, for rounding.
    let reach = 0.5 * (hi - lo).length() * (1.0 + 1e-4) + 1e-5;
    colliders.iter().any(|col| {
        let (d, _) = col.distance(center);
        // A distance that is NaN may touch: only a sure miss skips the row.
        d.is_nan() || d <= col.thickness_m + gap + reach
    })
}

avx2_dispatch! {
    /// [`mid_row`], vectorized 16 or 8 lanes wide where the CPU can.
    fn mid_row_dispatch => mid_row(dims: Dims, pos: &[f32], prev: &[f32], t: usize, row: &mut [f32])
}

/// Row `t` of [`Lattice::mids`]: the pair midpoints' x, y, z, then their
/// motion over the last substep (the particle itself in the single model).
#[inline(always)]
fn mid_row(dims: Dims, pos: &[f32], prev: &[f32], t: usize, row: &mut [f32]) {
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

avx2_dispatch! {
    /// [`row_bounds`], vectorized 16 or 8 lanes wide where the CPU can.
    fn row_bounds_dispatch => row_bounds(row: &[f32], m: usize, species: usize, out: &mut [f32; 6])
}

/// Lanes of the running minima and maxima in [`row_bounds`].
const BOUNDS_LANES: usize = 16;

/// The bounding box of a row of `next` (species planes of x, y, z) into
/// `out` (`[lo; 3]` then `[hi; 3]`), skipping NaNs as `f32::min` does.
/// Lane-wise minima and maxima, reduced at the end: a running `f32::min`
/// over the row is a chain the compiler cannot vectorize, and it was a
/// tenth of a 256² session's tick over its floor.
#[inline(always)]
fn row_bounds(row: &[f32], m: usize, species: usize, out: &mut [f32; 6]) {
    const L: usize = BOUNDS_LANES;
    // `x < lo` is false for a NaN x, so a NaN never enters the box.
    let lower = |lo: f32, x: f32| if x < lo { x } else { lo };
    let upper = |hi: f32, x: f32| if x > hi { x } else { hi };
    for c in 0..3 {
        let mut lo = [f32::INFINITY; L];
        let mut hi = [f32::NEG_INFINITY; L];
        for sp in 0..species {
            let xs = &row[(sp * 3 + c) * m..][..m];
            let mut chunks = xs.chunks_exact(L);
            for chunk in &mut chunks {
                for j in 0..L {
                    lo[j] = lower(lo[j], chunk[j]);
                    hi[j] = upper(hi[j], chunk[j]);
                }
            }
            for (j, &x) in chunks.remainder().iter().enumerate() {
                lo[j] = lower(lo[j], x);
                hi[j] = upper(hi[j], x);
            }
        }
        out[c] = lo.into_iter().fold(f32::INFINITY, lower);
        out[3 + c] = hi.into_iter().fold(f32::NEG_INFINITY, upper);
    }
}

/// Three component slices of `len` floats starting at `starts`.
#[inline]
fn xyz(buf: &[f32], starts: [usize; 3], len: usize) -> [&[f32]; 3] {
    starts.map(|i| &buf[i..i + len])
}

#[inline]
fn add(dst: &mut [f32], src: &[f32]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d += *s;
    }
}

#[inline]
fn sub(dst: &mut [f32], src: &[f32]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d -= *s;
    }
}

#[inline]
fn add_scaled(dst: &mut [f32], src: &[f32], k: f32) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d += *s * k;
    }
}

avx2_dispatch! {
    /// [`weft_sweeps`], vectorized 16 or 8 lanes wide where the CPU can.
    fn weft_sweeps_dispatch => weft_sweeps(lanes: &mut Lanes, links: WeftStatics, first: u32, count: u32, bound: f32, omega: f32)
}

/// Sweeps `first..first + count` over the weft links of transposed rows
/// (odd ones backward).
#[inline(always)]
fn weft_sweeps(
    lanes: &mut Lanes,
    links: WeftStatics,
    first: u32,
    count: u32,
    bound: f32,
    omega: f32,
) {
    let m = links.rest.len();
    for iteration in first..first + count {
        let backward = iteration % 2 == 1;
        for step in 0..m - 1 {
            let s = if backward { m - 2 - step } else { step };
            lanes.project(&links, s, bound, omega);
        }
    }
}

avx2_dispatch! {
    /// [`tether_row`], vectorized 16 or 8 lanes wide where the CPU can.
    fn tether_row_dispatch => tether_row(anchors: &[[Vec3; 2]], sp: usize, ids: &[u32], bound: &[f32], xyz: [&mut [f32]; 3], gathered: &mut [f32])
}

/// One tether slot of one row of species `sp`: gather each point's anchor,
/// then pull every point farther than its bound back onto it in one
/// branch-free loop. All slices but `gathered` (3·len) have one length.
#[inline(always)]
fn tether_row(
    anchors: &[[Vec3; 2]],
    sp: usize,
    ids: &[u32],
    bound: &[f32],
    xyz: [&mut [f32]; 3],
    gathered: &mut [f32],
) {
    let m = ids.len();
    let (cx, rest) = gathered.split_at_mut(m);
    let (cy, cz) = rest.split_at_mut(m);
    for s in 0..m {
        let c = anchors[ids[s] as usize][sp];
        (cx[s], cy[s], cz[s]) = (c.x, c.y, c.z);
    }
    let [x, y, z] = xyz;
    let (x, y, z, cx, cy, cz, bound) = (
        &mut x[..m],
        &mut y[..m],
        &mut z[..m],
        &cx[..m],
        &cy[..m],
        &cz[..m],
        &bound[..m],
    );
    for s in 0..m {
        let c = Vec3::new(cx[s], cy[s], cz[s]);
        (x[s], y[s], z[s]) = tether_pull(x[s], y[s], z[s], c, bound[s]);
    }
}

avx2_dispatch! {
    /// [`tether_runs`], vectorized 16 or 8 lanes wide where the CPU can.
    fn tether_runs_dispatch => tether_runs(anchors: [&[f32]; 3], runs: &[TetherRun], bound: &[f32], xyz: [&mut [f32]; 3])
}

/// [`tether_row`] for a row whose anchors come in runs (see
/// [`TetherPlan::runs`]), `anchors` one species' anchor coordinates: a run
/// of one anchor holds it in registers, a run of consecutive anchors reads
/// them as slices, so nothing is gathered. The same arithmetic, point by
/// point.
#[inline(always)]
fn tether_runs(anchors: [&[f32]; 3], runs: &[TetherRun], bound: &[f32], xyz: [&mut [f32]; 3]) {
    let [x, y, z] = xyz;
    let [ax, ay, az] = anchors;
    let mut start = 0;
    for run in runs {
        let end = run.end as usize;
        let (x, y, z, bound) = (
            &mut x[start..end],
            &mut y[start..end],
            &mut z[start..end],
            &bound[start..end],
        );
        let first = run.first as usize;
        if run.step == 0 {
            let c = Vec3::new(ax[first], ay[first], az[first]);
            for s in 0..bound.len() {
                (x[s], y[s], z[s]) = tether_pull(x[s], y[s], z[s], c, bound[s]);
            }
        } else {
            let len = bound.len();
            let (cx, cy, cz) = (
                &ax[first..][..len],
                &ay[first..][..len],
                &az[first..][..len],
            );
            for s in 0..len {
                let c = Vec3::new(cx[s], cy[s], cz[s]);
                (x[s], y[s], z[s]) = tether_pull(x[s], y[s], z[s], c, bound[s]);
            }
        }
        start = end;
    }
}

/// A point at `(x, y, z)` pulled back within `bound` of anchor `c`.
#[inline(always)]
fn tether_pull(x: f32, y: f32, z: f32, c: Vec3, bound: f32) -> (f32, f32, f32) {
    let (dx, dy, dz) = (x - c.x, y - c.y, z - c.z);
    let len2 = dx * dx + dy * dy + dz * dz;
    let over = len2 > bound * bound;
    let k = bound / len2.sqrt().max(f32::MIN_POSITIVE);
    // Select, not scale by 1: cx + (x − cx) need not round back to x.
    (
        if over { c.x + dx * k } else { x },
        if over { c.y + dy * k } else { y },
        if over { c.z + dz * k } else { z },
    )
}

avx2_dispatch! {
    /// [`strain_row`], vectorized 16 or 8 lanes wide where the CPU can.
    fn strain_row_dispatch => strain_row(a: [&[f32]; 3], b: [&[f32]; 3], rest: &[f32], gain: &[f32], out: &mut [f32])
}

/// The strain `|b − a| / L0 − 1` of each link from `a` to `b` into `out`,
/// −∞ for a torn one (gain 0). All slices have one length.
#[inline(always)]
fn strain_row(a: [&[f32]; 3], b: [&[f32]; 3], rest: &[f32], gain: &[f32], out: &mut [f32]) {
    let n = out.len();
    let [ax, ay, az] = a.map(|v| &v[..n]);
    let [bx, by, bz] = b.map(|v| &v[..n]);
    let (rest, gain) = (&rest[..n], &gain[..n]);
    for i in 0..n {
        let (dx, dy, dz) = (bx[i] - ax[i], by[i] - ay[i], bz[i] - az[i]);
        // glam's `length`, term for term.
        let strain = (dx * dx + dy * dy + dz * dz).sqrt() / rest[i] - 1.0;
        out[i] = if gain[i] > 0.0 {
            strain
        } else {
            f32::NEG_INFINITY
        };
    }
}

/// Provot's projection of one link of length `len` against its bound `max`:
/// how far, per unit of inverse mass, its ends move along the link vector
/// (0 within the bound, for a torn link, or between two pinned particles).
/// Branch-free so the loops around it vectorise; the division is safe to
/// evaluate either way.
#[inline(always)]
fn limit_scale(len: f32, max: f32, wsum: f32, gain: f32, omega: f32) -> f32 {
    let active = (len > max) & (wsum > 0.0) & (gain > 0.0);
    let scale = omega * (len - max) / (len * wsum).max(f32::MIN_POSITIVE);
    if active { scale } else { 0.0 }
}

/// Project the warp links between two rows (`u` above, `l` below) back
/// within `bound·rest`, split by inverse mass. All slices have one length.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn warp_links(
    u: [&mut [f32]; 3],
    l: [&mut [f32]; 3],
    rest: &[f32],
    gain: &[f32],
    wu: &[f32],
    wl: &[f32],
    bound: f32,
    omega: f32,
) {
    let m = rest.len();
    let [ux, uy, uz] = u;
    let [lx, ly, lz] = l;
    let (ux, uy, uz, lx, ly, lz) = (
        &mut ux[..m],
        &mut uy[..m],
        &mut uz[..m],
        &mut lx[..m],
        &mut ly[..m],
        &mut lz[..m],
    );
    let (gain, wu, wl) = (&gain[..m], &wu[..m], &wl[..m]);
    for s in 0..m {
        let (dx, dy, dz) = (lx[s] - ux[s], ly[s] - uy[s], lz[s] - uz[s]);
        let len = (dx * dx + dy * dy + dz * dz).sqrt();
        let max = bound * rest[s];
        let wsum = wu[s] + wl[s];
        let scale = limit_scale(len, max, wsum, gain[s], omega);
        let (a, b) = (wu[s] * scale, wl[s] * scale);
        ux[s] += dx * a;
        uy[s] += dy * a;
        uz[s] += dz * a;
        lx[s] -= dx * b;
        ly[s] -= dy * b;
        lz[s] -= dz * b;
    }
}

/// Each row's block of each species in `buf` (`[sp][t]`: the `x, y, z`
/// runs of `m` of species `sp` in row `t`), as disjoint slices, so passes
/// over different species may run at once.
fn species_rows(buf: &mut [f32], dims: Dims) -> Vec<Vec<&mut [f32]>> {
    let mut rows: Vec<Vec<&mut [f32]>> = (0..dims.species)
        .map(|_| Vec::with_capacity(dims.n))
        .collect();
    for row in buf.chunks_mut(dims.row_len()) {
        for (sp, block) in row.chunks_mut(3 * dims.m).enumerate() {
            rows[sp].push(block);
        }
    }
    rows
}

/// `count` weft sweeps (iterations `first..`) over `rows` (one species'
/// blocks, see [`species_rows`]): chunks of [`SWEEP_ROWS`] rows in parallel,
/// each transposed into lanes, swept, and transposed back; `statics` is
/// [`WeftStaticsCache::lanes`] of the same group and species.
#[allow(clippy::too_many_arguments)]
fn weft_sweep_rows(
    rows: &mut [&mut [f32]],
    statics: &[[f32; SWEEP_ROWS]],
    m: usize,
    first: u32,
    count: u32,
    bound: f32,
    omega: f32,
    min_len: usize,
) {
    rows.par_chunks_mut(SWEEP_ROWS)
        .zip(statics.par_chunks(3 * m))
        .with_min_len(min_len)
        .for_each_init(
            || Lanes::new(m),
            |lanes, (rows, statics)| {
                transpose_in(rows, lanes, m);
                let (rest, others) = statics.split_at(m);
                let (gain, w) = others.split_at(m);
                weft_sweeps_dispatch(
                    lanes,
                    WeftStatics { rest, gain, w },
                    first,
                    count,
                    bound,
                    omega,
                );
                transpose_out(rows, lanes, m);
            },
        );
}

/// Rows (one species' blocks: x, y, z of `m` each, at most [`SWEEP_ROWS`])
/// into lanes: lane `k` is row `k`.
fn transpose_in(rows: &[&mut [f32]], lanes: &mut Lanes, m: usize) {
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if rows.len() == SWEEP_ROWS && std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX, checked just above.
        done = unsafe { simd_transpose::rows_to_lanes(rows, lanes, m) };
    }
    // Scalar for what is left, in blocks of columns so the lanes being
    // written stay in L1.
    for block in (done..m).step_by(TRANSPOSE_BLOCK) {
        let cols = block..(block + TRANSPOSE_BLOCK).min(m);
        for (k, row) in rows.iter().enumerate() {
            for s in cols.clone() {
                lanes.x[s][k] = row[s];
                lanes.y[s][k] = row[m + s];
                lanes.z[s][k] = row[2 * m + s];
            }
        }
    }
}

/// [`transpose_in`] backwards.
fn transpose_out(rows: &mut [&mut [f32]], lanes: &Lanes, m: usize) {
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if rows.len() == SWEEP_ROWS && std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX, checked just above.
        done = unsafe { simd_transpose::lanes_to_rows(lanes, rows, m) };
    }
    for block in (done..m).step_by(TRANSPOSE_BLOCK) {
        let cols = block..(block + TRANSPOSE_BLOCK).min(m);
        for (k, row) in rows.iter_mut().enumerate() {
            for s in cols.clone() {
                row[s] = lanes.x[s][k];
                row[m + s] = lanes.y[s][k];
                row[2 * m + s] = lanes.z[s][k];
            }
        }
    }
}

/// The weft sweeps' transposition as 8×8 tiles of AVX shuffles, written by
/// hand: the compiler leaves a transposition scalar (one load and one store
/// per float, with bounds checks), and that cost as much as the sweeps
/// themselves. Moves bits, so the result is that of the scalar loops.
#[cfg(target_arch = "x86_64")]
mod simd_transpose {
    use super::{Lanes, SWEEP_ROWS};
    use std::arch::x86_64::*;

    const _: () = assert!(SWEEP_ROWS.is_multiple_of(8));

    /// Transpose an 8×8 tile: `r[k]` lane `j` becomes `out[j]` lane `k`.
    #[inline]
    #[target_feature(enable = "avx")]
    fn tile(r: [__m256; 8]) -> [__m256; 8] {
        let t0 = _mm256_unpacklo_ps(r[0], r[1]);
        let t1 = _mm256_unpackhi_ps(r[0], r[1]);
        let t2 = _mm256_unpacklo_ps(r[2], r[3]);
        let t3 = _mm256_unpackhi_ps(r[2], r[3]);
        let t4 = _mm256_unpacklo_ps(r[4], r[5]);
        let t5 = _mm256_unpackhi_ps(r[4], r[5]);
        let t6 = _mm256_unpacklo_ps(r[6], r[7]);
        let t7 = _mm256_unpackhi_ps(r[6], r[7]);
        let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
        let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
        let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
        let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
        let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
        let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
        let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
        let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
        [
            _mm256_permute2f128_ps::<0x20>(u0, u4),
            _mm256_permute2f128_ps::<0x20>(u1, u5),
            _mm256_permute2f128_ps::<0x20>(u2, u6),
            _mm256_permute2f128_ps::<0x20>(u3, u7),
            _mm256_permute2f128_ps::<0x31>(u0, u4),
            _mm256_permute2f128_ps::<0x31>(u1, u5),
            _mm256_permute2f128_ps::<0x31>(u2, u6),
            _mm256_permute2f128_ps::<0x31>(u3, u7),
        ]
    }

    /// The columns `0..8·⌊m/8⌋` of [`super::transpose_in`]; returns where
    /// it stopped.
    #[target_feature(enable = "avx")]
    pub(super) fn rows_to_lanes(rows: &[&mut [f32]], lanes: &mut Lanes, m: usize) -> usize {
        assert!(rows.len() == SWEEP_ROWS && rows.iter().all(|r| r.len() >= 3 * m));
        let full = m / 8 * 8;
        for (c, dst) in [&mut lanes.x, &mut lanes.y, &mut lanes.z]
            .into_iter()
            .enumerate()
        {
            assert!(dst.len() >= m);
            for s in (0..full).step_by(8) {
                for h in 0..SWEEP_ROWS / 8 {
                    // SAFETY: row 8h + k holds `3m` floats and `c·m + s + 8 ≤ 3m`.
                    let r: [__m256; 8] = std::array::from_fn(|k| unsafe {
                        _mm256_loadu_ps(rows[8 * h + k].as_ptr().add(c * m + s))
                    });
                    for (j, v) in tile(r).into_iter().enumerate() {
                        // SAFETY: lane array `s + j < m ≤ dst.len()` has
                        // `SWEEP_ROWS ≥ 8h + 8` floats.
                        unsafe { _mm256_storeu_ps(dst[s + j].as_mut_ptr().add(8 * h), v) };
                    }
                }
            }
        }
        full
    }

    /// The columns `0..8·⌊m/8⌋` of [`super::transpose_out`]; returns where
    /// it stopped.
    #[target_feature(enable = "avx")]
    pub(super) fn lanes_to_rows(lanes: &Lanes, rows: &mut [&mut [f32]], m: usize) -> usize {
        assert!(rows.len() == SWEEP_ROWS && rows.iter().all(|r| r.len() >= 3 * m));
        let full = m / 8 * 8;
        for (c, src) in [&lanes.x, &lanes.y, &lanes.z].into_iter().enumerate() {
            assert!(src.len() >= m);
            for s in (0..full).step_by(8) {
                for h in 0..SWEEP_ROWS / 8 {
                    // SAFETY: as in `rows_to_lanes`.
                    let r: [__m256; 8] = std::array::from_fn(|j| unsafe {
                        _mm256_loadu_ps(src[s + j].as_ptr().add(8 * h))
                    });
                    for (k, v) in tile(r).into_iter().enumerate() {
                        // SAFETY: as in `rows_to_lanes`.
                        unsafe { _mm256_storeu_ps(rows[8 * h + k].as_mut_ptr().add(c * m + s), v) };
                    }
                }
            }
        }
        full
    }
}

/// The warp sweeps `w` describes over `rows` (species `w.sp`'s blocks, see
/// [`species_rows`]), the columns split into `runs` runs, one rayon task
/// each. The result does not depend on `runs`.
fn warp_sweep_rows(
    rows: &mut [&mut [f32]],
    w: &WarpSweep,
    runs: usize,
    stat: &[f32],
    inv_mass: &[f32],
) {
    let (m, n) = (w.m, w.n);
    if n < 2 || w.count == 0 {
        return;
    }
    let width = m.div_ceil(runs.max(1));
    // columns[r][t]: the x, y, z of run r's columns in row t.
    let mut columns: Vec<Vec<[&mut [f32]; 3]>> = (0..runs).map(|_| Vec::with_capacity(n)).collect();
    for block in rows.iter_mut() {
        let (mut x, rest) = block.split_at_mut(m);
        let (mut y, mut z) = rest.split_at_mut(m);
        for run in columns.iter_mut() {
            let cut = width.min(x.len());
            let (xa, xb) = std::mem::take(&mut x).split_at_mut(cut);
            let (ya, yb) = std::mem::take(&mut y).split_at_mut(cut);
            let (za, zb) = std::mem::take(&mut z).split_at_mut(cut);
            run.push([xa, ya, za]);
            (x, y, z) = (xb, yb, zb);
        }
    }
    columns
        .into_par_iter()
        .enumerate()
        .for_each(|(r, mut rows)| warp_sweep_dispatch(w, r * width, &mut rows, stat, inv_mass));
}

/// The constants of one warp sweep (see `Lattice::project_warp`).
pub(crate) struct WarpSweep {
    m: usize,
    n: usize,
    g: usize,
    sp: usize,
    first: u32,
    count: u32,
    bound: f32,
    omega: f32,
    stat_row: usize,
    dims: Dims,
}

/// A run of a warp sweep: every iteration, down (or up) the columns of
/// `rows` (the run's slices of each row, from column `s0`).
#[inline(always)]
fn warp_sweep(
    w: &WarpSweep,
    s0: usize,
    rows: &mut [[&mut [f32]; 3]],
    stat: &[f32],
    inv_mass: &[f32],
) {
    let len = rows[0][0].len();
    if len == 0 {
        return;
    }
    let m = w.m;
    for iteration in w.first..w.first + w.count {
        let backward = iteration % 2 == 1;
        for step in 0..w.n - 1 {
            let t = if backward { w.n - 2 - step } else { step };
            let (above, below) = rows.split_at_mut(t + 1);
            let [ux, uy, uz] = &mut above[t];
            let [lx, ly, lz] = &mut below[0];
            let st = &stat[t * w.stat_row + w.g * 2 * m..][..2 * m];
            let (rest, gain) = st.split_at(m);
            let wu = &inv_mass[w.dims.scalar(s0, t, w.sp)..][..len];
            let wl = &inv_mass[w.dims.scalar(s0, t + 1, w.sp)..][..len];
            warp_links(
                [&mut ux[..], &mut uy[..], &mut uz[..]],
                [&mut lx[..], &mut ly[..], &mut lz[..]],
                &rest[s0..s0 + len],
                &gain[s0..s0 + len],
                wu,
                wl,
                w.bound,
                w.omega,
            );
        }
    }
}

avx2_dispatch! {
    /// [`warp_sweep`], AVX2 where available.
    fn warp_sweep_dispatch => warp_sweep(w: &WarpSweep, s0: usize, rows: &mut [[&mut [f32]; 3]], stat: &[f32], inv_mass: &[f32])
}

avx2_dispatch! {
    /// [`interlace_row`], AVX2 where available.
    fn interlace_row_dispatch => interlace_row(dims: Dims, pos: &[f32], prev: &[f32], t: usize, rest: &[f32], gain: &[f32], near: &InterlaceRows<'_>, out: &mut [f32], scratch: &mut [f32], coeff: SpringCoeff, slide: f32, inv_tau: f32)
}

avx2_dispatch! {
    /// [`aero_row`], AVX2 where available.
    fn aero_row_dispatch => aero_row(dims: Dims, upper: &[f32], lower: &[f32], t: usize, cell_gain: &[f32], wind_rows: &[f32], out: &mut [f32], scratch: &mut [f32], ctx: &StepCtx, inv_tau: f32)
}

avx2_dispatch! {
    /// [`spring_row`], AVX2 where available.
    fn spring_row_dispatch => spring_row(o: [&[f32]; 3], op: [&[f32]; 3], q: [&[f32]; 3], qp: [&[f32]; 3], rest: &[f32], gain: &[f32], out: [&mut [f32]; 3], coeff: SpringCoeff, inv_tau: f32)
}

/// Spring-damper force on each link's origin (the target gets the opposite):
/// `gain·(k·(|x| − L0) + c·(Δv·x̂))·x̂`, stiffness times the compression
/// ratio while shorter than rest. All slices have the same length.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn spring_row(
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

/// Rows of midpoints and gains around row `t` that the interlace normals need.
pub(crate) struct InterlaceRows<'a> {
    /// Row `t − 1` and `cr(·, t − 1)`.
    above: Option<(&'a [f32], &'a [f32])>,
    here: &'a [f32],
    /// Row `t + 1` and `cr(·, t)`.
    below: Option<(&'a [f32], &'a [f32])>,
    /// `cw(·, t)`.
    cw: &'a [f32],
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
fn interlace_row(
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
    let at = |sp: usize, cc: usize| dims.at(t, sp, cc);
    let (wx, wy, wz) = (
        &pos[at(0, 0)..][..m],
        &pos[at(0, 1)..][..m],
        &pos[at(0, 2)..][..m],
    );
    let (rx, ry, rz) = (
        &pos[at(1, 0)..][..m],
        &pos[at(1, 1)..][..m],
        &pos[at(1, 2)..][..m],
    );
    let (qwx, qwy, qwz) = (
        &prev[at(0, 0)..][..m],
        &prev[at(0, 1)..][..m],
        &prev[at(0, 2)..][..m],
    );
    let (qrx, qry, qrz) = (
        &prev[at(1, 0)..][..m],
        &prev[at(1, 1)..][..m],
        &prev[at(1, 2)..][..m],
    );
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
fn interlace_normals(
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
    let at = |sp: usize, cc: usize| dims.at(t, sp, cc);
    let (wx, wy, wz) = (
        &pos[at(0, 0)..][..m],
        &pos[at(0, 1)..][..m],
        &pos[at(0, 2)..][..m],
    );
    let (rx, ry, rz) = (
        &pos[at(1, 0)..][..m],
        &pos[at(1, 1)..][..m],
        &pos[at(1, 2)..][..m],
    );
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

/// Weave points between samples of the wind grid.
pub(crate) const WIND_GRID: usize = 8;

fn wind_grid_len(points: usize) -> usize {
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
fn aero_row(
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
fn grid_cell(x: f32, len: usize) -> (usize, f32) {
    let x = x.clamp(0.0, (len - 1) as f32);
    let i = x.floor();
    (i as usize, x - i)
}

/// Rows in a band of the fused force pass: small enough that a band's link
/// forces stay in L2 (8 rows of a 256-wide pair fabric: ~0.3 MB).
pub(crate) const BAND: usize = 8;
/// Rows above a band whose links end in it (bend springs span two rows).
pub(crate) const HALO: usize = 2;

/// What computing a row of link forces reads.
pub(crate) struct LinkInputs<'a> {
    dims: Dims,
    pos: &'a [f32],
    prev: &'a [f32],
    stat: &'a [f32],
    groups: &'a [Group],
    mids: &'a [f32],
    wind_rows: &'a [f32],
    ctx: &'a StepCtx,
    stat_row: usize,
    weft_stretch: Option<usize>,
    warp_stretch: Option<usize>,
    shear: Option<usize>,
    /// `m` ones: the gain of a group a model does not have.
    ones: &'a [f32],
}

impl LinkInputs<'_> {
    fn gain_row(&self, g: Option<usize>, t: usize) -> Option<&[f32]> {
        let m = self.dims.m;
        g.map(|i| &self.stat[t * self.stat_row + (i * 2 + 1) * m..][..m])
    }

    fn mid_row(&self, t: usize) -> &[f32] {
        let m = self.dims.m;
        &self.mids[t * 6 * m..(t + 1) * 6 * m]
    }

    /// The force of every link starting in row `t` whose groups span at
    /// least `min_dt` rows, into `out` (`[g or cell][x, y, z][m]`); the cells
    /// of row `t` too when they touch row `t + min_dt`.
    fn link_row(&self, t: usize, out: &mut [f32], scratch: &mut [f32], min_dt: usize) {
        let dims = self.dims;
        let m = dims.m;
        let inv_tau = 1.0 / self.ctx.tau;
        for (g, group) in self.groups.iter().enumerate() {
            if !group.has_row(t, dims.n) || group.dt < min_dt {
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

avx2_dispatch! {
    /// [`integrate_row`], vectorized 16 or 8 lanes wide where the CPU can.
    fn integrate_row_dispatch => integrate_row(inp: &LinkInputs, t: usize, next_row: &mut [f32], band: &BandLinks, acc: &mut [f32], inv_mass: &[f32], particle_mass: f32)
}

/// A band's link output: rows of `row_len` floats from origin row `first_row` on.
struct BandLinks<'a> {
    links: &'a [f32],
    first_row: usize,
    row_len: usize,
}

/// Gather the forces on every particle of row `t` and take the Verlet step
/// into `next_row`, the link output of origin rows coming from `band`.
#[inline(always)]
fn integrate_row(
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
        for (g, group) in inp.groups.iter().enumerate() {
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

/// See [`Lattice::tether_plan`].
#[derive(Clone, Debug, Default)]
pub(crate) struct TetherPlan {
    /// `[slot][point]`: anchor index, or the sentinel.
    pub index: Vec<u32>,
    /// `[species][slot][point]`: largest distance from the anchor, m.
    pub bound: Vec<f32>,
    /// `[slot][row]`: the row's anchors as runs, where they come in runs
    /// of [`MIN_TETHER_RUN`] points or more on average, else `None` and the
    /// pass gathers them point by point. A fabric hung from a few pins has
    /// runs of one anchor (each half of a row has one nearest pin); one
    /// hung by an edge, runs of consecutive anchors (each column's nearest
    /// pin is the one above it, pinned in column order).
    pub runs: Vec<Option<Vec<TetherRun>>>,
}

/// Points `previous end..end` of a row are tethered to anchors `first`,
/// `first + step`, `first + 2·step`, … (`step` 0 or 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct TetherRun {
    end: u32,
    first: u32,
    step: u32,
}

/// The mean run length over which [`TetherPlan::runs`] pays: below it the
/// loop per run costs more than the gather it saves.
const MIN_TETHER_RUN: usize = 16;

impl TetherPlan {
    fn find_runs(&self, dims: Dims) -> Vec<Option<Vec<TetherRun>>> {
        let (m, n) = (dims.m, dims.n);
        let slots = self.index.len() / (m * n).max(1);
        (0..slots * n)
            .map(|row| {
                let runs = tether_runs_of(&self.index[row * m..(row + 1) * m]);
                (runs.len() * MIN_TETHER_RUN <= m).then_some(runs)
            })
            .collect()
    }
}

/// `ids` as the fewest [`TetherRun`]s, greedily.
fn tether_runs_of(ids: &[u32]) -> Vec<TetherRun> {
    let mut runs: Vec<TetherRun> = Vec::new();
    let mut start = 0;
    for (s, &id) in ids.iter().enumerate() {
        let end = s as u32 + 1;
        if let Some(run) = runs.last_mut() {
            let k = s as u32 - start;
            if k == 1 && (id == run.first || id == run.first.wrapping_add(1)) {
                // A run's second point sets its step.
                run.step = id - run.first;
                run.end = end;
                continue;
            }
            if k > 1 && id == run.first.wrapping_add(run.step * k) {
                run.end = end;
                continue;
            }
            start = run.end;
        }
        runs.push(TetherRun {
            end,
            first: id,
            step: 0,
        });
    }
    runs
}

/// Fabrics of fewer weave points than this (up to 31²) tick on one thread.
/// At 24² (the demo) a second thread gave +25 % substeps per second for
/// +60 % CPU time (`twill bench --sizes 24 --threads 1` against
/// `--threads 2` under `time`, 2-core machine), and one thread already
/// runs a 60 Hz tick of 8 substeps in under 3 ms; the CPU is better spent
/// on other sessions and the network. The result does not depend on it: no
/// pass's result depends on how its rows are split.
const SERIAL_BELOW_POINTS: usize = 1024;

/// Columns per block of the transposition into and out of [`Lanes`].
const TRANSPOSE_BLOCK: usize = 16;

/// Rows a weft strain-limiting sweep advances in lockstep.
const SWEEP_ROWS: usize = 16;

/// [`SWEEP_ROWS`] rows of one species' weft particles, transposed so that
/// the same `s` of every row sits side by side.
struct Lanes {
    x: Vec<[f32; SWEEP_ROWS]>,
    y: Vec<[f32; SWEEP_ROWS]>,
    z: Vec<[f32; SWEEP_ROWS]>,
}

/// The links of those rows, transposed the same way (`m` entries each).
#[derive(Clone, Copy)]
struct WeftStatics<'a> {
    rest: &'a [[f32; SWEEP_ROWS]],
    gain: &'a [[f32; SWEEP_ROWS]],
    w: &'a [[f32; SWEEP_ROWS]],
}

/// The weft sweeps' [`WeftStatics`] of every chunk of rows, kept while the
/// statics they come from do not change: `[chunk][rest, gain, w][m]`.
#[derive(Clone, Debug, Default)]
pub(crate) struct WeftStaticsCache {
    /// `(statics_version, group, species)` they were built for.
    key: Option<(u64, usize, usize)>,
    lanes: Vec<[f32; SWEEP_ROWS]>,
}

impl Lanes {
    fn new(m: usize) -> Lanes {
        let v = || vec![[0.0; SWEEP_ROWS]; m];
        Lanes {
            x: v(),
            y: v(),
            z: v(),
        }
    }

    /// Project link `s`–`s+1` of every lane back within `bound·rest`.
    #[inline(always)]
    fn project(&mut self, links: &WeftStatics, s: usize, bound: f32, omega: f32) {
        let (x0, x1) = pair(&mut self.x, s);
        let (y0, y1) = pair(&mut self.y, s);
        let (z0, z1) = pair(&mut self.z, s);
        let (rest, gain, w0, w1) = (&links.rest[s], &links.gain[s], &links.w[s], &links.w[s + 1]);
        for k in 0..SWEEP_ROWS {
            let (dx, dy, dz) = (x1[k] - x0[k], y1[k] - y0[k], z1[k] - z0[k]);
            let l = (dx * dx + dy * dy + dz * dz).sqrt();
            let max = bound * rest[k];
            let wsum = w0[k] + w1[k];
            let scale = limit_scale(l, max, wsum, gain[k], omega);
            let (a, b) = (w0[k] * scale, w1[k] * scale);
            x0[k] += dx * a;
            y0[k] += dy * a;
            z0[k] += dz * a;
            x1[k] -= dx * b;
            y1[k] -= dy * b;
            z1[k] -= dz * b;
        }
    }
}

/// Elements `s` and `s + 1`, both mutable.
#[inline(always)]
fn pair<T>(v: &mut [T], s: usize) -> (&mut T, &mut T) {
    let (a, b) = v[s..s + 2].split_at_mut(1);
    (&mut a[0], &mut b[0])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(end: u32, first: u32, step: u32) -> TetherRun {
        TetherRun { end, first, step }
    }

    /// Expand runs back into one anchor per point.
    fn ids_of(runs: &[TetherRun]) -> Vec<u32> {
        let mut ids = Vec::new();
        for r in runs {
            let start = ids.len() as u32;
            ids.extend((0..r.end - start).map(|k| r.first + r.step * k));
        }
        ids
    }

    #[test]
    fn the_transposition_moves_every_float_to_its_lane_and_back() {
        // 21 columns: two full 8-column tiles and a scalar remainder.
        let m = 21;
        for count in [SWEEP_ROWS, 5] {
            let value = |k: usize, i: usize| (k * 1000 + i) as f32;
            let mut storage: Vec<Vec<f32>> = (0..count)
                .map(|k| (0..3 * m).map(|i| value(k, i)).collect())
                .collect();
            let mut rows: Vec<&mut [f32]> = storage.iter_mut().map(|r| &mut r[..]).collect();
            let mut lanes = Lanes::new(m);
            transpose_in(&rows, &mut lanes, m);
            for k in 0..count {
                for s in 0..m {
                    assert_eq!(lanes.x[s][k], value(k, s));
                    assert_eq!(lanes.y[s][k], value(k, m + s));
                    assert_eq!(lanes.z[s][k], value(k, 2 * m + s));
                }
            }
            for lane in lanes.x.iter_mut().chain(&mut lanes.y).chain(&mut lanes.z) {
                for v in lane.iter_mut() {
                    *v = -*v;
                }
            }
            transpose_out(&mut rows, &lanes, m);
            for (k, row) in rows.iter().enumerate() {
                for (i, v) in row.iter().enumerate() {
                    assert_eq!(*v, -value(k, i), "row {k}, float {i}");
                }
            }
        }
    }

    #[test]
    fn tether_runs_cover_a_row_exactly() {
        // Two corner pins: each half of the row has one nearest pin.
        let corners = [0, 0, 0, 1, 1, 1];
        assert_eq!(tether_runs_of(&corners), [run(3, 0, 0), run(6, 1, 0)]);
        // A pinned edge: slot 1 of column 0 is pin 1, then s − 1 for s ≥ 1.
        let edge = [1, 0, 1, 2, 3];
        assert_eq!(tether_runs_of(&edge), [run(1, 1, 0), run(5, 0, 1)]);
        let mixed = [5, 6, 7, 7, 7, 2, 9, 4, 4];
        let runs = tether_runs_of(&mixed);
        assert_eq!(ids_of(&runs), mixed);
        assert_eq!(
            runs,
            [
                run(3, 5, 1),
                run(5, 7, 0),
                run(6, 2, 0),
                run(7, 9, 0),
                run(9, 4, 0)
            ]
        );
        assert!(tether_runs_of(&[]).is_empty());
    }
}
