//! The CPU solver's side of contact (`crate::contact`): its surface for
//! other fabrics, and each tick's point–cell pairs.

use super::*;
use crate::contact::Surface;
use crate::solver::lattice::ContactPlan;

impl CpuSolver {
    /// How far around its cells a surface is found: the thickness plus
    /// how far points may move this tick, at most a weave point's spacing.
    fn reach(&self, substeps: u32) -> f32 {
        let thickness = self.contact.map_or(0.0, |c| c.thickness_m);
        let spacing = self.spec.warp_spacing_m.max(self.spec.weft_spacing_m);
        thickness + self.lattice.tick_reach(substeps).min(spacing)
    }

    /// This fabric as others touch it, as the tick begins.
    pub(super) fn surface(&self, fabric: u32) -> Option<Surface> {
        let contact = self.contact?;
        let points = self.lattice.points_of(&self.lattice.pos);
        let before = self.lattice.points_of(&self.lattice.prev);
        let substeps = self.params.substeps as f32;
        let motion = (points.iter().zip(&before))
            .map(|(p, q)| (*p - *q) * substeps)
            .collect();
        Some(Surface::new(
            fabric,
            &self.conn,
            points,
            motion,
            contact,
            self.reach(self.params.substeps),
        ))
    }

    /// The tick's point–cell pairs, when contact is on and there is
    /// something to touch (its own cells, or a neighbour's).
    pub(super) fn plan_contact(&self, substeps: u32) -> Option<ContactPlan> {
        let contact = self.contact?;
        if !contact.self_contact && self.neighbours.is_empty() {
            return None;
        }
        let own = self.surface(u32::MAX)?;
        let reach = self.reach(substeps);
        let plan = self.lattice.plan_contact(own, &self.neighbours, reach);
        Some(plan)
    }
}
