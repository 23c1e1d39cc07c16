//! The CPU solver's side of contact (`crate::contact`): its surface for
//! other fabrics, and each tick's point–cell pairs.

use super::*;
use crate::contact::Surface;
use crate::solver::lattice::ContactPlan;

impl CpuSolver {
    /// This fabric as others touch it, as the tick begins.
    pub(super) fn surface(&self, fabric: u32) -> Option<Surface> {
        let contact = self.contact?;
        let points = self.lattice.points_of(&self.lattice.pos);
        let before = self.lattice.points_of(&self.lattice.prev);
        let substeps = self.params.substeps as f32;
        let motion: Vec<Vec3> = (points.iter().zip(&before))
            .map(|(p, q)| (*p - *q) * substeps)
            .collect();
        let dt = self.params.tick_s();
        let fall = 0.5 * self.params.gravity * dt * dt;
        let mut surface = Surface::new(fabric, &self.conn, points, motion, fall, contact);
        surface.absent.clone_from(&self.lattice.absent);
        Some(surface)
    }

    /// The tick's point–cell pairs, when contact is on and there is
    /// something to touch (its own cells, or a neighbour's).
    pub(super) fn plan_contact(&self) -> Option<ContactPlan> {
        let contact = self.contact?;
        if !contact.self_contact && self.neighbours.is_empty() {
            return None;
        }
        let own = self.surface(u32::MAX)?;
        Some(self.lattice.plan_contact(own, &self.neighbours))
    }
}
