//! The GPU solver's seam with its host mirror (see `host.rs`): what it
//! uploads, and where the host's clock stands. Built with the GPU backend.

use std::collections::BTreeMap;

use super::*;
use crate::params::SimParams;
use crate::solver::lattice::{Lattice, TetherPlan};
use crate::solver::{Model, PinId};
use crate::state::PinState;

impl CpuSolver {
    pub(in crate::solver) fn model_kind(&self) -> Model {
        self.model
    }

    pub(in crate::solver) fn sim_params(&self) -> &SimParams {
        &self.params
    }

    /// The lattice: its layout, spring statics, gains and inverse masses.
    pub(in crate::solver) fn lattice(&self) -> &Lattice {
        &self.lattice
    }

    /// Where the particles are put when the GPU's positions are read back
    /// (for a command that needs them, a save, an energy).
    pub(in crate::solver) fn set_positions(&mut self, pos: Vec<f32>, prev: Vec<f32>) {
        self.lattice.pos = pos;
        self.lattice.prev = prev;
    }

    /// The tethers' plan and how many times it has been rebuilt (upload
    /// it when the count moves).
    pub(in crate::solver) fn tether_plan(&self) -> (&TetherPlan, u64) {
        (&self.tether_plan, self.tether_plan_generation)
    }

    /// Pin ids in the order of the tethers' anchor indices.
    pub(in crate::solver) fn tether_pins(&self) -> &[PinId] {
        &self.tether_pins
    }

    pub(in crate::solver) fn pin_states(&self) -> &BTreeMap<PinId, PinState> {
        &self.pins
    }

    /// Ticks run and simulated seconds, as the host counts them.
    pub(in crate::solver) fn clock(&self) -> (u64, f64) {
        (self.tick, self.time_s)
    }

    /// The rest layout, for a rollback past every checkpoint.
    pub(in crate::solver) fn lay_out_again(&mut self) {
        self.lay_out();
    }
}
