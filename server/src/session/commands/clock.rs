//! The session's clock: pause, resume, single steps, the tick rate.

use twill_proto::v1 as pb;
use twill_sim::SimParams;

use super::Applied;
use crate::api::ApiError;
use crate::session::Session;

use pb::ErrorCode;

impl Session {
    pub(super) fn pause(&mut self) -> Applied {
        self.paused = true;
        Ok(None)
    }

    pub(super) fn resume(&mut self) -> Applied {
        self.paused = false;
        self.steps_pending = 0;
        Ok(None)
    }

    /// `n` more ticks of a paused session.
    pub(super) fn step_paused(&mut self, n: u32) -> Applied {
        if !self.paused {
            return Err(ApiError::new(
                ErrorCode::FailedPrecondition,
                "step",
                "step needs a paused session (send Pause first)",
            ));
        }
        self.steps_pending = self.steps_pending.saturating_add(n);
        Ok(None)
    }

    pub(super) fn set_tick_rate(&mut self, rate_hz: f32) -> Applied {
        let params = SimParams {
            rate_hz,
            ..self.params
        };
        params.validate()?;
        for f in self.fabrics.values_mut() {
            // A garment keeps its own solver settings (`create_fabric`).
            let own = SimParams {
                rate_hz,
                ..*f.solver.params()
            };
            f.solver.set_params(own)?;
        }
        self.params = params;
        Ok(None)
    }
}
