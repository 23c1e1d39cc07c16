//! Pins: placing, moving and removing them.

use std::collections::BTreeSet;

use glam::Vec3;
use twill_proto::v1 as pb;
use twill_sim::Pin;

use super::{Applied, outcome};
use crate::api::{ApiError, PinCmd};
use crate::session::Session;

use pb::ErrorCode;

impl Session {
    pub(super) fn pin(&mut self, p: PinCmd) -> Applied {
        let max = self.ctx.config.limits.max_pins_per_fabric as usize;
        let f = self.fabric(p.fabric, "pin.fabric_id")?;
        let spec = f.solver.spec();
        let adding = match p.edge {
            Some(_) => spec.warp_count.max(spec.weft_count),
            None => 1,
        };
        let pinned = f.solver.pins().len();
        if pinned + adding > max {
            return Err(ApiError::new(
                ErrorCode::LimitExceeded,
                "pin",
                format!(
                    "fabric {} has {pinned} pins; {adding} more would pass the limit of {max} (limits.max_pins_per_fabric)",
                    p.fabric
                ),
            ));
        }
        let ids = match p.edge {
            Some(edge) => f.solver.pin_edge(edge)?,
            None => {
                f.check_point(p.s, p.t, "pin.s")?;
                vec![f.solver.pin(Pin {
                    s: p.s as usize,
                    t: p.t as usize,
                    which: p.which,
                    target: p.target,
                })?]
            }
        };
        outcome(pb::Outcome {
            fabric_id: p.fabric,
            pin_ids: ids,
            ..Default::default()
        })
    }

    pub(super) fn move_pin(&mut self, fabric: u32, pin: u32, target: Vec3) -> Applied {
        let f = self.fabric(fabric, "move_pin.fabric_id")?;
        f.solver
            .move_pin(pin, target)
            .map_err(|e| relabel(e.into(), "move_pin.pin_id"))?;
        Ok(None)
    }

    pub(super) fn unpin(&mut self, fabric: u32, pins: Vec<u32>) -> Applied {
        let f = self.fabric(fabric, "unpin.fabric_id")?;
        let known: BTreeSet<u32> = f.solver.pins().into_iter().map(|(id, _)| id).collect();
        if let Some(bad) = pins.iter().find(|id| !known.contains(id)) {
            return Err(ApiError::not_found(
                "unpin.pin_ids",
                format!("no pin {bad} on fabric {fabric}"),
            ));
        }
        for id in pins {
            f.solver.unpin(id)?;
        }
        Ok(None)
    }
}

/// A solver's not-found error, renamed to the wire field that named it.
fn relabel(mut e: ApiError, field: &str) -> ApiError {
    if e.code == ErrorCode::NotFound {
        e.field = field.to_owned();
    }
    e
}
