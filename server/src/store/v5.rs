//! Snapshots of format version 5, from builds before panels had outlines:
//! the same shapes as format 6 with each fabric's spec lacking `outline`.
//! Postcard has no field names or defaults, so they are read through this
//! mirror (and format 6's, `super::v6`); the fabrics of formats 2 to 4,
//! which are these too, come through it as well (`Spec`, `Fabric`). Each
//! restores as the whole rectangle it was.

use serde::Deserialize;
use twill_sim::{Collider, Draft, FabricSpec, Material, Placement, Shape, SimParams, Wind};

use super::{FabricSnapshot, SNAPSHOT_VERSION, SessionSnapshot};

/// The version-5 snapshot's `version` field.
pub(super) const VERSION: u32 = 5;

/// A fabric's spec before `outline`.
#[derive(Deserialize)]
pub(super) struct Spec {
    warp_count: usize,
    weft_count: usize,
    warp_spacing_m: f32,
    weft_spacing_m: f32,
    yarn_diameter_m: f32,
    material: Material,
    draft: Draft,
    placement: Placement,
}

impl From<Spec> for FabricSpec {
    fn from(s: Spec) -> FabricSpec {
        FabricSpec {
            warp_count: s.warp_count,
            weft_count: s.weft_count,
            warp_spacing_m: s.warp_spacing_m,
            weft_spacing_m: s.weft_spacing_m,
            yarn_diameter_m: s.yarn_diameter_m,
            material: s.material,
            draft: s.draft,
            placement: s.placement,
            outline: None,
            garment: None,
        }
    }
}

/// A fabric of formats 2 to 5.
pub(super) type Fabric = super::v6::Fabric<Spec>;

/// Fabrics of formats 2 to 5.
pub(super) fn fabrics(f: Vec<Fabric>) -> Vec<FabricSnapshot> {
    super::v6::fabrics(f)
}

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
    fabrics: Vec<Fabric>,
    next_fabric: u32,
    moved_from: Vec<(u32, Shape)>,
    bodies: Vec<std::sync::Arc<twill_sim::Body>>,
    contact: Vec<(u32, twill_sim::Contact)>,
    poses: Vec<(u32, Vec<glam::Vec3>)>,
    posed_from: Vec<(u32, Vec<glam::Vec3>)>,
    skins: Vec<(String, twill_sim::body::Skin)>,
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
            fabrics: fabrics(s.fabrics),
            next_fabric: s.next_fabric,
            moved_from: s.moved_from,
            bodies: s.bodies,
            contact: s.contact,
            poses: s.poses,
            posed_from: s.posed_from,
            skins: s.skins,
        }
    }
}
