//! `ContactSettings` read: self- and fabric-on-fabric contact for a fabric
//! (`twill_sim::contact`), its defaults filled in by the session, which
//! knows the fabric.

use twill_proto::v1 as pb;

use super::*;

/// Contact as a command asks for it; `None` thickness: the fabric's own.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactSpec {
    pub self_contact: bool,
    pub thickness_m: Option<f32>,
    pub friction: f32,
}

impl ContactSpec {
    /// The contact a fabric of `spec` under `model` gets.
    pub fn resolve(
        &self,
        spec: &twill_sim::FabricSpec,
        model: twill_sim::Model,
    ) -> twill_sim::Contact {
        let spacing = spec.warp_spacing_m.max(spec.weft_spacing_m);
        let mut c = twill_sim::Contact::for_fabric(
            spec.yarn_diameter_m,
            spacing,
            model == twill_sim::Model::Pair,
        );
        c.self_contact = self.self_contact;
        c.friction = self.friction;
        if let Some(t) = self.thickness_m {
            c.thickness_m = t;
        }
        c
    }
}

/// `ContactSettings` at `field`: `None` when off (or unset).
pub fn contact(c: Option<&pb::ContactSettings>, field: &str) -> ApiResult<Option<ContactSpec>> {
    let Some(c) = c.filter(|c| c.enabled) else {
        return Ok(None);
    };
    let thickness_m = match c.thickness_m {
        0.0 => None,
        t => Some(number(t, &format!("{field}.thickness_m"), 1e-5..=0.05)?),
    };
    let friction = match c.friction {
        None => 0.4,
        Some(f) => number(f, &format!("{field}.friction"), 0.0..=5.0)?,
    };
    Ok(Some(ContactSpec {
        self_contact: c.self_contact,
        thickness_m,
        friction,
    }))
}

/// A fabric's contact as the wire shows it.
pub fn contact_to_proto(c: Option<twill_sim::Contact>) -> Option<pb::ContactSettings> {
    c.map(|c| pb::ContactSettings {
        enabled: true,
        self_contact: c.self_contact,
        thickness_m: c.thickness_m,
        friction: Some(c.friction),
    })
}
