//! `CreateGarment`: a sewing pattern's text read (`twill_sim::pattern`) and
//! made one garment fabric (`Pattern::garment`), checked; and a garment's
//! panels and seams as `FabricInfo.garment` shows them.

use twill_proto::v1 as pb;
use twill_sim::{FabricSpec, Model};

use super::{ApiError, ApiResult, ContactSpec, CreateCmd, name, number};

/// Default weave-point spacing of a garment, m.
pub const GARMENT_SPACING_M: f32 = 0.01;

pub(super) fn create_garment(c: &pb::CreateGarment) -> ApiResult<CreateCmd> {
    let field = |f: &str| format!("create_garment.{f}");
    let (preset_name, preset) = super::fabric::preset_named(&c.preset, &field("preset"))?;
    let spacing = match c.spacing_m {
        0.0 => GARMENT_SPACING_M,
        v => number(v, &field("spacing_m"), 0.002..=0.05)?,
    };
    let sew = match c.sew_seconds {
        0.0 => twill_sim::pattern::SEW_SECONDS,
        v => number(
            v,
            &field("sew_seconds"),
            0.0..=twill_sim::garment::MAX_SEW_SECONDS,
        )?,
    };
    let pattern = twill_sim::pattern::parse_pattern(&c.pattern_json)
        .map_err(|e| ApiError::invalid(field(&format!("pattern_json.{}", e.at)), e.message))?;
    let mut spec = pattern
        .garment(&preset, spacing)
        .map_err(|e| ApiError::invalid(field(&format!("pattern_json.{}", e.field)), e.message))?;
    spec.garment.as_mut().expect("a garment").sew_seconds = sew;
    let contact = match &c.contact {
        None => Some(ContactSpec {
            self_contact: true,
            thickness_m: None,
            friction: 0.4,
        }),
        Some(_) => super::contact(c.contact.as_ref(), &field("contact"))?,
    };
    Ok(CreateCmd {
        name: name(&c.name, &field("name"))?,
        preset: preset_name.to_owned(),
        model: Model::Pair,
        spec,
        pin_edge: None,
        contact,
        warnings: Vec::new(),
    })
}

/// A garment's panels and seams for `FabricInfo.garment`; `None` for a
/// fabric that is not one.
pub fn garment_info(spec: &FabricSpec) -> Option<pb::GarmentInfo> {
    let g = spec.garment.as_ref()?;
    Some(pb::GarmentInfo {
        panels: (g.panels.iter())
            .map(|p| pb::GarmentPanel {
                name: p.name.clone(),
                first_column: p.first_column,
                columns: p.columns,
                outline: p.outline.iter().flatten().copied().collect(),
            })
            .collect(),
        seams: (g.seams.iter())
            .map(|s| pb::GarmentSeam {
                name: s.name.clone(),
                ends: s.stitches.iter().flatten().copied().collect(),
            })
            .collect(),
        sew_seconds: g.sew_seconds,
    })
}
