//! Snapshots of format version 4, from builds before bodies could be
//! posed: the same shapes as format 5 without `poses`, `posed_from` and
//! `skins`. Postcard has no field names or defaults, so they are read
//! through this mirror; a version-4 session restores with every body at
//! rest (as it ran).

use serde::Deserialize;
use twill_sim::{Collider, Shape, SimParams, Wind};

use super::{SNAPSHOT_VERSION, SessionSnapshot};

/// The version-4 snapshot's `version` field.
pub(super) const VERSION: u32 = 4;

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
    contact: Vec<(u32, twill_sim::Contact)>,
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
            contact: s.contact,
            poses: Vec::new(),
            posed_from: Vec::new(),
            skins: Vec::new(),
        }
    }
}
