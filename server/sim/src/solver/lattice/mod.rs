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
//!
//! **Passes**, one file each, in the order of a substep (each mirrors one
//! shader of `shaders/`): `mids.rs` (pair midpoints), `wind.rs` (the wind
//! grid and aerodynamic forces), `interlace.rs` (the interlace spring),
//! `integrate.rs` (every force, gathered, and the Verlet step),
//! `strain.rs` (strain limiting, with `transpose.rs` for its SIMD lanes),
//! `tethers.rs`, `collide.rs`, `contact.rs` (self- and fabric-on-fabric
//! contact, no shader yet), and on the last substep `measure.rs`.
//! `simd.rs` holds the slice arithmetic they share.

mod collide;
mod contact;
mod faithful;
mod integrate;
mod interlace;
mod measure;
mod mids;
mod seams;
mod simd;
mod strain;
#[cfg(test)]
mod tests;
mod tethers;
mod transpose;
mod wind;

use glam::Vec3;

use super::coefficients::SpringCoeff;

use crate::connectivity::{Connectivity, LinkDir};
use crate::scene::{Placed, Wind};

// The passes' items, for one another (each file `use super::*`).
use interlace::*;
use simd::*;
use strain::*;
use transpose::*;
use wind::*;

pub(crate) use contact::ContactPlan;
pub(crate) use faithful::Faithful;
use faithful::FaithfulScratch;
pub(crate) use seams::{SeamPlan, Sewing};
pub(crate) use tethers::TetherPlan;
pub(crate) use wind::WIND_GRID;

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

    /// The x, y and z runs of species `sp` in row `t` of `buf`.
    #[inline]
    pub fn xyz<'a>(&self, buf: &'a [f32], t: usize, sp: usize) -> [&'a [f32]; 3] {
        xyz(buf, [0, 1, 2].map(|c| self.at(t, sp, c)), self.m)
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
    /// Solved as constraints by the faithful solver, not as forces: the
    /// force pass skips the group.
    pub solved: bool,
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
            // Stitches are their own pass (`seams.rs`), no spring group.
            GroupKind::Stretch(LinkDir::Seam) | GroupKind::Bend(LinkDir::Seam) => false,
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
    /// Rest distance between weave points along `s` and along `t`, m.
    pub rest_spacing: [f32; 2],
    /// The faithful solver's constants; `None` for the capped one.
    pub faithful: Option<Faithful>,
    faithful_scratch: FaithfulScratch,
    /// Per weave point (row-major), outside a panel's outline
    /// (`crate::clip`); empty where the fabric has none.
    pub absent: Vec<bool>,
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
            rest_spacing: [0.0; 2],
            faithful: None,
            faithful_scratch: FaithfulScratch::default(),
            absent: Vec::new(),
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

    pub(crate) fn static_row_len(&self) -> usize {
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

    /// Rotate the Verlet buffers: prev ← pos ← next.
    pub fn advance(&mut self) {
        std::mem::swap(&mut self.prev, &mut self.pos);
        std::mem::swap(&mut self.pos, &mut self.next);
    }
}

/// Fabrics of fewer weave points than this (up to 31²) tick on one thread.
/// At 24² (the demo) a second thread gave +25 % substeps per second for
/// +60 % CPU time (`twill bench --sizes 24 --threads 1` against
/// `--threads 2` under `time`, 2-core machine), and one thread already
/// runs a 60 Hz tick of 8 substeps in under 3 ms; the CPU is better spent
/// on other sessions and the network. The result does not depend on it: no
/// pass's result depends on how its rows are split.
const SERIAL_BELOW_POINTS: usize = 1024;
