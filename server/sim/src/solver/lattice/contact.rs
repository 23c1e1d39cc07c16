//! Self-contact and fabric-on-fabric contact on the lattice (the method is
//! in `crate::contact`; no WGSL pass yet): the point–cell and edge–edge
//! pairs of a tick found once, then resolved after the collider pass of
//! every substep.

use std::sync::Arc;

use glam::Vec3;
use rayon::prelude::*;

use super::*;
use crate::contact::{Surface, closest_on_segments, project};

/// Weights below this (outside the triangle by a sliver) still count, so
/// that a point over the seam of two cells is held by both.
const SEAM: f32 = -0.02;

/// The share of a shortfall from the thickness that a pair found short at
/// a substep's start makes up in that substep: a position correction is a
/// velocity, and one made whole in a substep would throw the point off at
/// metres a second.
const RECOVERY: f32 = 0.1;

/// One weave point near one cell, or one edge near another, and the side
/// it started the tick on.
#[derive(Clone, Copy, Debug)]
struct Pair {
    /// A weave point, or an edge of this fabric.
    this: u32,
    /// 0: this fabric's own cells or edges; `k`: the `k − 1`th other surface.
    surface: u32,
    /// A triangle, or an edge, of that surface.
    that: u32,
    /// The normal pointing from that to this as the tick began: the side
    /// this is kept on (a normal that turns over within the tick, as the
    /// cross product of two edges does when they pass parallel, is turned
    /// back to it).
    normal: Vec3,
}

/// `n`, or `−n`, whichever agrees with `was`.
#[inline]
fn aligned(n: Vec3, was: Vec3) -> Vec3 {
    if n.dot(was) < 0.0 { -n } else { n }
}

/// The pairs of one tick.
#[derive(Clone, Debug, Default)]
pub(crate) struct ContactPlan {
    points: Vec<Pair>,
    edges: Vec<Pair>,
    /// This fabric's surface as the tick began.
    own: Option<Arc<Surface>>,
    others: Vec<Arc<Surface>>,
    /// Whether a weave point may move (0 where pinned).
    free: Vec<f32>,
}

/// A substep's weave points as the pairs move them, one after another in
/// the pairs' order (Gauss–Seidel: each pair sees the ones before it).
struct Moving<'a> {
    q: Vec<Vec3>,
    free: &'a [f32],
}

impl Moving<'_> {
    /// `push` shared by the weave points `at` in proportion to `weights`
    /// (so the point they weigh to moves by `push`); pinned points stay.
    fn add<const N: usize>(&mut self, at: [u32; N], weights: [f32; N], push: Vec3) {
        let w: [f32; N] = std::array::from_fn(|k| weights[k] * self.free[at[k] as usize]);
        let ww: f32 = w.iter().map(|w| w * w).sum();
        if ww <= 0.0 {
            return;
        }
        for (&j, &w) in at.iter().zip(&w) {
            self.q[j as usize] += push * (w / ww);
        }
    }
}

/// How far a pair at signed distance `sd` (`start` when the substep
/// began) is moved apart to keep `thickness`: this substep's approach
/// whole (which stops it), a shortfall it began with in part.
#[inline]
fn depth(thickness: f32, sd: f32, start: f32) -> f32 {
    let approach = (start - sd).max(0.0);
    let shortfall = (thickness - start).max(0.0);
    (thickness - sd).min(approach + RECOVERY * shortfall)
}

impl Lattice {
    /// The weave points of `buf` (pair midpoints), row-major (`t·m + s`).
    pub fn points_of(&self, buf: &[f32]) -> Vec<Vec3> {
        let d = self.dims;
        let mut out = Vec::with_capacity(d.m * d.n);
        for t in 0..d.n {
            for s in 0..d.m {
                let mut p = Vec3::ZERO;
                for sp in 0..d.species {
                    p += self.position(buf, s, t, sp);
                }
                out.push(p / d.species as f32);
            }
        }
        out
    }

    /// The tick's pairs: every weave point against the cells, and every
    /// edge against the edges, of its own fabric (when `own` has
    /// self-contact; not those within [`EXCLUDE_STEPS`] on the lattice)
    /// and of `others`, that may come within the thickness in the tick.
    pub fn plan_contact(&self, own: Surface, others: &[Arc<Surface>]) -> ContactPlan {
        let d = self.dims;
        let own = Arc::new(own);
        let mut surfaces: Vec<(u32, &Surface)> = Vec::new();
        if own.contact.self_contact {
            surfaces.push((0, &own));
        }
        surfaces.extend((others.iter().enumerate()).map(|(k, s)| (k as u32 + 1, &**s)));
        let points = point_pairs(&own, &surfaces);
        let edges = edge_pairs(&own, &surfaces);
        let free = (0..d.n)
            .flat_map(|t| (0..d.m).map(move |s| (s, t)))
            .map(|(s, t)| {
                let pinned = (0..d.species).any(|sp| self.inv_mass[d.scalar(s, t, sp)] == 0.0);
                if pinned { 0.0 } else { 1.0 }
            })
            .collect();
        ContactPlan {
            points,
            edges,
            own: Some(own),
            others: others.to_vec(),
            free,
        }
    }

    /// One substep's contact: each pair closer than the thickness (or past
    /// the other) moved back to its side, one after another in the pairs'
    /// fixed order; each weave point's shift applied to every species of it.
    pub fn resolve_contact(&mut self, plan: &ContactPlan, substeps: u32) {
        let Some(own) = &plan.own else {
            return;
        };
        if plan.points.is_empty() && plan.edges.is_empty() {
            return;
        }
        let start = self.points_of(&self.next);
        let q0 = self.points_of(&self.pos);
        let step = 1.0 / substeps.max(1) as f32;
        let mut moving = Moving {
            q: start.clone(),
            free: &plan.free,
        };
        let view = View {
            q0: &q0,
            own,
            others: &plan.others,
            step,
        };
        for pair in &plan.points {
            view.point(pair, &mut moving);
        }
        for pair in &plan.edges {
            view.edge(pair, &mut moving);
        }
        let d = self.dims;
        for (i, (now, was)) in moving.q.iter().zip(&start).enumerate() {
            let shift = *now - *was;
            if shift == Vec3::ZERO {
                continue;
            }
            let (s, t) = (i % d.m, i / d.m);
            for sp in 0..d.species {
                for axis in 0..3 {
                    let at = d.at(t, sp, axis) + s;
                    self.next[at] += shift[axis];
                }
            }
        }
    }
}

/// Where everything stands in a substep: this fabric's weave points as
/// the substep began (`q0`; now: [`Moving`]); the others as their ticks began.
struct View<'a> {
    q0: &'a [Vec3],
    own: &'a Surface,
    others: &'a [Arc<Surface>],
    step: f32,
}

impl View<'_> {
    /// A surface's points `ids` now and as the substep began, its
    /// thickness and friction against this fabric, and whether it is this
    /// fabric.
    fn of<const N: usize>(
        &self,
        q: &[Vec3],
        surface: u32,
        ids: [u32; N],
    ) -> ([Vec3; N], [Vec3; N], f32, f32, bool) {
        let c = self.own.contact;
        if surface == 0 {
            let now = ids.map(|j| q[j as usize]);
            let before = ids.map(|j| self.q0[j as usize]);
            return (now, before, c.thickness_m, c.friction, true);
        }
        let s = &self.others[surface as usize - 1];
        let now = ids.map(|j| s.points[j as usize]);
        let before = ids.map(|j| s.points[j as usize] - s.motion[j as usize] * self.step);
        let thickness = c.thickness_m.max(s.contact.thickness_m);
        (
            now,
            before,
            thickness,
            (c.friction * s.contact.friction).sqrt(),
            false,
        )
    }

    fn triangle(&self, surface: u32, k: u32) -> [u32; 3] {
        match surface {
            0 => self.own.triangles[k as usize],
            _ => self.others[surface as usize - 1].triangles[k as usize],
        }
    }

    fn edge_of(&self, surface: u32, k: u32) -> [u32; 2] {
        match surface {
            0 => self.own.edges[k as usize],
            _ => self.others[surface as usize - 1].edges[k as usize],
        }
    }

    /// A weave point against a cell, with friction on their relative motion.
    fn point(&self, pair: &Pair, c: &mut Moving) {
        let i = pair.this as usize;
        let v = self.triangle(pair.surface, pair.that);
        let (now, before, thickness, mu, own) = self.of(&c.q, pair.surface, v);
        let p = c.q[i];
        let Some((w, n)) = project(p, now[0], now[1], now[2]) else {
            return;
        };
        if w.iter().any(|&x| x < SEAM) {
            return;
        }
        let n = aligned(n, pair.normal);
        let sd = (p - now[0]).dot(n);
        if sd >= thickness {
            return;
        }
        let depth = depth(thickness, sd, (self.q0[i] - before[0]).dot(n));
        let moved = |k: usize| now[k] - before[k];
        let rel = (p - self.q0[i]) - (w[0] * moved(0) + w[1] * moved(1) + w[2] * moved(2));
        let tangential = rel - n * rel.dot(n);
        let tl = tangential.length();
        let slip = if tl > 0.0 {
            tangential * (mu * depth / tl).min(1.0)
        } else {
            Vec3::ZERO
        };
        // Half to the point; on its own cells, the other half to the cell.
        let push = 0.5 * (n * depth - slip);
        c.add([pair.this], [1.0], push);
        if own {
            c.add(v, w, -push);
        }
    }

    /// An edge of this fabric against another edge, apart along the
    /// normal of both.
    fn edge(&self, pair: &Pair, c: &mut Moving) {
        let a = self.own.edges[pair.this as usize];
        let b = self.edge_of(pair.surface, pair.that);
        let (pa, pa0) = (a.map(|j| c.q[j as usize]), a.map(|j| self.q0[j as usize]));
        let (now, before, thickness, _, own) = self.of(&c.q, pair.surface, b);
        let Some((s, t)) = closest_on_segments(pa[0], pa[1], now[0], now[1]) else {
            return;
        };
        if !(s > 0.0 && s < 1.0 && t > 0.0 && t < 1.0) {
            return;
        }
        let cross = (pa[1] - pa[0]).cross(now[1] - now[0]);
        let Some(n) = cross.try_normalize() else {
            return;
        };
        let n = aligned(n, pair.normal);
        let at = |p: [Vec3; 2], u: f32| p[0].lerp(p[1], u);
        let sd = (at(pa, s) - at([now[0], now[1]], t)).dot(n);
        if sd >= thickness {
            return;
        }
        let start = (at(pa0, s) - at([before[0], before[1]], t)).dot(n);
        let push = 0.5 * n * depth(thickness, sd, start);
        c.add(a, [1.0 - s, s], push);
        if own {
            c.add(b, [1.0 - t, t], -push);
        }
    }
}

/// Every weave point of `own` against the cells of `surfaces` it projects
/// onto (at the tick's start or where both are foreseen at its end) and
/// may come within the thickness of, or cross, in the tick.
fn point_pairs(own: &Surface, surfaces: &[(u32, &Surface)]) -> Vec<Pair> {
    (0..own.points.len())
        .into_par_iter()
        .with_min_len(256)
        .flat_map_iter(|i| {
            let this = [i as u32];
            let (p, p1) = (own.points[i], own.ahead[i]);
            let mut found = Vec::new();
            if own.absent.get(i).copied().unwrap_or(false) {
                return found;
            }
            for &(surface, surf) in surfaces {
                let thickness = own.contact.thickness_m.max(surf.contact.thickness_m);
                let (lo, hi) = own.swept(&this, thickness - surf.contact.thickness_m);
                surf.grid.overlapping(lo, hi, |k| {
                    let v = surf.triangles[k as usize];
                    if surface == 0 && v.iter().any(|&j| own.kin(j, i as u32)) {
                        return;
                    }
                    let start = v.map(|j| surf.points[j as usize]);
                    let end = v.map(|j| surf.ahead[j as usize]);
                    let (Some((w0, n0)), Some((w1, n1))) = (
                        project(p, start[0], start[1], start[2]),
                        project(p1, end[0], end[1], end[2]),
                    ) else {
                        return;
                    };
                    let inside = |w: [f32; 3]| w.iter().all(|&x| x >= SEAM);
                    let sd0 = (p - start[0]).dot(n0);
                    let sd1 = (p1 - end[0]).dot(aligned(n1, n0));
                    let margin = thickness + surf.fall_m + own.slack[i] + surf.slack_of(&v);
                    if (inside(w0) || inside(w1)) && near(sd0, sd1, margin) {
                        found.push(Pair {
                            this: i as u32,
                            surface,
                            that: k,
                            normal: if sd0 < 0.0 { -n0 } else { n0 },
                        });
                    }
                });
            }
            found
        })
        .collect()
}

/// Whether a pair at signed distance `sd0` as the tick begins and `sd1`
/// where it is foreseen at its end comes within `margin`, or crosses.
#[inline]
fn near(sd0: f32, sd1: f32, margin: f32) -> bool {
    sd0.abs() < margin || sd1.abs() < margin || (sd0 < 0.0) != (sd1 < 0.0)
}

/// Every edge of `own` against the edges of `surfaces` whose closest
/// points lie inside both (at the tick's start or foreseen end) and that
/// may come within the thickness, or cross, in the tick (an edge of its
/// own fabric against those after it only, each pair once).
fn edge_pairs(own: &Surface, surfaces: &[(u32, &Surface)]) -> Vec<Pair> {
    (0..own.edges.len())
        .into_par_iter()
        .with_min_len(256)
        .flat_map_iter(|e| {
            let a = own.edges[e];
            let (a0, a1) = (
                a.map(|j| own.points[j as usize]),
                a.map(|j| own.ahead[j as usize]),
            );
            let mut found = Vec::new();
            for &(surface, surf) in surfaces {
                let thickness = own.contact.thickness_m.max(surf.contact.thickness_m);
                let (lo, hi) = own.swept(&a, thickness - surf.contact.thickness_m);
                let first = if surface == 0 { e as u32 + 1 } else { 0 };
                surf.edge_grid.overlapping_after(lo, hi, first, |k| {
                    let b = surf.edges[k as usize];
                    let close = |b: [u32; 2]| b.iter().any(|&j| a.iter().any(|&i| own.kin(j, i)));
                    if surface == 0 && close(b) {
                        return;
                    }
                    let b0 = b.map(|j| surf.points[j as usize]);
                    let b1 = b.map(|j| surf.ahead[j as usize]);
                    let (Some((n0, sd0, in0)), Some((n1, sd1, in1))) =
                        (apart(a0, b0), apart(a1, b1))
                    else {
                        return;
                    };
                    let sd1 = if n1.dot(n0) < 0.0 { -sd1 } else { sd1 };
                    let margin = thickness + surf.fall_m + own.slack_of(&a) + surf.slack_of(&b);
                    if (in0 || in1) && near(sd0, sd1, margin) {
                        found.push(Pair {
                            this: e as u32,
                            surface,
                            that: k,
                            normal: if sd0 < 0.0 { -n0 } else { n0 },
                        });
                    }
                });
            }
            found
        })
        .collect()
}

/// Segments `a` and `b`: the unit normal of both, how far `a` lies from
/// `b` along it at their closest points, and whether those lie inside both.
#[inline]
fn apart(a: [Vec3; 2], b: [Vec3; 2]) -> Option<(Vec3, f32, bool)> {
    let (s, t) = closest_on_segments(a[0], a[1], b[0], b[1])?;
    let n = (a[1] - a[0]).cross(b[1] - b[0]).try_normalize()?;
    let sd = (a[0].lerp(a[1], s) - b[0].lerp(b[1], t)).dot(n);
    Some((n, sd, s > 0.0 && s < 1.0 && t > 0.0 && t < 1.0))
}
