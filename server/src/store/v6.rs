//! Snapshots of format version 6, from builds before garments: the same
//! shapes as format 7 with each fabric's spec lacking `garment`, its
//! connectivity lacking stitches and its state lacking `sewing_from_s`.
//! Postcard has no field names or defaults, so they are read through this
//! mirror; the fabrics of formats 1 to 5 come through its `Conn` and
//! `State` too (generic over their spec's mirror). Each restores as the
//! fabric it was, with no seams.

use serde::Deserialize;
use twill_sim::state::PinState;
use twill_sim::{
    Collider, Connectivity, Draft, Edge, FabricSpec, FabricState, LinkId, Material, Model, PinId,
    Placement, Shape, SimParams, Wind,
};

use super::{FabricSnapshot, SNAPSHOT_VERSION, SessionSnapshot};

/// The version-6 snapshot's `version` field.
pub(super) const VERSION: u32 = 6;

/// A connectivity before stitches.
#[derive(Deserialize)]
pub(super) struct Conn {
    m: usize,
    n: usize,
    weft: Vec<u8>,
    warp: Vec<u8>,
}

impl From<Conn> for Connectivity {
    fn from(c: Conn) -> Connectivity {
        Connectivity::from_matrices(c.m, c.n, c.weft, c.warp)
    }
}

/// A fabric's spec before `garment`.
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
    outline: Option<Vec<[f32; 2]>>,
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
            outline: s.outline,
            garment: None,
        }
    }
}

#[derive(Deserialize)]
struct State<S> {
    version: u32,
    model: Model,
    spec: S,
    params: SimParams,
    tick: u64,
    time_s: f64,
    positions: Vec<f32>,
    previous: Vec<f32>,
    connectivity: Conn,
    pins: Vec<(PinId, PinState)>,
    next_pin_id: PinId,
    overloaded: Vec<(LinkId, u32)>,
}

/// A fabric of formats 2 to 6, its spec read through the mirror `S`.
#[derive(Deserialize)]
pub(super) struct Fabric<S> {
    id: u32,
    name: String,
    preset: String,
    pin_edge: Option<Edge>,
    state: State<S>,
}

impl<S: Into<FabricSpec>> From<Fabric<S>> for FabricSnapshot {
    fn from(f: Fabric<S>) -> FabricSnapshot {
        let s = f.state;
        FabricSnapshot {
            id: f.id,
            name: f.name,
            preset: f.preset,
            pin_edge: f.pin_edge,
            state: FabricState {
                version: s.version,
                model: s.model,
                spec: s.spec.into(),
                params: s.params,
                tick: s.tick,
                time_s: s.time_s,
                positions: s.positions,
                previous: s.previous,
                connectivity: s.connectivity.into(),
                pins: s.pins,
                next_pin_id: s.next_pin_id,
                overloaded: s.overloaded,
                sewing_from_s: 0.0,
            },
        }
    }
}

pub(super) fn fabrics<S: Into<FabricSpec>>(f: Vec<Fabric<S>>) -> Vec<FabricSnapshot> {
    f.into_iter().map(Into::into).collect()
}

/// A session of format 6, or of format 5 with `S` its spec mirror.
#[derive(Deserialize)]
pub(super) struct Session<S = Spec> {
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
    fabrics: Vec<Fabric<S>>,
    next_fabric: u32,
    moved_from: Vec<(u32, Shape)>,
    bodies: Vec<std::sync::Arc<twill_sim::Body>>,
    contact: Vec<(u32, twill_sim::Contact)>,
    poses: Vec<(u32, Vec<glam::Vec3>)>,
    posed_from: Vec<(u32, Vec<glam::Vec3>)>,
    skins: Vec<(String, twill_sim::body::Skin)>,
}

impl<S: Into<FabricSpec>> From<Session<S>> for SessionSnapshot {
    fn from(s: Session<S>) -> SessionSnapshot {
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
