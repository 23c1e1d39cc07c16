//! Snapshots of format version 1, from builds before the faithful solver:
//! the same shapes, but `SimParams` without `method` and `iterations` (and
//! fabric states of version 1). Postcard has no field names or defaults,
//! so an old snapshot is read through these mirrors and converted: a
//! session saved by an earlier build restores on the capped solver it ran
//! on, with nothing acknowledged lost across the upgrade.

use glam::Vec3;
use serde::Deserialize;
use twill_sim::state::PinState;
use twill_sim::{Collider, Edge, FabricState, LinkId, Method, Model, PinId, SimParams, Wind};

use super::{FabricSnapshot, SNAPSHOT_VERSION, SessionSnapshot};

/// The version-1 snapshot's `version` field.
pub(super) const VERSION: u32 = 1;

#[derive(Deserialize)]
struct Params {
    rate_hz: f32,
    substeps: u32,
    gravity: Vec3,
    damping: f32,
    strain_limit: f32,
    strain_iterations: u32,
    strain_relaxation: f32,
    air_density_kg_m3: f32,
    drag_coefficient: f32,
    lift_coefficient: f32,
    cap_stretch: f32,
    cap_shear: f32,
    cap_bend: f32,
    cap_interlace: f32,
}

impl From<Params> for SimParams {
    fn from(p: Params) -> SimParams {
        SimParams {
            rate_hz: p.rate_hz,
            substeps: p.substeps,
            gravity: p.gravity,
            damping: p.damping,
            strain_limit: p.strain_limit,
            strain_iterations: p.strain_iterations,
            strain_relaxation: p.strain_relaxation,
            air_density_kg_m3: p.air_density_kg_m3,
            drag_coefficient: p.drag_coefficient,
            lift_coefficient: p.lift_coefficient,
            cap_stretch: p.cap_stretch,
            cap_shear: p.cap_shear,
            cap_bend: p.cap_bend,
            cap_interlace: p.cap_interlace,
            method: Method::Capped,
            ..SimParams::default()
        }
    }
}

#[derive(Deserialize)]
struct State {
    _version: u32,
    model: Model,
    spec: super::v5::Spec,
    params: Params,
    tick: u64,
    time_s: f64,
    positions: Vec<f32>,
    previous: Vec<f32>,
    connectivity: super::v6::Conn,
    pins: Vec<(PinId, PinState)>,
    next_pin_id: PinId,
    overloaded: Vec<(LinkId, u32)>,
}

#[derive(Deserialize)]
struct Fabric {
    id: u32,
    name: String,
    preset: String,
    pin_edge: Option<Edge>,
    state: State,
}

#[derive(Deserialize)]
pub(super) struct Session {
    _version: u32,
    name: String,
    viewer_token: String,
    editor_token: String,
    tick: u64,
    params: Params,
    paused: bool,
    steps_pending: u32,
    wind: Wind,
    colliders: Vec<(u32, Collider)>,
    next_collider: u32,
    fabrics: Vec<Fabric>,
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
            params: s.params.into(),
            paused: s.paused,
            steps_pending: s.steps_pending,
            wind: s.wind,
            colliders: s.colliders,
            next_collider: s.next_collider,
            fabrics: s
                .fabrics
                .into_iter()
                .map(|f| FabricSnapshot {
                    id: f.id,
                    name: f.name,
                    preset: f.preset,
                    pin_edge: f.pin_edge,
                    state: FabricState {
                        version: twill_sim::state::STATE_VERSION,
                        model: f.state.model,
                        spec: f.state.spec.into(),
                        params: f.state.params.into(),
                        tick: f.state.tick,
                        time_s: f.state.time_s,
                        positions: f.state.positions,
                        previous: f.state.previous,
                        connectivity: f.state.connectivity.into(),
                        pins: f.state.pins,
                        next_pin_id: f.state.next_pin_id,
                        overloaded: f.state.overloaded,
                        sewing_from_s: 0.0,
                    },
                })
                .collect(),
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
