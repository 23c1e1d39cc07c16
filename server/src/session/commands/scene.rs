//! The scene the fabrics share: wind and colliders.

use twill_sim::{Collider, Wind};

use super::{Applied, outcome};
use crate::api::{ApiError, ApiResult};
use crate::session::Session;
use twill_proto::v1 as pb;

impl Session {
    pub(super) fn set_wind(&mut self, w: Wind) -> Applied {
        self.scene.wind = w;
        Ok(None)
    }

    pub(super) fn add_collider(&mut self, c: Collider) -> Applied {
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
        let id = self.next_collider;
        self.next_collider += 1;
        self.collider_ids.push(id);
        self.scene.colliders.push(c);
        outcome(pb::Outcome {
            collider_id: id,
            ..Default::default()
        })
    }

    pub(super) fn move_collider(&mut self, id: u32, c: Collider) -> Applied {
        let i = self.collider_index(id, "move_collider.collider_id")?;
        let before = std::mem::replace(&mut self.scene.colliders[i], c);
        // Moved twice before a tick: it moves from where the last tick left it.
        self.moved_from.entry(id).or_insert(before.shape);
        Ok(None)
    }

    pub(super) fn remove_collider(&mut self, id: u32) -> Applied {
        let i = self.collider_index(id, "remove_collider.collider_id")?;
        self.collider_ids.remove(i);
        self.scene.colliders.remove(i);
        self.moved_from.remove(&id);
        Ok(None)
    }

    /// Where collider `id` is in the scene's list, or a refusal naming `field`.
    fn collider_index(&self, id: u32, field: &str) -> ApiResult<usize> {
        self.collider_ids
            .iter()
            .position(|&c| c == id)
            .ok_or_else(|| ApiError::not_found(field, format!("no collider {id}")))
    }
}
