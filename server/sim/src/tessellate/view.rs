//! [`FabricView`]: what tessellation reads of a fabric, and the lookups every scale uses.

use glam::Vec3;

use super::*;

/// What tessellation reads: the current particles and what they are woven of.
#[derive(Clone, Copy)]
pub struct FabricView<'a> {
    pub particles: &'a Particles,
    pub connectivity: &'a Connectivity,
    pub draft: &'a Draft,
    /// Rest distance between neighbouring warp yarns / weft yarns, m.
    pub spacing_m: (f32, f32),
    pub yarn_diameter_m: f32,
}

impl<'a> FabricView<'a> {
    /// `particles` (read from `solver`) with what `solver`'s fabric is woven
    /// of: its connectivity, draft, yarn spacing and diameter.
    pub fn of<S: crate::solver::Solver + ?Sized>(solver: &'a S, particles: &'a Particles) -> Self {
        let spec = solver.spec();
        FabricView {
            particles,
            connectivity: solver.connectivity(),
            draft: &spec.draft,
            spacing_m: (spec.warp_spacing_m, spec.weft_spacing_m),
            yarn_diameter_m: spec.yarn_diameter_m,
        }
    }
}

impl FabricView<'_> {
    pub(super) fn m(&self) -> usize {
        self.particles.m
    }

    pub(super) fn n(&self) -> usize {
        self.particles.n
    }

    /// Weft particle `(s,t)` (the particle itself in the single model).
    pub(super) fn weft(&self, s: usize, t: usize) -> Vec3 {
        self.particles.weft[t * self.m() + s]
    }

    pub(super) fn warp(&self, s: usize, t: usize) -> Vec3 {
        let p = self.particles;
        if p.warp.is_empty() {
            p.weft[t * p.m + s]
        } else {
            p.warp[t * p.m + s]
        }
    }

    /// The fabric normal at `(s,t)` from its intact neighbours' midpoints.
    pub(super) fn normal(&self, s: usize, t: usize) -> Vec3 {
        let (m, n, c) = (self.m(), self.n(), self.connectivity);
        let p = |s, t| self.particles.point(s, t);
        let here = p(s, t);
        let mut ts = Vec3::ZERO;
        if s + 1 < m && c.weft(s, t) {
            ts += p(s + 1, t) - here;
        }
        if s > 0 && c.weft(s - 1, t) {
            ts += here - p(s - 1, t);
        }
        let mut tt = Vec3::ZERO;
        if t + 1 < n && c.warp(s, t) {
            tt += p(s, t + 1) - here;
        }
        if t > 0 && c.warp(s, t - 1) {
            tt += here - p(s, t - 1);
        }
        ts.cross(tt).try_normalize().unwrap_or(Vec3::Z)
    }
}
