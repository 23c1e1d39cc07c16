//! A solver's whole state out and in ([`FabricState`]), bit-exact.

use super::CpuSolver;
use crate::error::{CommandError, CommandResult};
use crate::params::MAX_STATE_COORDINATE_M;
use crate::state::{FabricState, STATE_VERSION};

impl CpuSolver {
    pub(super) fn save_state(&self) -> FabricState {
        FabricState {
            version: STATE_VERSION,
            model: self.model,
            spec: self.spec.clone(),
            params: self.params,
            tick: self.tick,
            time_s: self.time_s,
            positions: self.lattice.pos.clone(),
            previous: self.lattice.prev.clone(),
            connectivity: self.conn.clone(),
            pins: self.pins.iter().map(|(&id, p)| (id, p.clone())).collect(),
            next_pin_id: self.next_pin_id,
            overloaded: self.overloaded.iter().map(|(&l, &n)| (l, n)).collect(),
            sewing_from_s: self.sewing_from_s,
        }
    }

    pub(super) fn load_state(&mut self, state: &FabricState) -> CommandResult<()> {
        if state.version != STATE_VERSION {
            return Err(CommandError::StateMismatch(format!(
                "version {} (this build reads {STATE_VERSION})",
                state.version
            )));
        }
        let mut fresh = CpuSolver::new(state.spec.clone(), state.model, state.params)?;
        let dims = fresh.dims();
        if state.positions.len() != dims.len() || state.previous.len() != dims.len() {
            return Err(CommandError::StateMismatch(
                "position buffers do not match the spec's size".into(),
            ));
        }
        // Positions the tick can step: a coordinate that is not a number,
        // or so far out that the tick overflows, would roll every tick
        // back, a frozen fabric.
        let steppable = |v: &f32| v.is_finite() && v.abs() < MAX_STATE_COORDINATE_M;
        let bad = |buf: &[f32]| buf.iter().position(|v| !steppable(v));
        if let Some(i) = bad(&state.positions).or(bad(&state.previous)) {
            return Err(CommandError::OutOfRange {
                field: "state.positions",
                message: format!(
                    "component {i} is {} (previous {}): every coordinate must be finite and within ±{MAX_STATE_COORDINATE_M} m",
                    state.positions[i], state.previous[i]
                ),
            });
        }
        if !state.time_s.is_finite() || state.time_s < 0.0 {
            return Err(CommandError::OutOfRange {
                field: "state.time_s",
                message: format!("{} is not a time", state.time_s),
            });
        }
        if state.connectivity.size() != (dims.m, dims.n) {
            return Err(CommandError::StateMismatch(
                "connectivity does not match the spec's size".into(),
            ));
        }
        if state.connectivity.seam_ends() != fresh.conn.seam_ends() {
            return Err(CommandError::StateMismatch(
                "the connectivity's stitches are not the garment's".into(),
            ));
        }
        if !(state.sewing_from_s.is_finite() && state.sewing_from_s <= state.time_s) {
            return Err(CommandError::OutOfRange {
                field: "state.sewing_from_s",
                message: format!("{} is not a time up to time_s", state.sewing_from_s),
            });
        }
        for (id, pin) in &state.pins {
            fresh.point_in_range(pin.pin.s, pin.pin.t)?;
            if pin.offsets.iter().any(|&(sp, _)| sp >= dims.species) || *id >= state.next_pin_id {
                return Err(CommandError::StateMismatch(format!(
                    "pin {id} does not fit"
                )));
            }
        }
        fresh.lattice.pos.clone_from(&state.positions);
        fresh.lattice.prev.clone_from(&state.previous);
        fresh.conn = state.connectivity.clone();
        fresh.pins = state.pins.iter().cloned().collect();
        fresh.next_pin_id = state.next_pin_id;
        for &(link, _) in &state.overloaded {
            fresh.conn.check(link)?;
        }
        fresh.overloaded = state.overloaded.iter().copied().collect();
        fresh.tick = state.tick;
        fresh.time_s = state.time_s;
        fresh.sewing_from_s = state.sewing_from_s;
        fresh.refresh_gains(0, dims.m, 0, dims.n);
        fresh.rebuild_inv_mass();
        // Contact is this solver's setting, not the state's.
        fresh.contact = self.contact;
        fresh.neighbours = std::mem::take(&mut self.neighbours);
        *self = fresh;
        Ok(())
    }
}
