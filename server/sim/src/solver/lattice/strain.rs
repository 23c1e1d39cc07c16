//! Strain limiting (mirrors `shaders/strain.wgsl`): Gauss–Seidel sweeps,
//! weft ones along rows (16 rows transposed into SIMD lanes), warp ones down
//! columns.

use rayon::prelude::*;

use super::*;

impl Lattice {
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
        let sweeps = |first, count| Sweeps {
            first,
            count,
            bound,
            omega,
        };
        let weft_sweeps = |lattice: &mut Lattice, first: u32, count: u32| {
            for (g, group) in groups
                .iter()
                .filter(|(_, g)| g.kind == GroupKind::Stretch(LinkDir::Weft))
            {
                lattice.project_weft(*g, group.from, sweeps(first, count));
            }
        };
        let warp_sweeps = |lattice: &mut Lattice, first: u32, count: u32| {
            for (g, group) in groups
                .iter()
                .filter(|(_, g)| g.kind == GroupKind::Stretch(LinkDir::Warp))
            {
                lattice.project_warp(*g, group.from, sweeps(first, count));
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
            self.project_both(weft, warp, sweeps(0, iterations));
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
    pub(super) fn project_weft(&mut self, g: usize, sp: usize, sweeps: Sweeps) {
        let Sweeps {
            first,
            count,
            bound,
            omega,
        } = sweeps;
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
    pub(super) fn warp_sweep(&self, g: usize, sp: usize, sweeps: Sweeps) -> WarpSweep {
        let Sweeps {
            first,
            count,
            bound,
            omega,
        } = sweeps;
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
    pub(super) fn project_both(
        &mut self,
        weft: (usize, usize),
        warp: (usize, usize),
        sweeps: Sweeps,
    ) {
        let Sweeps {
            count: iterations,
            bound,
            omega,
            ..
        } = sweeps;
        self.refresh_weft_statics(weft.0, weft.1);
        let dims = self.dims;
        let sweep = self.warp_sweep(warp.0, warp.1, sweeps);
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
    pub(super) fn refresh_weft_statics(&mut self, g: usize, sp: usize) {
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
    pub(super) fn project_warp(&mut self, g: usize, sp: usize, sweeps: Sweeps) {
        let dims = self.dims;
        let sweep = self.warp_sweep(g, sp, sweeps);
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
}

simd_dispatch! {
    /// [`weft_sweeps`], vectorized 16 or 8 lanes wide where the CPU can.
    pub(super) fn weft_sweeps_dispatch => weft_sweeps(lanes: &mut Lanes, links: WeftStatics, first: u32, count: u32, bound: f32, omega: f32)
}

/// Sweeps `first..first + count` over the weft links of transposed rows
/// (odd ones backward).
#[inline(always)]
pub(super) fn weft_sweeps(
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

simd_dispatch! {
    /// [`strain_row`], vectorized 16 or 8 lanes wide where the CPU can.
    pub(super) fn strain_row_dispatch => strain_row(a: [&[f32]; 3], b: [&[f32]; 3], rest: &[f32], gain: &[f32], out: &mut [f32])
}

/// The strain `|b − a| / L0 − 1` of each link from `a` to `b` into `out`,
/// −∞ for a torn one (gain 0). All slices have one length.
#[inline(always)]
pub(super) fn strain_row(
    a: [&[f32]; 3],
    b: [&[f32]; 3],
    rest: &[f32],
    gain: &[f32],
    out: &mut [f32],
) {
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
pub(super) fn limit_scale(len: f32, max: f32, wsum: f32, gain: f32, omega: f32) -> f32 {
    let active = (len > max) & (wsum > 0.0) & (gain > 0.0);
    let scale = omega * (len - max) / (len * wsum).max(f32::MIN_POSITIVE);
    if active { scale } else { 0.0 }
}

/// Project the warp links between two rows (`u` above, `l` below) back
/// within `bound·rest`, split by inverse mass. All slices have one length.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn warp_links(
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
        let link = Link::new(bound * rest[s], [wu[s], wl[s]], gain[s]);
        let (u, l) = (
            [&mut ux[s], &mut uy[s], &mut uz[s]],
            [&mut lx[s], &mut ly[s], &mut lz[s]],
        );
        link.project(u, l, omega);
    }
}

/// One stretch link as the limiter sees it.
struct Link {
    /// Its longest allowed length, `bound·rest`.
    max: f32,
    /// The inverse masses of its two ends.
    w: [f32; 2],
    gain: f32,
}

impl Link {
    #[inline(always)]
    fn new(max: f32, w: [f32; 2], gain: f32) -> Link {
        Link { max, w, gain }
    }

    /// Moves its ends `p` and `q` (x, y, z each) back within `max`.
    #[inline(always)]
    fn project(&self, p: [&mut f32; 3], q: [&mut f32; 3], omega: f32) {
        let [dp, dq] = self.limit([*p[0], *p[1], *p[2]], [*q[0], *q[1], *q[2]], omega);
        add3(p, dp);
        add3(q, dq);
    }

    /// The moves of its ends `p` and `q` that bring it back within `max`,
    /// split by inverse mass (zero where it is within, broken or pinned at
    /// both ends). `x - y` is `x + (-y)` exactly, so adding the second move
    /// gives the bits subtracting would.
    #[inline(always)]
    fn limit(&self, p: [f32; 3], q: [f32; 3], omega: f32) -> [[f32; 3]; 2] {
        let (dx, dy, dz) = (q[0] - p[0], q[1] - p[1], q[2] - p[2]);
        let len = (dx * dx + dy * dy + dz * dz).sqrt();
        let scale = limit_scale(len, self.max, self.w[0] + self.w[1], self.gain, omega);
        let (a, b) = (self.w[0] * scale, self.w[1] * scale);
        [[dx * a, dy * a, dz * a], [-dx * b, -dy * b, -dz * b]]
    }
}

/// `d` added to the three components.
#[inline(always)]
fn add3(xyz: [&mut f32; 3], d: [f32; 3]) {
    let [x, y, z] = xyz;
    *x += d[0];
    *y += d[1];
    *z += d[2];
}

/// `count` weft sweeps (iterations `first..`) over `rows` (one species'
/// blocks, see [`species_rows`]): chunks of [`SWEEP_ROWS`] rows in parallel,
/// each transposed into lanes, swept, and transposed back; `statics` is
/// [`WeftStaticsCache::lanes`] of the same group and species.
#[allow(clippy::too_many_arguments)]
pub(super) fn weft_sweep_rows(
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

/// The warp sweeps `w` describes over `rows` (species `w.sp`'s blocks, see
/// [`species_rows`]), the columns split into `runs` runs, one rayon task
/// each. The result does not depend on `runs`.
pub(super) fn warp_sweep_rows(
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

/// Which strain-limiting iterations a call runs (`first..first + count`;
/// odd ones sweep backward), the longest a link may be (`bound·rest`), and
/// the over-relaxation `omega`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Sweeps {
    pub(super) first: u32,
    pub(super) count: u32,
    pub(super) bound: f32,
    pub(super) omega: f32,
}

/// The constants of one warp sweep (see `Lattice::project_warp`).
pub(crate) struct WarpSweep {
    pub(super) m: usize,
    pub(super) n: usize,
    pub(super) g: usize,
    pub(super) sp: usize,
    pub(super) first: u32,
    pub(super) count: u32,
    pub(super) bound: f32,
    pub(super) omega: f32,
    pub(super) stat_row: usize,
    pub(super) dims: Dims,
}

/// A run of a warp sweep: every iteration, down (or up) the columns of
/// `rows` (the run's slices of each row, from column `s0`).
#[inline(always)]
pub(super) fn warp_sweep(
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

simd_dispatch! {
    /// [`warp_sweep`], AVX2 where available.
    pub(super) fn warp_sweep_dispatch => warp_sweep(w: &WarpSweep, s0: usize, rows: &mut [[&mut [f32]; 3]], stat: &[f32], inv_mass: &[f32])
}

/// Rows a weft strain-limiting sweep advances in lockstep.
pub(super) const SWEEP_ROWS: usize = 16;

/// [`SWEEP_ROWS`] rows of one species' weft particles, transposed so that
/// the same `s` of every row sits side by side.
pub(super) struct Lanes {
    pub(super) x: Vec<[f32; SWEEP_ROWS]>,
    pub(super) y: Vec<[f32; SWEEP_ROWS]>,
    pub(super) z: Vec<[f32; SWEEP_ROWS]>,
}

/// The links of those rows, transposed the same way (`m` entries each).
#[derive(Clone, Copy)]
pub(super) struct WeftStatics<'a> {
    pub(super) rest: &'a [[f32; SWEEP_ROWS]],
    pub(super) gain: &'a [[f32; SWEEP_ROWS]],
    pub(super) w: &'a [[f32; SWEEP_ROWS]],
}

/// The weft sweeps' [`WeftStatics`] of every chunk of rows, kept while the
/// statics they come from do not change: `[chunk][rest, gain, w][m]`.
#[derive(Clone, Debug, Default)]
pub(crate) struct WeftStaticsCache {
    /// `(statics_version, group, species)` they were built for.
    pub(super) key: Option<(u64, usize, usize)>,
    pub(super) lanes: Vec<[f32; SWEEP_ROWS]>,
}

impl Lanes {
    pub(super) fn new(m: usize) -> Lanes {
        let v = || vec![[0.0; SWEEP_ROWS]; m];
        Lanes {
            x: v(),
            y: v(),
            z: v(),
        }
    }

    /// Project link `s`–`s+1` of every lane back within `bound·rest`.
    #[inline(always)]
    pub(super) fn project(&mut self, links: &WeftStatics, s: usize, bound: f32, omega: f32) {
        let (x0, x1) = pair(&mut self.x, s);
        let (y0, y1) = pair(&mut self.y, s);
        let (z0, z1) = pair(&mut self.z, s);
        let (rest, gain, w0, w1) = (&links.rest[s], &links.gain[s], &links.w[s], &links.w[s + 1]);
        for k in 0..SWEEP_ROWS {
            let link = Link::new(bound * rest[k], [w0[k], w1[k]], gain[k]);
            let (p, q) = (
                [&mut x0[k], &mut y0[k], &mut z0[k]],
                [&mut x1[k], &mut y1[k], &mut z1[k]],
            );
            link.project(p, q, omega);
        }
    }
}
