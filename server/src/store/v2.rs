//! Snapshots of format version 2, from builds before colliders moved
//! within a tick: the same shapes as format 3 without `moved_from`.
//! Postcard has no field names or defaults, so they are read through this
//! mirror; a version-2 session restores with no collider in motion (as it
//! ran: every collider then jumped at the tick's start).

use serde::Deserialize;
use twill_sim::{Collider, SimParams, Wind};

use super::{SNAPSHOT_VERSION, SessionSnapshot};

/// The version-2 snapshot's `version` field.
pub(super) const VERSION: u32 = 2;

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
            moved_from: Vec::new(),
            bodies: Vec::new(),
            contact: Vec::new(),
            poses: Vec::new(),
            posed_from: Vec::new(),
            skins: Vec::new(),
        }
    }
}
