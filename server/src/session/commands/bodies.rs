//! The session's bodies: added (uploaded, or from a scenario) and removed.
//! Colliders place them by name (`scene.rs`); the HTTP side reads them
//! through [`Session::bodies_out`] to serve their meshes.

use std::sync::Arc;

use twill_sim::{Body, Collider, Shape, Solver};

use super::{Applied, outcome};
use crate::api::{self, ApiError, ApiResult, BodyUpload};
use crate::session::Session;
use twill_proto::v1 as pb;

impl Session {
    /// The collider ids that place body `name`.
    fn placing(&self, name: &str) -> Vec<u32> {
        self.collider_ids
            .iter()
            .zip(&self.scene.colliders)
            .filter(|(_, c)| matches!(&c.shape, Shape::Mesh { body, .. } if body.name == name))
            .map(|(&id, _)| id)
            .collect()
    }

    /// Adds `body` to the session's bodies (replacing one of its name that
    /// no collider places), within `limits.max_bodies_per_session`.
    pub(crate) fn add_body(&mut self, body: Arc<Body>) -> ApiResult<()> {
        let placing = self.placing(&body.name);
        if !placing.is_empty() {
            return Err(ApiError::new(
                pb::ErrorCode::FailedPrecondition,
                "add_body.name",
                format!(
                    "body {:?} is placed by collider {placing:?}; remove it first",
                    body.name
                ),
            ));
        }
        let max = self.ctx.config.limits.max_bodies_per_session as usize;
        if !self.bodies.contains_key(&body.name) && self.bodies.len() >= max {
            return Err(ApiError::new(
                pb::ErrorCode::LimitExceeded,
                "add_body",
                format!(
                    "this session has {max} bodies, the limit (limits.max_bodies_per_session); remove one first"
                ),
            ));
        }
        self.bodies.insert(body.name.clone(), body);
        self.publish_bodies();
        Ok(())
    }

    pub(super) fn upload_body(&mut self, upload: BodyUpload) -> Applied {
        let info = api::body_info(&upload.body);
        self.add_body(upload.body)?;
        outcome(pb::Outcome {
            body: Some(info),
            ..Default::default()
        })
    }

    pub(super) fn remove_body(&mut self, name: String) -> Applied {
        if !self.bodies.contains_key(&name) {
            let known: Vec<&str> = self.bodies.keys().map(String::as_str).collect();
            return Err(ApiError::not_found(
                "remove_body.name",
                format!("no body {name:?} in this session (it has: {known:?})"),
            ));
        }
        let placing = self.placing(&name);
        if !placing.is_empty() {
            return Err(ApiError::new(
                pb::ErrorCode::FailedPrecondition,
                "remove_body.name",
                format!("body {name:?} is placed by collider {placing:?}; remove it first"),
            ));
        }
        self.bodies.remove(&name);
        self.publish_bodies();
        Ok(None)
    }

    /// Whether a collider of the scene places a body.
    pub(in crate::session) fn places_bodies(&self) -> bool {
        (self.scene.colliders.iter()).any(|c| matches!(c.shape, Shape::Mesh { .. }))
    }

    /// Before `c` places a body: fabrics on the GPU move to the CPU, state
    /// and all (bit for bit: `save`/`load`), since the WGSL passes do not
    /// collide with bodies yet. They stay there.
    pub(super) fn bodies_to_cpu(&mut self, c: &Collider) -> ApiResult<()> {
        if !matches!(c.shape, Shape::Mesh { .. }) {
            return Ok(());
        }
        for f in self.fabrics.values_mut() {
            if f.solver.backend() == "cpu" {
                continue;
            }
            let state = f.solver.save();
            let mut cpu = twill_sim::CpuSolver::new(state.spec.clone(), state.model, state.params)?;
            cpu.load(&state)?;
            f.solver = Box::new(cpu);
            tracing::info!(session = %self.name, fabric = f.id, "a body is placed: fabric moved from the GPU to the CPU");
        }
        Ok(())
    }

    /// Shares the session's bodies with the HTTP side (`GET …/bodies/{name}`).
    pub(in crate::session) fn publish_bodies(&self) {
        *self.bodies_out.lock().unwrap_or_else(|e| e.into_inner()) = self.bodies.clone();
    }
}
