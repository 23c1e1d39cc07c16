//! Seams (mirrors `shaders/seams.wgsl`): each holding stitch of a garment
//! ([`crate::garment`]) pulls its two weave points toward its target gap,
//! an XPBD distance constraint (Macklin et al. 2016) on the points'
//! midpoints with compliance `1/k`, one projection per substep (Macklin et
//! al. 2019, "small steps": the multiplier starts from zero each substep).
//! A point moves its particles together, so a seam joins the two faces
//! of a pair as they lie.
//!
//! The stitches run in colours, no two of a colour sharing a point, and in
//! a fixed order within each: the CPU visits them in that order, the GPU
//! runs a colour at a time, and both give the same bits.

use glam::Vec3;

use super::*;

/// The stitches as the pass reads them, in pass order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SeamPlan {
    /// Weave points (row-major) each joins.
    pub ends: Vec<[u32; 2]>,
    /// Its number in the connectivity.
    pub index: Vec<u32>,
    /// Its gap at the layout, m (sewing closes it to zero).
    pub open: Vec<f32>,
    /// Where each colour starts in `ends`, and where the last ends.
    pub colours: Vec<u32>,
    /// Each stitch's pull this substep so far (its XPBD multiplier, kg·m):
    /// its force is this over τ².
    pub pull: Vec<f32>,
}

impl SeamPlan {
    /// The plan of `stitches` (numbered in order), with their gaps in
    /// `points` (pair midpoints, row-major).
    pub fn new(stitches: &[[u32; 2]], points: &[Vec3]) -> SeamPlan {
        // Greedy colouring: each stitch takes the first colour neither of
        // its points has yet.
        let mut taken: Vec<u64> = vec![0; points.len()];
        let mut colour = Vec::with_capacity(stitches.len());
        for &[a, b] in stitches {
            let used = taken[a as usize] | taken[b as usize];
            let c = (!used).trailing_zeros().min(63);
            taken[a as usize] |= 1 << c;
            taken[b as usize] |= 1 << c;
            colour.push(c);
        }
        let mut order: Vec<usize> = (0..stitches.len()).collect();
        order.sort_by_key(|&k| (colour[k], k));
        let mut plan = SeamPlan::default();
        for &k in &order {
            let [a, b] = stitches[k];
            if plan.colours.len() as u32 <= colour[k] {
                plan.colours.push(plan.ends.len() as u32);
            }
            plan.ends.push([a, b]);
            plan.index.push(k as u32);
            plan.open
                .push(points[a as usize].distance(points[b as usize]));
        }
        plan.colours.push(plan.ends.len() as u32);
        plan.pull = vec![0.0; plan.ends.len()];
        plan
    }

    /// A new substep: every multiplier from zero.
    pub fn begin_substep(&mut self) {
        self.pull.fill(0.0);
    }
}

/// One substep's seam projection as the passes hand it on: the plan, the
/// connectivity (which stitches hold), how open their targets stand, and
/// the compliance over τ².
pub struct Sewing<'a> {
    pub plan: &'a mut SeamPlan,
    pub conn: &'a Connectivity,
    pub closing: f32,
    pub alpha: f32,
}

impl Lattice {
    /// One projection of every holding stitch on `next`: its target gap is
    /// its open gap times `closing` (1 unsewn, 0 sewn); it pulls (never
    /// pushes) its points toward it with compliance `alpha` (`1/(k·τ²)`),
    /// its multiplier carried over the substep's iterations (XPBD).
    pub fn sew(&mut self, sewing: &mut Sewing) {
        let dims = self.dims;
        let species = dims.species;
        let plan = &mut *sewing.plan;
        for (j, &[a, b]) in plan.ends.iter().enumerate() {
            if !sewing.conn.seam(plan.index[j] as usize) {
                continue;
            }
            let (a, b) = (a as usize, b as usize);
            let (wa, pa) = self.seam_point(a);
            let (wb, pb) = self.seam_point(b);
            let d = pb - pa;
            let len = d.length();
            let w = wa + wb;
            if len <= 0.0 || w <= 0.0 {
                continue;
            }
            let c = len - plan.open[j] * sewing.closing;
            let pull = plan.pull[j];
            let next = (pull + (c - sewing.alpha * pull) / (w + sewing.alpha)).max(0.0);
            plan.pull[j] = next;
            let step = d * ((next - pull) / len);
            for sp in 0..species {
                self.nudge(a, sp, step * wa);
                self.nudge(b, sp, -step * wb);
            }
        }
    }

    /// A weave point's inverse mass as a whole (0 where a particle of it is
    /// held) and its midpoint in `next`.
    #[inline]
    fn seam_point(&self, i: usize) -> (f32, Vec3) {
        let dims = self.dims;
        let (s, t) = (i % dims.m, i / dims.m);
        let mut w = f32::INFINITY;
        let mut p = Vec3::ZERO;
        for sp in 0..dims.species {
            w = w.min(self.inv_mass[dims.scalar(s, t, sp)]);
            p += self.position(&self.next, s, t, sp);
        }
        (w / dims.species as f32, p / dims.species as f32)
    }

    #[inline]
    fn nudge(&mut self, i: usize, sp: usize, by: Vec3) {
        let dims = self.dims;
        let (s, t) = (i % dims.m, i / dims.m);
        let p = self.position(&self.next, s, t, sp) + by;
        Lattice::set_position(&mut self.next, dims, s, t, sp, p);
    }

    /// Each stitch's gap in `buf` (pair midpoints), by stitch number.
    pub fn seam_gaps(&self, buf: &[f32], plan: &SeamPlan) -> Vec<f32> {
        let dims = self.dims;
        let mid = |i: u32| {
            let (s, t) = (i as usize % dims.m, i as usize / dims.m);
            (0..dims.species)
                .map(|sp| self.position(buf, s, t, sp))
                .sum::<Vec3>()
                / dims.species as f32
        };
        let mut gaps = vec![0.0; plan.ends.len()];
        for (j, &[a, b]) in plan.ends.iter().enumerate() {
            gaps[plan.index[j] as usize] = mid(a).distance(mid(b));
        }
        gaps
    }
}
