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
        let info = api::body_info(&upload.body, upload.skin.as_deref());
        self.add_skinned_body(upload.body, upload.skin)?;
        outcome(pb::Outcome {
            body: Some(info),
            ..Default::default()
        })
    }

    /// [`Session::add_body`] with its skin, where it has one (it replaces
    /// the skin of the body it replaces).
    pub(crate) fn add_skinned_body(
        &mut self,
        body: Arc<Body>,
        skin: Option<Arc<twill_sim::body::Skin>>,
    ) -> ApiResult<()> {
        if let Some(s) = &skin
            && s.bind.len() != body.mesh().positions.len()
        {
            return Err(ApiError::invalid(
                "add_body.data",
                format!(
                    "body {:?}: a skin of {} vertices for a mesh of {}",
                    body.name,
                    s.bind.len(),
                    body.mesh().positions.len()
                ),
            ));
        }
        let name = body.name.clone();
        self.add_body(body)?;
        match skin {
            Some(skin) => self.skins.insert(name, skin),
            None => self.skins.remove(&name),
        };
        Ok(())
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
        self.skins.remove(&name);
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
            if f.solver.backend() != "cpu" {
                to_cpu(f)?;
                tracing::info!(session = %self.name, fabric = f.id, "a body is placed: fabric moved from the GPU to the CPU");
            }
        }
        Ok(())
    }

    /// Shares the session's bodies with the HTTP side (`GET …/bodies/{name}`).
    pub(in crate::session) fn publish_bodies(&self) {
        *self.bodies_out.lock().unwrap_or_else(|e| e.into_inner()) = self.bodies.clone();
    }
}

/// Moves fabric `f` to the CPU solver, its state bit for bit (`save` and
/// `load`): what bodies and contact need until the WGSL passes have them.
pub(in crate::session) fn to_cpu(f: &mut crate::session::SessionFabric) -> ApiResult<()> {
    let state = f.solver.save();
    let mut cpu = twill_sim::CpuSolver::new(state.spec.clone(), state.model, state.params)?;
    cpu.load(&state)?;
    cpu.set_contact(f.solver.contact())?;
    f.solver = Box::new(cpu);
    Ok(())
}

#[cfg(all(test, feature = "gpu"))]
mod tests {
    use std::sync::mpsc::channel;

    use glam::Vec3;

    use super::*;
    use crate::backend::{Backend, BackendKind};
    use crate::config::Config;
    use crate::session::{SERVER_CLIENT, ServerCtx};

    fn cube() -> Body {
        let v = (0..8)
            .map(|i| Vec3::new((i & 1) as f32, (i >> 1 & 1) as f32, (i >> 2 & 1) as f32))
            .collect();
        let t = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        let (mesh, _) = twill_sim::body::BodyMesh::new(v, t).unwrap();
        Body::new("cube", mesh, 0.05).unwrap()
    }

    fn validated(command: pb::client_message::Command) -> crate::api::Command {
        let msg = pb::ClientMessage {
            seq: 1,
            command: Some(command),
        };
        crate::api::validate(&msg).unwrap()
    }

    /// The WGSL passes do not collide with bodies: placing one moves the
    /// session's GPU fabrics to the CPU with their state bit for bit, and
    /// fabrics made after it start there.
    #[test]
    fn placing_a_body_moves_gpu_fabrics_to_the_cpu_bit_for_bit() {
        let backend = match Backend::select(BackendKind::Gpu) {
            Ok(b) => b,
            Err(e) if std::env::var_os("TWILL_REQUIRE_GPU").is_none() => {
                eprintln!("skipped: no GPU backend here ({e:#})");
                return;
            }
            Err(e) => panic!("{e:#}"),
        };
        let ctx = ServerCtx::with_backend(Config::default(), backend).unwrap();
        let (_, rx) = channel();
        let mut s = Session::new("gpu-bodies", rx, ctx);
        let create = || validated(pb::client_message::Command::CreateFabric(small_fabric()));
        s.apply(SERVER_CLIENT, create()).unwrap();
        let backend_of =
            |s: &Session| -> Vec<&str> { s.fabrics.values().map(|f| f.solver.backend()).collect() };
        assert_eq!(backend_of(&s), ["gpu"]);
        for _ in 0..5 {
            s.step();
        }
        let bits = |s: &Session| -> Vec<u32> {
            let p = s.fabrics.values().next().unwrap().solver.particles();
            (p.weft.iter().chain(&p.warp))
                .flat_map(|v| v.to_array())
                .map(f32::to_bits)
                .collect()
        };
        let before = bits(&s);
        s.add_body(Arc::new(cube())).unwrap();
        let place = pb::client_message::Command::AddCollider(pb::AddCollider {
            collider: Some(pb::Collider {
                shape: Some(pb::collider::Shape::Mesh(pb::BodyPlacement {
                    body: "cube".into(),
                    translation: Some(pb::Vec3 {
                        x: 5.0,
                        y: 0.0,
                        z: 0.0,
                    }),
                    rotation: None,
                })),
                thickness_m: 0.0,
                friction: 0.5,
            }),
        });
        s.apply(SERVER_CLIENT, validated(place)).unwrap();
        assert_eq!(backend_of(&s), ["cpu"]);
        assert_eq!(bits(&s), before);
        s.apply(SERVER_CLIENT, create()).unwrap();
        assert_eq!(backend_of(&s), ["cpu", "cpu"]);
        s.step();
    }

    fn small_fabric() -> pb::CreateFabric {
        pb::CreateFabric {
            warp_count: 16,
            weft_count: 16,
            pin_edge: pb::Edge::Top as i32,
            ..Default::default()
        }
    }
}
