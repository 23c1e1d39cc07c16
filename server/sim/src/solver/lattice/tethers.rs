//! Tethers (mirrors `shaders/tethers.wgsl`): each weave point held within its geodesic distance of its nearest pins.

use glam::Vec3;
use rayon::prelude::*;

use super::*;

impl Lattice {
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
}

simd_dispatch! {
    /// [`tether_row`], vectorized 16 or 8 lanes wide where the CPU can.
    pub(super) fn tether_row_dispatch => tether_row(anchors: &[[Vec3; 2]], sp: usize, ids: &[u32], bound: &[f32], xyz: [&mut [f32]; 3], gathered: &mut [f32])
}

/// One tether slot of one row of species `sp`: gather each point's anchor,
/// then pull every point farther than its bound back onto it in one
/// branch-free loop. All slices but `gathered` (3·len) have one length.
#[inline(always)]
pub(super) fn tether_row(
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

simd_dispatch! {
    /// [`tether_runs`], vectorized 16 or 8 lanes wide where the CPU can.
    pub(super) fn tether_runs_dispatch => tether_runs(anchors: [&[f32]; 3], runs: &[TetherRun], bound: &[f32], xyz: [&mut [f32]; 3])
}

/// [`tether_row`] for a row whose anchors come in runs (see
/// [`TetherPlan::runs`]), `anchors` one species' anchor coordinates: a run
/// of one anchor holds it in registers, a run of consecutive anchors reads
/// them as slices, so nothing is gathered. The same arithmetic, point by
/// point.
#[inline(always)]
pub(super) fn tether_runs(
    anchors: [&[f32]; 3],
    runs: &[TetherRun],
    bound: &[f32],
    xyz: [&mut [f32]; 3],
) {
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
pub(super) fn tether_pull(x: f32, y: f32, z: f32, c: Vec3, bound: f32) -> (f32, f32, f32) {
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
    pub(super) end: u32,
    pub(super) first: u32,
    pub(super) step: u32,
}

/// The mean run length over which [`TetherPlan::runs`] pays: below it the
/// loop per run costs more than the gather it saves.
pub(super) const MIN_TETHER_RUN: usize = 16;

impl TetherPlan {
    pub(super) fn find_runs(&self, dims: Dims) -> Vec<Option<Vec<TetherRun>>> {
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
pub(super) fn tether_runs_of(ids: &[u32]) -> Vec<TetherRun> {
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
