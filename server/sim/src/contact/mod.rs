//! Self-contact and fabric-on-fabric contact (DESIGN §7): every weave
//! point (pair midpoint) is kept a fabric's thickness from the cells of
//! every fabric of the session, its own included, except the cells within
//! a few weave points of it on the lattice.
//!
//! A fabric's cells, two triangles each where all four links are intact,
//! form its contact [`Surface`]. Once a tick, each point's path over the
//! tick is foreseen from its last motion and gravity, and a spatial hash
//! over the cells' swept boxes ([`grid.rs`]) finds the cells each point may
//! come within the thickness of in the tick (at its start or end, or
//! crossing between: its motion relative to theirs is what counts, so a
//! fabric falling whole finds only its folds) and which side of each it
//! starts on; likewise each edge the edges it may come near. Every
//! substep those pairs are resolved: a point closer than the thickness
//! to a cell it projects onto, or past it, goes back to its side by the
//! thickness (an edge likewise from an edge), the cell's corners
//! moving the other way (half each for its own cells; for another
//! fabric's, whose surface stands as it was when the tick began, the point
//! takes half and that fabric takes the other half in its own tick), with
//! Coulomb friction on the relative motion. Corrections are summed in the
//! pairs' fixed order and averaged per point, so the result is the same
//! bits whatever the thread count (`solver/lattice/contact.rs`).

mod grid;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::connectivity::Connectivity;

pub use grid::BoxGrid;

/// Lattice steps (in `s` and in `t`) within which a point does not touch
/// its own fabric's cells: they are its neighbours, held by the springs.
pub const EXCLUDE_STEPS: usize = 1;

/// A fabric's contact settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    /// Whether the fabric keeps off its own cells (fabric-on-fabric
    /// contact holds whenever both fabrics have contact).
    pub self_contact: bool,
    /// Distance kept between a weave point and a cell, m: the fabric's
    /// thickness (two layers' midpoints lie one thickness apart).
    pub thickness_m: f32,
    /// Coulomb coefficient between fabrics (and folds of one), 0..=5.
    pub friction: f32,
}

impl Contact {
    /// The default for a fabric of yarn diameter `d` and weave points
    /// `spacing` apart: its thickness (pair midpoints sit a diameter inside
    /// each face, single particles half of one), or a quarter of the
    /// spacing where that is more. Cells much wider than the fabric is
    /// thick bend more than its thickness between their corners, and two
    /// layers held apart only at the points cross between them; a quarter
    /// of the spacing keeps them apart (`tests/solver/contact.rs`). At the
    /// default 4 mm spacing that is 1 mm, against cotton's 0.5 mm.
    pub fn for_fabric(yarn_diameter_m: f32, spacing_m: f32, pair: bool) -> Contact {
        let thickness = if pair { 2.0 } else { 1.0 } * yarn_diameter_m;
        Contact {
            self_contact: true,
            thickness_m: thickness.max(0.25 * spacing_m),
            friction: 0.4,
        }
    }

    pub fn validate(&self) -> crate::CommandResult<()> {
        if !(self.thickness_m.is_finite() && (1e-5..=0.05).contains(&self.thickness_m)) {
            return Err(crate::CommandError::OutOfRange {
                field: "thickness_m",
                message: format!("{} m is outside 0.00001..=0.05", self.thickness_m),
            });
        }
        if !(self.friction.is_finite() && (0.0..=5.0).contains(&self.friction)) {
            return Err(crate::CommandError::OutOfRange {
                field: "friction",
                message: format!("{} is outside 0..=5", self.friction),
            });
        }
        Ok(())
    }
}

/// A fabric as others touch it: its weave points (row-major, `t·m + s`)
/// where the tick began, its intact cells as triangles and their edges,
/// and a grid over each.
#[derive(Clone, Debug, PartialEq)]
pub struct Surface {
    /// Which fabric (the session's id), so a fabric skips itself.
    pub fabric: u32,
    pub m: usize,
    pub n: usize,
    pub points: Vec<Vec3>,
    /// How far each point moved over the last tick.
    pub motion: Vec<Vec3>,
    /// Where each point is foreseen at the tick's end: its last tick's
    /// motion again, and a fall under gravity from rest.
    pub ahead: Vec<Vec3>,
    /// How far each point may end from where it is foreseen, m, besides
    /// `fall_m`.
    pub slack: Vec<f32>,
    /// How far a point held up in the last tick (so foreseen to fall from
    /// rest) may instead stay, m.
    pub fall_m: f32,
    pub triangles: Vec<[u32; 3]>,
    /// The triangles' edges, each once, sorted.
    pub edges: Vec<[u32; 2]>,
    pub contact: Contact,
    /// The triangles' boxes over the tick (where they start and where they
    /// are foreseen), each grown by the thickness, the fall and its
    /// corners' slack.
    pub grid: BoxGrid,
    /// The edges' boxes over the tick, grown likewise.
    pub edge_grid: BoxGrid,
    /// Per point, outside its panel's outline (no cell, meets nothing);
    /// empty where the fabric has no outline.
    pub absent: Vec<bool>,
    /// Per point, the other ends of its holding stitches (`u32::MAX` for
    /// none; a garment's first [`SEWN_PER_POINT`]); empty without seams.
    pub sewn: Vec<[u32; SEWN_PER_POINT]>,
}

/// Stitches per point whose other ends its own contact passes by.
pub const SEWN_PER_POINT: usize = 4;

impl Surface {
    /// Whether weave points `j` and `i` of this surface are neighbours its
    /// own contact passes by: within [`EXCLUDE_STEPS`] of each other on the
    /// lattice, or of a point `i` is sewn to (the seam holds them).
    #[inline]
    pub fn kin(&self, j: u32, i: u32) -> bool {
        let near = |j: u32, i: u32| {
            let (j, i, m) = (j as usize, i as usize, self.m);
            let k = EXCLUDE_STEPS;
            (j % m).abs_diff(i % m) <= k && (j / m).abs_diff(i / m) <= k
        };
        near(j, i)
            || (self.sewn.get(i as usize))
                .is_some_and(|to| to.iter().any(|&p| p != u32::MAX && near(j, p)))
    }

    /// The surface of a fabric with weave points `points` (row-major) and
    /// links `conn`, each point having moved by `motion` in the last tick
    /// and falling by up to `fall` under gravity in the next.
    pub fn new(
        fabric: u32,
        conn: &Connectivity,
        points: Vec<Vec3>,
        motion: Vec<Vec3>,
        fall: Vec3,
        contact: Contact,
    ) -> Surface {
        let (m, n) = conn.size();
        let triangles = cell_triangles(conn);
        let edges = cell_edges(conn);
        let ahead = (points.iter().zip(&motion))
            .map(|(p, d)| *p + *d + fall)
            .collect();
        // A quarter of the motion may change in a tick (it was twice the
        // motion before the foresight).
        let slack = (motion.iter()).map(|d| 0.25 * d.length()).collect();
        let mut surface = Surface {
            fabric,
            m,
            n,
            points,
            motion,
            ahead,
            slack,
            fall_m: fall.length(),
            triangles,
            edges,
            contact,
            grid: BoxGrid::default(),
            edge_grid: BoxGrid::default(),
            absent: Vec::new(),
            sewn: Vec::new(),
        };
        if conn.seam_count() > 0 {
            surface.sewn = vec![[u32::MAX; SEWN_PER_POINT]; m * n];
            for (k, &[a, b]) in conn.seam_ends().iter().enumerate() {
                if conn.seam(k) {
                    for (p, q) in [(a, b), (b, a)] {
                        let slots = &mut surface.sewn[p as usize];
                        if let Some(free) = slots.iter_mut().find(|x| **x == u32::MAX) {
                            *free = q;
                        }
                    }
                }
            }
        }
        // The fall once, on this side: of two touching, one may be held up
        // while the other falls, not both.
        let grow = contact.thickness_m + surface.fall_m;
        let boxes = |ids: &[u32]| surface.swept(ids, grow);
        let grid = BoxGrid::new(surface.triangles.iter().map(|t| boxes(t)).collect());
        let edge_grid = BoxGrid::new(surface.edges.iter().map(|e| boxes(e)).collect());
        (surface.grid, surface.edge_grid) = (grid, edge_grid);
        surface
    }

    /// The most slack of points `ids`.
    #[inline]
    pub fn slack_of(&self, ids: &[u32]) -> f32 {
        ids.iter()
            .map(|&j| self.slack[j as usize])
            .fold(0.0, f32::max)
    }

    /// The box points `ids` sweep over the tick (from where they are to
    /// where they are foreseen), grown by `grow` and their slack.
    #[inline]
    pub fn swept(&self, ids: &[u32], grow: f32) -> (Vec3, Vec3) {
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for &j in ids {
            let (p, q) = (self.points[j as usize], self.ahead[j as usize]);
            (lo, hi) = (lo.min(p).min(q), hi.max(p).max(q));
        }
        let r = Vec3::splat(grow + self.slack_of(ids));
        (lo - r, hi + r)
    }
}

/// Two triangles per intact cell, `(s,t) (s+1,t) (s+1,t+1)` and `(s,t)
/// (s+1,t+1) (s,t+1)`, in row-major order of the cells.
pub fn cell_triangles(conn: &Connectivity) -> Vec<[u32; 3]> {
    let (m, n) = conn.size();
    let mut out = Vec::new();
    for t in 0..n.saturating_sub(1) {
        for s in 0..m.saturating_sub(1) {
            if conn.cell_intact(s, t) {
                let i = |s: usize, t: usize| (t * m + s) as u32;
                out.push([i(s, t), i(s + 1, t), i(s + 1, t + 1)]);
                out.push([i(s, t), i(s + 1, t + 1), i(s, t + 1)]);
            }
        }
    }
    out
}

/// The edges of [`cell_triangles`], each once, lower index first, sorted:
/// from each weave point `a`, to `a + 1` (weft), `a + m` (warp) and
/// `a + m + 1` (the diagonal), where an intact cell has that edge.
pub fn cell_edges(conn: &Connectivity) -> Vec<[u32; 2]> {
    let (m, n) = conn.size();
    let cell = |s: usize, t: usize| s + 1 < m && t + 1 < n && conn.cell_intact(s, t);
    let mut out = Vec::new();
    for t in 0..n {
        for s in 0..m {
            let a = (t * m + s) as u32;
            if cell(s, t) || (t > 0 && cell(s, t - 1)) {
                out.push([a, a + 1]);
            }
            if cell(s, t) || (s > 0 && cell(s - 1, t)) {
                out.push([a, a + m as u32]);
            }
            if cell(s, t) {
                out.push([a, a + m as u32 + 1]);
            }
        }
    }
    out
}

/// The closest points of segments `p0`–`p1` and `q0`–`q1`: their
/// parameters `(s, t)` along each (Ericson, *Real-Time Collision
/// Detection*, 5.1.9); `None` for parallel or degenerate segments.
#[inline]
pub fn closest_on_segments(p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3) -> Option<(f32, f32)> {
    let (d1, d2, r) = (p1 - p0, q1 - q0, p0 - q0);
    let (a, e, f) = (d1.dot(d1), d2.dot(d2), d2.dot(r));
    let (b, c) = (d1.dot(d2), d1.dot(r));
    let denom = a * e - b * b;
    if !(a > 1e-20 && e > 1e-20 && denom > 1e-12 * a * e) {
        return None;
    }
    let mut s = ((b * f - c * e) / denom).clamp(0.0, 1.0);
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    Some((s, t))
}

/// Where `p` projects onto the plane of triangle `(a, b, c)`: its
/// barycentric weights of a, b, c (all ≥ 0 inside), and the unit normal
/// `(b − a) × (c − a)`; `None` for a degenerate triangle.
#[inline]
pub fn project(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Option<([f32; 3], Vec3)> {
    let (e1, e2) = (b - a, c - a);
    let n = e1.cross(e2);
    let nn = n.length_squared();
    if nn.is_nan() || nn <= 1e-20 {
        return None;
    }
    let w = p - a;
    let v = e1.cross(w).dot(n) / nn;
    let u = w.cross(e2).dot(n) / nn;
    Some(([1.0 - u - v, u, v], n / nn.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_projects_with_its_weights_and_side() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        let (w, n) = project(Vec3::new(0.25, 0.25, 0.1), a, b, c).unwrap();
        assert!((w[0] - 0.5).abs() < 1e-6 && (w[1] - 0.25).abs() < 1e-6);
        assert!((n - Vec3::Z).length() < 1e-6);
        let (w, _) = project(Vec3::new(2.0, 0.0, 0.0), a, b, c).unwrap();
        assert!(w[0] < 0.0, "outside: {w:?}");
        assert!(project(Vec3::ZERO, a, a, c).is_none());
    }

    #[test]
    fn torn_cells_have_no_triangles() {
        let mut conn = Connectivity::new(4, 3);
        assert_eq!(cell_triangles(&conn).len(), 2 * 3 * 2);
        conn.set(crate::LinkId::weft(1, 1), false);
        // The cells above and below the torn weft link lose theirs.
        assert_eq!(cell_triangles(&conn).len(), 2 * 3 * 2 - 4);
    }

    #[test]
    fn cell_edges_are_the_triangles_edges_each_once_sorted() {
        let mut conn = Connectivity::new(5, 4);
        conn.set(crate::LinkId::weft(1, 1), false);
        conn.set(crate::LinkId::warp(3, 2), false);
        let mut want: Vec<[u32; 2]> = (cell_triangles(&conn).iter())
            .flat_map(|t| [[t[0], t[1]], [t[1], t[2]], [t[2], t[0]]])
            .map(|[a, b]| [a.min(b), a.max(b)])
            .collect();
        want.sort_unstable();
        want.dedup();
        assert_eq!(cell_edges(&conn), want);
    }
}
