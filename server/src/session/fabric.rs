//! A fabric as the session keeps it: its solver, its keyframe for deltas,
//! its last tick's statistics, and how it reads on the wire.

use axum::body::Bytes;
use twill_proto::codec::Grid;
use twill_proto::v1 as pb;
use twill_sim::{Edge, Model, Solver};

use crate::api::{self, ApiError, ApiResult};

use super::*;

/// The particles of `spec` under `model`.
pub(super) fn particle_count(spec: &twill_sim::FabricSpec, model: Model) -> u64 {
    (spec.pair_count() * model.species()) as u64
}

/// A fabric's current keyframe, the base its deltas are coded against.
pub(super) struct Keyframe {
    pub(super) id: u64,
    /// The `Session::rounds` it was made at.
    pub(super) made_round: u64,
    pub(super) grid: Grid,
    pub(super) q: Vec<u16>,
    pub(super) bytes: Bytes,
    /// Its coded data, bytes.
    pub(super) data_len: usize,
    /// A delta against it coded larger than it: the next frame is a new
    /// keyframe.
    pub(super) outgrown: bool,
}

/// A fabric of the session.
pub(super) struct SessionFabric {
    pub(super) id: u32,
    pub(super) name: String,
    pub(super) preset: String,
    pub(super) solver: Box<dyn Solver>,
    pub(super) pin_edge: Option<Edge>,
    /// Its particles, held against the server's limit while it lives.
    pub(super) budget: ParticleBudget,
    pub(super) keyframe: Option<Keyframe>,
    pub(super) next_keyframe: u64,
    pub(super) stats: pb::TickStats,
    /// Bumped whenever links or the draft change: geometry topology follows it.
    pub(super) topology: u64,
}

impl SessionFabric {
    pub(super) fn m(&self) -> usize {
        self.solver.spec().warp_count
    }

    pub(super) fn pins(&self) -> Vec<pb::PinState> {
        self.solver
            .pins()
            .into_iter()
            .map(|(id, p)| pb::PinState {
                pin_id: id,
                s: p.s as u32,
                t: p.t as u32,
                which: pin_which(p.which) as i32,
                target: p.target.map(vec3_to_proto),
            })
            .collect()
    }

    pub(super) fn info(&self) -> pb::FabricInfo {
        let spec = self.solver.spec();
        let model = self.solver.model();
        pb::FabricInfo {
            fabric_id: self.id,
            name: self.name.clone(),
            warp_count: spec.warp_count as u32,
            weft_count: spec.weft_count as u32,
            model: match model {
                Model::Pair => pb::Model::Pair,
                Model::Single => pb::Model::Single,
            } as i32,
            particles_per_point: model.species() as u32,
            warp_spacing_m: spec.warp_spacing_m,
            weft_spacing_m: spec.weft_spacing_m,
            yarn_diameter_m: spec.yarn_diameter_m,
            preset: self.preset.clone(),
            draft: Some(api::draft_to_proto(&spec.draft)),
            pins: self.pins(),
            torn: Some(link_indices(
                &self.solver.connectivity().broken(),
                spec.warp_count,
            )),
            contact: api::contact_to_proto(self.solver.contact()),
            outline: (spec.outline.iter().flatten()).flat_map(|p| *p).collect(),
            garment: crate::api::garment_info(spec),
        }
    }

    pub(super) fn check_point(&self, s: u32, t: u32, field: &str) -> ApiResult<()> {
        let spec = self.solver.spec();
        if s as usize >= spec.warp_count || t as usize >= spec.weft_count {
            return Err(ApiError::range(
                field,
                format!(
                    "weave point ({s},{t}) is outside the {}×{} fabric",
                    spec.warp_count, spec.weft_count
                ),
            ));
        }
        Ok(())
    }

    /// Every particle, weft species first, as the frame layout wants.
    pub(super) fn points(&self) -> Vec<[f32; 3]> {
        let p = self.solver.particles();
        p.weft
            .iter()
            .chain(p.warp.iter())
            .map(|v| v.to_array())
            .collect()
    }
}
