//! Creating, removing and resetting fabrics.

use twill_proto::v1 as pb;
use twill_sim::SimParams;

use super::{Applied, outcome};
use crate::api::{ApiError, CreateCmd};
use crate::session::budget::ParticleBudget;
use crate::session::fabric::particle_count;
use crate::session::{Session, SessionFabric};

use pb::ErrorCode;

impl Session {
    pub(super) fn create_fabric(&mut self, c: CreateCmd) -> Applied {
        let particles = particle_count(&c.spec, c.model);
        let limits = &self.ctx.config.limits;
        if self.fabrics.len() >= limits.max_fabrics_per_session as usize {
            return Err(ApiError::new(
                ErrorCode::LimitExceeded,
                "create_fabric",
                format!(
                    "this session has {} fabrics, the limit (limits.max_fabrics_per_session)",
                    self.fabrics.len()
                ),
            ));
        }
        self.check_draft(&c.spec.draft, "create_fabric.weave")?;
        let in_session = self.particles();
        if in_session + particles > limits.max_particles_per_session {
            return Err(ApiError::new(
                ErrorCode::LimitExceeded,
                "create_fabric.warp_count",
                format!(
                    "{particles} more particles would pass the session limit of {} ({in_session} in use)",
                    limits.max_particles_per_session
                ),
            ));
        }
        let server_max = limits.max_particles_per_server;
        let budget = ParticleBudget::take(&self.ctx, particles, server_max).map_err(|before| {
            ApiError::new(
                ErrorCode::LimitExceeded,
                "create_fabric.warp_count",
                format!(
                    "{particles} more particles would pass the server limit of {server_max} ({before} in use)"
                ),
            )
        })?;
        // A refusal from here drops the budget, which gives it back.
        // A garment holds its seams against the fabric's real stiffness: on
        // the capped solver the soft cloth beside a stitch tears instead.
        let params = if c.spec.garment.is_some() {
            SimParams {
                rate_hz: self.params.rate_hz,
                gravity: self.params.gravity,
                ..SimParams::faithful()
            }
        } else {
            self.params
        };
        let mut solver = self
            .ctx
            .backend
            .solver(
                c.spec,
                c.model,
                params,
                self.places_bodies() || c.contact.is_some(),
            )
            .map_err(ApiError::from)?;
        if let Some(e) = c.pin_edge {
            solver.pin_edge(e)?;
        }
        let contact = c.contact.map(|k| k.resolve(solver.spec(), solver.model()));
        solver.set_contact(contact)?;
        let id = self.next_fabric;
        self.next_fabric += 1;
        let name = if c.name.is_empty() {
            format!("fabric {id}")
        } else {
            c.name
        };
        let f = SessionFabric {
            id,
            name,
            preset: c.preset,
            solver,
            pin_edge: c.pin_edge,
            budget,
            keyframe: None,
            next_keyframe: 1,
            stats: pb::TickStats::default(),
            topology: 0,
        };
        let info = f.info();
        self.fabrics.insert(id, f);
        outcome(pb::Outcome {
            fabric_id: id,
            fabric: Some(info),
            ..Default::default()
        })
    }

    pub(super) fn remove_fabric(&mut self, id: u32) -> Applied {
        // Its particle budget goes back as it drops.
        self.fabrics.remove(&id).ok_or_else(|| {
            ApiError::not_found("remove_fabric.fabric_id", format!("no fabric {id}"))
        })?;
        for c in self.clients.values_mut() {
            c.base.remove(&id);
            if let Some(sub) = c.sub.as_mut() {
                sub.except.remove(&id);
            }
        }
        outcome(pb::Outcome {
            fabric_id: id,
            ..Default::default()
        })
    }

    /// Resets one fabric (`Some`) or all of them to their initial state.
    pub(super) fn reset(&mut self, which: Option<u32>) -> Applied {
        let ids: Vec<u32> = match which {
            Some(id) => vec![self.fabric(id, "reset.fabric_id")?.id],
            None => self.fabrics.keys().copied().collect(),
        };
        let mut info = None;
        for id in ids {
            let f = self.fabrics.get_mut(&id).expect("listed above");
            f.solver.reset();
            if let Some(e) = f.pin_edge {
                f.solver.pin_edge(e)?;
            }
            f.keyframe = None;
            info = Some(f.info());
            self.link_edits(id, self.tick + 1, &[], &[], true);
        }
        outcome(pb::Outcome {
            fabric_id: which.unwrap_or(0),
            fabric: if which.is_some() { info } else { None },
            ..Default::default()
        })
    }
}
