//! The scene the fabrics share: wind and colliders.

use twill_sim::{Collider, Shape, Wind};

use super::{Applied, outcome};
use crate::api::{ApiError, ApiResult, ColliderSpec};
use crate::session::Session;
use twill_proto::v1 as pb;

impl Session {
    pub(super) fn set_wind(&mut self, w: Wind) -> Applied {
        self.scene.wind = w;
        Ok(None)
    }

    /// A collider of `spec`, its body (if it names one) looked up among
    /// the session's; `field` names it in a refusal.
    fn resolve(&self, spec: ColliderSpec, field: &str) -> ApiResult<Collider> {
        match spec {
            ColliderSpec::Shape(c) => Ok(c),
            ColliderSpec::Body {
                name,
                translation,
                rotation,
                thickness_m,
                friction,
            } => {
                let body = self.bodies.get(&name).ok_or_else(|| {
                    let known: Vec<&str> = self.bodies.keys().map(String::as_str).collect();
                    ApiError::not_found(
                        format!("{field}.mesh.body"),
                        format!("no body {name:?} in this session (it has: {known:?})"),
                    )
                })?;
                let c = Collider {
                    shape: Shape::Mesh {
                        body: body.clone(),
                        translation,
                        rotation,
                    },
                    thickness_m,
                    friction,
                };
                c.validate()?;
                Ok(c)
            }
        }
    }

    pub(super) fn add_collider(&mut self, spec: ColliderSpec) -> Applied {
        let c = self.resolve(spec, "add_collider.collider")?;
        let max = self.ctx.config.limits.max_colliders_per_session as usize;
        if self.scene.colliders.len() >= max {
            return Err(ApiError::new(
                pb::ErrorCode::LimitExceeded,
                "add_collider",
                format!(
                    "this session has {max} colliders, the limit (limits.max_colliders_per_session)"
                ),
            ));
        }
        self.bodies_to_cpu(&c)?;
        let id = self.next_collider;
        self.next_collider += 1;
        self.collider_ids.push(id);
        self.scene.colliders.push(c);
        outcome(pb::Outcome {
            collider_id: id,
            ..Default::default()
        })
    }

    pub(super) fn move_collider(&mut self, id: u32, spec: ColliderSpec) -> Applied {
        let i = self.collider_index(id, "move_collider.collider_id")?;
        let c = self.resolve(spec, "move_collider.collider")?;
        self.bodies_to_cpu(&c)?;
        let before = std::mem::replace(&mut self.scene.colliders[i], c);
        let same_body = match (&before.shape, &self.scene.colliders[i].shape) {
            (Shape::Mesh { body: a, .. }, Shape::Mesh { body: b, .. }) => a == b,
            _ => false,
        };
        if !same_body {
            // Another body (or none): the pose was of the old one.
            self.forget_pose(id);
        }
        // Moved twice before a tick: it moves from where the last tick left it.
        self.moved_from.entry(id).or_insert(before.shape);
        Ok(None)
    }

    pub(super) fn remove_collider(&mut self, id: u32) -> Applied {
        let i = self.collider_index(id, "remove_collider.collider_id")?;
        self.collider_ids.remove(i);
        self.scene.colliders.remove(i);
        self.moved_from.remove(&id);
        self.forget_pose(id);
        Ok(None)
    }

    /// Where collider `id` is in the scene's list, or a refusal naming `field`.
    pub(super) fn collider_index(&self, id: u32, field: &str) -> ApiResult<usize> {
        self.collider_ids
            .iter()
            .position(|&c| c == id)
            .ok_or_else(|| ApiError::not_found(field, format!("no collider {id}")))
    }
}
