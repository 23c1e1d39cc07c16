//! Posed bodies: a body whose vertices move each tick (same triangles),
//! streamed by a client or skinned from joint rotations ([`super::skin`]).
//!
//! A posed body is not gridded again each tick: the mannequin's grid takes
//! over a second to build. Instead, once a tick, each weave point near the
//! body finds its nearest triangle (a spatial hash of the triangles' boxes,
//! swept over the tick's motion), and during the substeps it meets that
//! triangle's plane where the triangle stands (its corners moved linearly
//! from the tick's first pose to its last), with the surface's motion under
//! it for friction, so a rising arm lifts the cloth on it. Over a smooth
//! body (mm-scale contact, triangles of a few mm) the plane of the nearest
//! triangle is the surface to within `d·θ²/2` for a bend `θ` between
//! neighbouring faces; a point farther than the search reach (2 cm past
//! the clearance, plus the farthest any vertex moved in the tick, so a
//! pose that jumps still finds what it sweeps through, plus the farthest
//! a rigid move of the body carries a point) from every triangle at the
//! tick's start meets nothing that tick.

use std::sync::Arc;

use glam::Vec3;
use parry3d::query::PointQueryWithLocation;
use parry3d::shape::Triangle;
use rayon::prelude::*;

use super::{Body, BodyError, BodyResult};
use crate::contact::BoxGrid;
use crate::params::MAX_COORDINATE_M;

/// How far past a collider's clearance a weave point looks for the
/// nearest triangle at a tick's start, m: what a point and the surface
/// may close in one tick (1.2 m/s at 60 Hz) before the next search.
pub const SEARCH_M: f32 = 0.02;

/// A triangle index meaning "none within reach".
const NONE: u32 = u32::MAX;

/// A body's vertex positions over one tick: where they were when it
/// started and where they are when it ends (the same `Arc` when still).
#[derive(Clone, Debug, PartialEq)]
pub struct PoseMotion {
    pub from: Arc<[Vec3]>,
    pub to: Arc<[Vec3]>,
}

impl PoseMotion {
    /// A pose held still.
    pub fn still(pose: Arc<[Vec3]>) -> PoseMotion {
        PoseMotion {
            from: pose.clone(),
            to: pose,
        }
    }
}

/// Checks that `positions` can pose `body`: one finite, in-range position
/// per vertex of its mesh.
pub fn check_pose(body: &Body, positions: &[Vec3]) -> BodyResult<()> {
    let vertices = body.mesh().positions.len();
    if positions.len() != vertices {
        return Err(BodyError::Format(format!(
            "a pose of body \"{}\" needs {vertices} vertices, got {}",
            body.name,
            positions.len()
        )));
    }
    match positions
        .iter()
        .enumerate()
        .find(|(_, p)| !(p.is_finite() && p.abs().max_element() < MAX_COORDINATE_M))
    {
        Some((index, p)) => Err(BodyError::BadVertex {
            index,
            value: p.to_array(),
        }),
        None => Ok(()),
    }
}

/// One tick of a posed body, as one fabric meets it: each weave point's
/// nearest triangle at the tick's start (body frame).
#[derive(Clone, Debug)]
pub struct PosedTick {
    body: Arc<Body>,
    motion: PoseMotion,
    /// Per weave point, its nearest triangle, or [`NONE`].
    near: Vec<u32>,
    /// The bounds of both poses (row culling reads them).
    pub bounds: (Vec3, Vec3),
}

impl PosedTick {
    /// Finds the nearest triangle of `body` (in either of the tick's
    /// poses) for each of `points` (body frame) within `reach` of one. Deterministic:
    /// each point's search is its own, ties go to the lower triangle.
    pub fn new(body: Arc<Body>, motion: PoseMotion, points: &[Vec3], reach: f32) -> PosedTick {
        let triangles = &body.mesh().triangles;
        let (from, to) = (&motion.from, &motion.to);
        // Each triangle's box over both poses.
        let tight = (triangles.iter())
            .map(|t| {
                let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
                for &i in t {
                    for p in [from[i as usize], to[i as usize]] {
                        lo = lo.min(p);
                        hi = hi.max(p);
                    }
                }
                (lo, hi)
            })
            .collect::<Vec<_>>();
        let bounds = tight.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), (l, h)| (lo.min(*l), hi.max(*h)),
        );
        let boxes = (tight.iter())
            .map(|&(lo, hi)| (lo - Vec3::splat(reach), hi + Vec3::splat(reach)))
            .collect::<Vec<_>>();
        // Only the triangles near the fabric are filed (a draped square
        // meets a fifth of the mannequin); a box that is not finite is
        // filed nowhere.
        let (near_lo, near_hi) = points.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let boxes = (boxes.into_iter())
            .map(|(lo, hi)| {
                let apart = lo.cmpgt(near_hi).any() || hi.cmplt(near_lo).any();
                if apart {
                    (Vec3::NAN, Vec3::NAN)
                } else {
                    (lo, hi)
                }
            })
            .collect();
        let grid = BoxGrid::new(boxes);
        let near = (points.par_iter())
            .with_min_len(256)
            .map(|&p| {
                let mut best = (f32::INFINITY, NONE);
                grid.overlapping(p, p, |k| {
                    // No nearer than its box: most candidates end here.
                    let (lo, hi) = tight[k as usize];
                    if (p - p.clamp(lo, hi)).length_squared() > best.0 {
                        return;
                    }
                    // Nearest in either pose: a point the surface reaches
                    // during the tick is met from the tick's start.
                    let d = [from, to]
                        .map(|pose| {
                            let [a, b, c] = triangles[k as usize].map(|i| pose[i as usize]);
                            (p - closest(a, b, c, p).0).length_squared()
                        })
                        .into_iter()
                        .fold(f32::INFINITY, f32::min);
                    if d < best.0 || (d == best.0 && k < best.1) {
                        best = (d, k);
                    }
                });
                if best.0 <= reach * reach {
                    best.1
                } else {
                    NONE
                }
            })
            .collect();
        PosedTick {
            body,
            motion,
            near,
            bounds,
        }
    }

    /// The corners of triangle `t` at `fraction` of the tick.
    #[inline]
    fn corners(&self, t: u32, fraction: f32) -> [Vec3; 3] {
        self.body.mesh().triangles[t as usize].map(|i| {
            let i = i as usize;
            self.motion.from[i].lerp(self.motion.to[i], fraction)
        })
    }

    /// Signed distance from `p` (body frame) to weave point `point`'s
    /// triangle's plane at `fraction` of the tick, and its outward normal;
    /// `None` where the point has no triangle within reach this tick.
    #[inline]
    pub fn distance(&self, point: usize, p: Vec3, fraction: f32) -> Option<(f32, Vec3)> {
        let t = *self.near.get(point)?;
        if t == NONE {
            return None;
        }
        let [a, b, c] = self.corners(t, fraction);
        let n = (b - a).cross(c - a).try_normalize()?;
        Some(((p - a).dot(n), n))
    }

    /// How far the surface under `p` (weave point `point`'s triangle, at
    /// the point nearest `p`) moves in `step` of the tick at `fraction`.
    #[inline]
    pub fn surface_shift(&self, point: usize, p: Vec3, fraction: f32, step: f32) -> Vec3 {
        let Some(&t) = self.near.get(point) else {
            return Vec3::ZERO;
        };
        if t == NONE || self.motion.from.as_ptr() == self.motion.to.as_ptr() {
            return Vec3::ZERO;
        }
        let [a, b, c] = self.corners(t, fraction);
        let (_, w) = closest(a, b, c, p);
        let tri = self.body.mesh().triangles[t as usize];
        (0..3)
            .map(|k| {
                let i = tri[k] as usize;
                (self.motion.to[i] - self.motion.from[i]) * (w[k] * step)
            })
            .sum()
    }
}

/// The point of triangle `abc` nearest `p`, and its barycentric weights.
#[inline]
fn closest(a: Vec3, b: Vec3, c: Vec3, p: Vec3) -> (Vec3, [f32; 3]) {
    let v = |x: Vec3| parry3d::math::Vector::from_array(x.to_array());
    let (proj, at) =
        Triangle::new(v(a), v(b), v(c)).project_local_point_and_get_location(v(p), false);
    let w = at.barycentric_coordinates().unwrap_or([1.0 / 3.0; 3]);
    (Vec3::from_array(proj.point.to_array()), w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::{BodyMesh, DEFAULT_CELL_M};

    /// A unit cube.
    fn cube() -> Arc<Body> {
        let mesh = BodyMesh::cuboid(Vec3::ZERO, Vec3::ONE).unwrap();
        Arc::new(Body::new("cube", mesh, DEFAULT_CELL_M * 10.0).unwrap())
    }

    #[test]
    fn a_point_meets_the_moving_face_and_rides_with_it() {
        let body = cube();
        let rest: Arc<[Vec3]> = body.mesh().positions.clone().into();
        // The top face (y = 1) rises 1 cm over the tick.
        let up: Arc<[Vec3]> = rest
            .iter()
            .map(|p| if p.y > 0.5 { *p + Vec3::Y * 0.01 } else { *p })
            .collect();
        let motion = PoseMotion {
            from: rest.clone(),
            to: up,
        };
        let points = [Vec3::new(0.5, 1.005, 0.5), Vec3::new(0.5, 1.5, 0.5)];
        let tick = PosedTick::new(body, motion, &points, 0.02);
        // Half way through, the face is at 1.005: the first point is on it.
        let (d, n) = tick.distance(0, points[0], 0.5).unwrap();
        assert!(d.abs() < 1e-5 && (n - Vec3::Y).length() < 1e-5, "{d} {n}");
        let (d, _) = tick.distance(0, points[0], 1.0).unwrap();
        assert!((d + 0.005).abs() < 1e-5, "at the end it is 5 mm under: {d}");
        // A quarter tick moves the face 2.5 mm up.
        let s = tick.surface_shift(0, points[0], 0.5, 0.25);
        assert!((s - Vec3::Y * 0.0025).length() < 1e-6, "{s}");
        // Half a metre above: out of reach, nothing met.
        assert!(tick.distance(1, points[1], 0.5).is_none());
    }

    #[test]
    fn a_pose_must_match_the_mesh() {
        let body = cube();
        let rest = body.mesh().positions.clone();
        check_pose(&body, &rest).unwrap();
        assert!(check_pose(&body, &rest[..7]).is_err());
        let mut bad = rest;
        bad[3].y = f32::NAN;
        let e = check_pose(&body, &bad).unwrap_err().to_string();
        assert!(e.contains('3'), "{e}");
    }
}
