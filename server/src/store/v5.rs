//! Snapshots of format version 5, from builds before panels had outlines:
//! the same shapes as format 6 with each fabric's spec lacking `outline`.
//! Postcard has no field names or defaults, so they are read through this
//! mirror (and format 6's, `super::v6`); the fabrics of formats 2 to 4,
//! which are these too, come through it as well (`Spec`, `Fabric`). Each
//! restores as the whole rectangle it was.

use serde::Deserialize;
use twill_sim::{Draft, FabricSpec, Material, Placement};

use super::FabricSnapshot;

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

/// A format-5 session: format 6's with these fabrics.
pub(super) type Session = super::v6::Session<Spec>;
