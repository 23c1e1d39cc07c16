//! Where the particles lie at rest, and a garment's seams: the stitches'
//! plan, how far they have closed, and the ones pulled open.

use glam::Vec3;

use super::CpuSolver;
use crate::connectivity::{Connectivity, LinkId};
use crate::solver::Model;
use crate::solver::lattice::{Lattice, SeamPlan, Sewing};
use crate::spec::FabricSpec;

/// Rest position of particle `sp` of `(s,t)` in the fabric's own frame: the
/// pair straddles the midplane by the crimp height, the weft on top (+z)
/// where the draft says `W = 0`. Rest lengths are measured here: a
/// garment's panels all lie in one plane, as cut, each point as its own
/// panel's placement leaves it unmeasured ([`layout_point`]).
pub(super) fn local_point(spec: &FabricSpec, model: Model, s: usize, t: usize, sp: usize) -> Vec3 {
    let mut z = 0.0;
    if model == Model::Pair {
        let half = 0.5 * spec.yarn_diameter_m;
        let warp_up = spec.draft.get(s as i64, t as i64);
        let weft_z = if warp_up { -half } else { half };
        z = if sp == 0 { weft_z } else { -weft_z };
    }
    Vec3::new(
        s as f32 * spec.warp_spacing_m,
        t as f32 * spec.weft_spacing_m,
        z,
    )
}

/// [`local_point`] where it starts, in the fabric's frame: a garment's
/// point in its panel's frame (its first column at the origin), placed
/// where the panel is.
fn layout_point(spec: &FabricSpec, model: Model, s: usize, t: usize, sp: usize) -> Vec3 {
    let p = local_point(spec, model, s, t, sp);
    match &spec.garment {
        None => p,
        Some(g) => {
            let panel = g.panel_of(s);
            let x0 = panel.first_column as f32 * spec.warp_spacing_m;
            panel
                .placement
                .world_from_fabric(p - Vec3::new(x0, 0.0, 0.0))
        }
    }
}

/// The connectivity of `spec` with everything connected (a garment's
/// stitches too).
pub(super) fn connected(spec: &FabricSpec) -> Connectivity {
    let (m, n) = (spec.warp_count, spec.weft_count);
    match &spec.garment {
        None => Connectivity::new(m, n),
        Some(g) => Connectivity::with_seams(m, n, g.stitches().collect()),
    }
}

impl CpuSolver {
    /// Particles at their rest layout, at rest; a garment's seams open
    /// there and start closing now.
    pub(super) fn lay_out(&mut self) {
        let dims = self.dims();
        for t in 0..dims.n {
            for s in 0..dims.m {
                for sp in 0..dims.species {
                    let p = self
                        .spec
                        .placement
                        .world_from_fabric(layout_point(&self.spec, self.model, s, t, sp));
                    Lattice::set_position(&mut self.lattice.pos, dims, s, t, sp, p);
                }
            }
        }
        self.lattice.prev.clone_from(&self.lattice.pos);
        self.sewing_from_s = self.time_s;
        if self.conn.seam_count() > 0 {
            let points = self.lattice.points_of(&self.lattice.pos);
            self.seams = SeamPlan::new(self.conn.seam_ends(), &points);
        }
    }

    /// How open the seams' targets stand at `time_s`: 1 at the layout,
    /// falling to 0 once sewn.
    pub(super) fn closing(&self, time_s: f64) -> f32 {
        let sew = self.spec.garment.as_ref().map_or(0.0, |g| g.sew_seconds) as f64;
        if sew <= 0.0 {
            return 0.0;
        }
        (1.0 - (time_s - self.sewing_from_s) / sew).clamp(0.0, 1.0) as f32
    }

    /// The substep's projections at `time_s`: the faithful solver's, with
    /// a garment's seams in each of its iterations (once without it).
    pub(super) fn project(&mut self, time_s: f64, tau: f32, gravity: glam::Vec3) {
        let seam_k = (self.spec.garment.as_ref()).map(|g| g.seam_stiffness_n_per_m);
        let (Some(k), false) = (seam_k, self.seams.ends.is_empty()) else {
            self.lattice.project_faithful(tau, gravity, None);
            return;
        };
        let closing = self.closing(time_s);
        self.seams.begin_substep();
        let mut sewing = Sewing {
            plan: &mut self.seams,
            conn: &self.conn,
            closing,
            alpha: 1.0 / (k * tau * tau),
        };
        self.lattice
            .project_faithful(tau, gravity, Some(&mut sewing));
    }

    /// Sewn stitches whose force, their stiffness times their opening at
    /// the tick's end, passes the garment's `seam_strength_n`, by number:
    /// they tear as links do, after a short hold. (Their XPBD multipliers
    /// over τ² would be the force of a converged solve; the faithful
    /// solver's two iterations leave them far below it: a seam pulled 6 cm
    /// open read 0.5 N.)
    pub(super) fn seams_past_tear(&self) -> Vec<LinkId> {
        let Some(g) = &self.spec.garment else {
            return Vec::new();
        };
        let opens = g.seam_strength_n / g.seam_stiffness_n_per_m;
        if self.seams.ends.is_empty() || !opens.is_finite() || self.closing(self.time_s) > 0.0 {
            return Vec::new();
        }
        let gaps = self.lattice.seam_gaps(&self.lattice.pos, &self.seams);
        (gaps.iter().enumerate())
            .filter(|&(k, &gap)| self.conn.seam(k) && gap > opens)
            .map(|(k, _)| LinkId::seam(k))
            .collect()
    }

    /// Each stitch's gap now (pair midpoints), by number.
    pub fn seam_gaps(&self) -> Vec<f32> {
        self.lattice.seam_gaps(&self.lattice.pos, &self.seams)
    }

    /// The holding stitches a cut severing `links` cuts too: those with an
    /// end on one of them (a blade across a seam cuts the thread there).
    pub(super) fn stitches_cut_with(&self, links: &[LinkId]) -> Vec<LinkId> {
        if self.conn.seam_count() == 0 {
            return Vec::new();
        }
        let m = self.dims().m;
        let mut ends = std::collections::BTreeSet::new();
        for &link in links {
            let (a, b) = self.conn.ends(link);
            ends.extend([(a.1 * m + a.0) as u32, (b.1 * m + b.0) as u32]);
        }
        (self.conn.seam_ends().iter().enumerate())
            .filter(|&(k, st)| self.conn.seam(k) && st.iter().any(|p| ends.contains(p)))
            .map(|(k, _)| LinkId::seam(k))
            .collect()
    }
}
