//! Snapshots of format version 3, from builds before fabrics had contact:
//! the same shapes as format 4 without `contact`. Postcard has no field
//! names or defaults, so they are read through this mirror; a version-3
//! session restores with no fabric in contact (as it ran).

use serde::Deserialize;
use twill_sim::{Collider, Shape, SimParams, Wind};

use super::{SNAPSHOT_VERSION, SessionSnapshot};

/// The version-3 snapshot's `version` field.
pub(super) const VERSION: u32 = 3;

#[derive(Deserialize)]
pub(super) struct Session {
    _version: u32,
    name: String,
    viewer_token: String,
    editor_token: String,
    tick: u64,
    params: SimParams,
    paused: bool,
    steps_pending: u32,
    wind: Wind,
    colliders: Vec<(u32, Collider)>,
    next_collider: u32,
    fabrics: Vec<super::v5::Fabric>,
    next_fabric: u32,
    moved_from: Vec<(u32, Shape)>,
    bodies: Vec<std::sync::Arc<twill_sim::Body>>,
}

impl From<Session> for SessionSnapshot {
    fn from(s: Session) -> SessionSnapshot {
        SessionSnapshot {
            version: SNAPSHOT_VERSION,
            name: s.name,
            viewer_token: s.viewer_token,
            editor_token: s.editor_token,
            tick: s.tick,
            params: s.params,
            paused: s.paused,
            steps_pending: s.steps_pending,
            wind: s.wind,
            colliders: s.colliders,
            next_collider: s.next_collider,
            fabrics: super::v5::fabrics(s.fabrics),
            next_fabric: s.next_fabric,
            moved_from: s.moved_from,
            bodies: s.bodies,
            contact: Vec::new(),
            poses: Vec::new(),
            posed_from: Vec::new(),
            skins: Vec::new(),
        }
    }
}
