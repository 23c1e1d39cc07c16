//! Self- and fabric-on-fabric contact (`twill_sim::contact`): a fabric's
//! settings, and each tick's surfaces shared among the fabrics with it.

use std::sync::Arc;

use super::bodies::to_cpu;
use super::{Applied, outcome};
use crate::api::{ApiResult, ContactSpec};
use crate::session::{Session, SessionFabric};
use twill_proto::v1 as pb;

impl Session {
    pub(super) fn set_contact(&mut self, fabric: u32, contact: Option<ContactSpec>) -> Applied {
        let name = self.name.clone();
        let f = self.fabric(fabric, "set_contact.fabric_id")?;
        apply_contact(f, contact, &name)?;
        outcome(pb::Outcome {
            fabric_id: fabric,
            fabric: Some(f.info()),
            ..Default::default()
        })
    }

    /// Before a tick: each fabric with contact gets the surfaces of the
    /// other fabrics with contact, as they stand now.
    pub(in crate::session) fn share_surfaces(&mut self) {
        let with: Vec<u32> = (self.fabrics.values())
            .filter(|f| f.solver.contact().is_some())
            .map(|f| f.id)
            .collect();
        if with.len() < 2 {
            // Alone (or none): nothing to touch but itself.
            for id in with {
                if let Some(f) = self.fabrics.get_mut(&id) {
                    f.solver.set_neighbours(Vec::new());
                }
            }
            return;
        }
        let surfaces: Vec<Arc<twill_sim::Surface>> = (self.fabrics.values())
            .filter_map(|f| f.solver.contact_surface(f.id).map(Arc::new))
            .collect();
        for id in with {
            if let Some(f) = self.fabrics.get_mut(&id) {
                let others = surfaces.iter().filter(|s| s.fabric != id).cloned();
                f.solver.set_neighbours(others.collect());
            }
        }
    }
}

/// Turns contact on (moving a GPU fabric to the CPU) or off for `f`.
pub(in crate::session) fn apply_contact(
    f: &mut SessionFabric,
    contact: Option<ContactSpec>,
    session: &str,
) -> ApiResult<()> {
    let resolved = contact.map(|c| c.resolve(f.solver.spec(), f.solver.model()));
    if resolved.is_some() && f.solver.backend() != "cpu" {
        to_cpu(f)?;
        tracing::info!(
            session,
            fabric = f.id,
            "contact on: fabric moved from the GPU to the CPU"
        );
    }
    f.solver.set_contact(resolved)?;
    Ok(())
}
