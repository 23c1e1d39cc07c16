//! `PoseBody`: a body collider re-posed (`api/pose.rs` decoded it). The
//! session keeps each posed collider's vertices; the next tick moves the
//! surface from where the last tick left it to the new pose
//! (`Scene.poses`, `twill_sim::body::pose`).

use std::sync::Arc;

use glam::Vec3;
use twill_sim::body::{PoseMotion, check_pose};
use twill_sim::{Body, Shape};

use super::Applied;
use crate::api::{ApiError, ApiResult, PoseSpec};
use crate::session::Session;
use twill_proto::v1 as pb;

impl Session {
    pub(super) fn pose_body(&mut self, id: u32, spec: PoseSpec) -> Applied {
        let i = self.collider_index(id, "pose_body.collider_id")?;
        let Shape::Mesh { body, .. } = &self.scene.colliders[i].shape else {
            return Err(ApiError::new(
                pb::ErrorCode::FailedPrecondition,
                "pose_body.collider_id",
                format!("collider {id} places no body: only a body can be posed"),
            ));
        };
        let body = body.clone();
        let next = match spec {
            PoseSpec::Rest => None,
            PoseSpec::Vertices {
                grid,
                delta,
                values,
                count,
            } => Some(streamed(&body, grid, delta, values, count)?),
            PoseSpec::Joints(joints) => Some(self.skinned(&body, &joints)?),
        };
        if let Some(p) = &next {
            check_pose(&body, p).map_err(|e| {
                ApiError::invalid("pose_body", format!("pose of collider {id}: {e}"))
            })?;
        }
        // Posed twice before a tick: it moves from where the last tick left it.
        let now = self.pose_of(id, &body);
        self.posed_from.entry(id).or_insert(now);
        match next {
            Some(p) => self.poses.insert(id, p.into()),
            None => self.poses.remove(&id),
        };
        self.publish_poses(Some(id));
        Ok(None)
    }

    /// Tags the pose of collider `changed` (every pose for `None`: a
    /// restore) as `ColliderState.pose`, and shares the poses with the
    /// HTTP side (`GET …/colliders/{id}/pose`); after any change to `poses`.
    /// Only the changed pose is hashed: a body streamed at 60 Hz beside
    /// another posed one rehashes its own vertices, not both.
    pub(in crate::session) fn publish_poses(&mut self, changed: Option<u32>) {
        match changed.map(|id| (id, self.poses.get(&id))) {
            Some((id, Some(p))) => {
                self.pose_tags.insert(id, pose_tag(p));
            }
            Some((id, None)) => {
                self.pose_tags.remove(&id);
            }
            None => {
                self.pose_tags = (self.poses.iter())
                    .map(|(&id, p)| (id, pose_tag(p)))
                    .collect();
            }
        }
        let shared = (self.poses.iter())
            .map(|(&id, p)| (id, (self.pose_tags[&id], p.clone())))
            .collect();
        *self.poses_out.lock().unwrap_or_else(|e| e.into_inner()) = shared;
    }

    /// Collider `id`'s `ColliderState.pose`: 0 at rest.
    pub(in crate::session) fn pose_tag(&self, id: u32) -> u32 {
        self.pose_tags.get(&id).copied().unwrap_or(0)
    }

    /// Collider `id`'s body's vertices as they stand (its rest where unposed).
    fn pose_of(&self, id: u32, body: &Body) -> Arc<[Vec3]> {
        match self.poses.get(&id) {
            Some(p) => p.clone(),
            None => body.mesh().positions.clone().into(),
        }
    }

    /// `body` skinned with `joints` (rotations by joint name).
    fn skinned(&self, body: &Body, joints: &[(String, glam::Quat)]) -> ApiResult<Vec<Vec3>> {
        let skin = self.skins.get(&body.name).ok_or_else(|| {
            ApiError::new(
                pb::ErrorCode::FailedPrecondition,
                "pose_body.joints",
                format!(
                    "body {:?} has no skin; pose it by vertices (its file had no glTF skin)",
                    body.name
                ),
            )
        })?;
        let rotations = (joints.iter().enumerate())
            .map(|(k, (name, q))| {
                let j = skin.joint(name).ok_or_else(|| {
                    ApiError::not_found(
                        format!("pose_body.joints.joints[{k}].joint"),
                        format!("body {:?}'s skin has no joint {name:?}", body.name),
                    )
                })?;
                Ok((j, *q))
            })
            .collect::<ApiResult<Vec<_>>>()?;
        Ok(skin.pose(&rotations))
    }

    /// Each collider's pose over the coming tick (`Scene.poses`), or empty
    /// where none is posed; the tick-start poses are spent.
    pub(in crate::session) fn take_poses(&mut self) -> Vec<Option<PoseMotion>> {
        if self.poses.is_empty() && self.posed_from.is_empty() {
            return Vec::new();
        }
        let from = std::mem::take(&mut self.posed_from);
        (self.collider_ids.iter().zip(&self.scene.colliders))
            .map(|(id, c)| {
                let Shape::Mesh { body, .. } = &c.shape else {
                    return None;
                };
                let to = self.poses.get(id).cloned();
                match (from.get(id), to) {
                    (None, None) => None,
                    (Some(f), None) => Some(PoseMotion {
                        from: f.clone(),
                        to: body.mesh().positions.clone().into(),
                    }),
                    (f, Some(t)) => Some(PoseMotion {
                        from: f.cloned().unwrap_or_else(|| t.clone()),
                        to: t,
                    }),
                }
            })
            .collect()
    }

    /// A collider no longer posed (removed, or placing another body).
    pub(in crate::session) fn forget_pose(&mut self, id: u32) {
        self.posed_from.remove(&id);
        if self.poses.remove(&id).is_some() {
            self.publish_poses(Some(id));
        }
    }
}

/// A pose's tag: the CRC-32 of its vertices' bits, never 0 (which means
/// at rest). A pose sent again unchanged keeps its tag.
fn pose_tag(vertices: &[Vec3]) -> u32 {
    crc32fast::hash(&crate::api::vertex_bytes(vertices)).max(1)
}

/// Positions from a streamed pose of `body`.
fn streamed(
    body: &Body,
    grid: twill_proto::codec::Grid,
    delta: bool,
    mut values: Vec<i32>,
    count: u32,
) -> ApiResult<Vec<Vec3>> {
    let field = "pose_body.vertices";
    let rest = &body.mesh().positions;
    if count as usize != rest.len() {
        return Err(ApiError::invalid(
            format!("{field}.vertex_count"),
            format!(
                "body {:?} has {} vertices; the pose has {count}",
                body.name,
                rest.len()
            ),
        ));
    }
    if delta {
        let points: Vec<[f32; 3]> = rest.iter().map(|p| p.to_array()).collect();
        let base = grid.quantize(&points).ok_or_else(|| {
            ApiError::range(
                format!("{field}.grid_min"),
                format!("body {:?}'s rest lies outside the delta's box", body.name),
            )
        })?;
        for (k, (v, b)) in values.iter_mut().zip(&base).enumerate() {
            *v += *b as i32;
            if !(0..=65535).contains(v) {
                return Err(ApiError::range(
                    format!("{field}.data"),
                    format!("value {k} of the delta lands at {v}, outside 0..=65535"),
                ));
            }
        }
    }
    let q: Vec<u16> = values.iter().map(|&v| v as u16).collect();
    Ok(grid
        .dequantize(&q)
        .into_iter()
        .map(Vec3::from_array)
        .collect())
}
