//! Colliders that move: a rigid motion over the tick, from the pose a
//! collider had when the tick started to the one it has when it ends,
//! interpolated over the substeps (turn by slerp, shift linearly about the
//! starting centre), so contact sees the surface where it is at each
//! substep and friction acts on the motion relative to it: a body carries
//! the cloth resting on it.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::{Collider, Shape};
use crate::body::PosedTick;
use crate::error::{CommandError, CommandResult};
use crate::params::MAX_COORDINATE_M;

/// A rigid motion over one tick: `x ↦ turn·(x − pivot) + pivot + shift`
/// takes the collider's starting pose to its final one.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    pub pivot: Vec3,
    pub shift: Vec3,
    pub turn: Quat,
}

impl Motion {
    /// The rigid motion from `from` to `to`, or `None` where there is none
    /// (the same place, another kind of shape, another size or body: the
    /// collider jumps to its new shape).
    pub fn between(from: &Shape, to: &Shape) -> Option<Motion> {
        let same = |a: f32, b: f32| (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1.0);
        let (pivot, shift, turn) = match (from, to) {
            (
                &Shape::Plane { point, normal },
                &Shape::Plane {
                    point: p2,
                    normal: n2,
                },
            ) => (
                point,
                p2 - point,
                Quat::from_rotation_arc(normal.normalize(), n2.normalize()),
            ),
            (
                &Shape::Sphere { center, radius },
                &Shape::Sphere {
                    center: c2,
                    radius: r2,
                },
            ) if same(radius, r2) => (center, c2 - center, Quat::IDENTITY),
            (
                &Shape::Capsule { a, b, radius },
                &Shape::Capsule {
                    a: a2,
                    b: b2,
                    radius: r2,
                },
            ) if same(radius, r2) && same((b - a).length(), (b2 - a2).length()) => {
                let (m, m2) = ((a + b) * 0.5, (a2 + b2) * 0.5);
                let turn = match ((b - a).try_normalize(), (b2 - a2).try_normalize()) {
                    (Some(d), Some(d2)) => Quat::from_rotation_arc(d, d2),
                    _ => Quat::IDENTITY,
                };
                (m, m2 - m, turn)
            }
            (
                &Shape::Box {
                    center,
                    half_extents,
                    rotation,
                },
                &Shape::Box {
                    center: c2,
                    half_extents: h2,
                    rotation: r2,
                },
            ) if (half_extents - h2).abs().max_element() <= 1e-6 * half_extents.max_element() => {
                (center, c2 - center, (r2 * rotation.inverse()).normalize())
            }
            (
                Shape::Mesh {
                    body,
                    translation,
                    rotation,
                },
                Shape::Mesh {
                    body: b2,
                    translation: t2,
                    rotation: r2,
                },
            ) if body == b2 => (
                *translation,
                *t2 - *translation,
                (*r2 * rotation.inverse()).normalize(),
            ),
            _ => return None,
        };
        let still = shift == Vec3::ZERO && (turn == Quat::IDENTITY || turn.w.abs() >= 1.0);
        (!still).then_some(Motion { pivot, shift, turn })
    }

    pub fn validate(&self) -> CommandResult<()> {
        let finite = |v: Vec3| v.is_finite() && v.abs().max_element() < MAX_COORDINATE_M;
        if finite(self.pivot)
            && finite(self.shift)
            && self.turn.is_finite()
            && (self.turn.length() - 1.0).abs() < 1e-3
        {
            Ok(())
        } else {
            Err(CommandError::OutOfRange {
                field: "motion",
                message: "needs finite positions and a unit rotation".into(),
            })
        }
    }
}

/// A collider where it stands at one substep of a tick: queries at `p`
/// are answered from its final shape at the point the motion carries `p`
/// to, and [`Placed::surface_shift`] says how far the surface under `p`
/// moved during the substep.
#[derive(Clone, Copy, Debug)]
pub struct Placed<'a> {
    pub collider: &'a Collider,
    frame: Option<Frame>,
    /// A posed body's tick, where the collider's body is posed.
    posed: Option<&'a PosedTick>,
    fraction: f32,
    step: f32,
}

#[derive(Clone, Copy, Debug)]
struct Frame {
    /// `turn^(1−f)`: from the pose at fraction `f` to the final one.
    to_end: Quat,
    from_end: Quat,
    /// The pivot's place at `f`, and at the end.
    centre: Vec3,
    end_centre: Vec3,
    /// `turn^(−step)` and `shift·step`: one substep back.
    back_turn: Quat,
    back_shift: Vec3,
}

impl<'a> Placed<'a> {
    pub fn new(collider: &'a Collider, motion: Option<Motion>, fraction: f32, step: f32) -> Self {
        Placed::posed(collider, motion, None, fraction, step)
    }

    /// [`Placed::new`] for a collider whose body is posed this tick:
    /// weave points meet the posed mesh (`posed`) where it stands.
    pub fn posed(
        collider: &'a Collider,
        motion: Option<Motion>,
        posed: Option<&'a PosedTick>,
        fraction: f32,
        step: f32,
    ) -> Self {
        let frame = motion.map(|m| {
            let to_end = Quat::IDENTITY.slerp(m.turn, 1.0 - fraction);
            Frame {
                to_end,
                from_end: to_end.inverse(),
                centre: m.pivot + m.shift * fraction,
                end_centre: m.pivot + m.shift,
                back_turn: Quat::IDENTITY.slerp(m.turn, step).inverse(),
                back_shift: m.shift * step,
            }
        });
        Placed {
            collider,
            frame,
            posed,
            fraction,
            step,
        }
    }

    /// `p` carried to where it lies against the collider's final shape.
    #[inline]
    pub(crate) fn carried(&self, p: Vec3) -> Vec3 {
        match &self.frame {
            None => p,
            Some(f) => f.to_end * (p - f.centre) + f.end_centre,
        }
    }

    /// A direction at the final shape, turned back to now.
    #[inline]
    fn turned_back(&self, n: Vec3) -> Vec3 {
        match &self.frame {
            None => n,
            Some(f) => f.from_end * n,
        }
    }

    /// The posed tick and the body's placement, where the body is posed.
    #[inline]
    fn pose(&self) -> Option<(&'a PosedTick, Vec3, Quat)> {
        match (self.posed, &self.collider.shape) {
            (
                Some(posed),
                Shape::Mesh {
                    translation,
                    rotation,
                    ..
                },
            ) => Some((posed, *translation, *rotation)),
            _ => None,
        }
    }

    /// Signed distance and outward normal at `p` (weave point `point`),
    /// the collider where it stands now, exact out to `reach` (see
    /// [`Collider::distance_within`]; a posed body answers from `point`'s
    /// nearest triangle, and past it with infinity).
    #[inline]
    pub fn distance(&self, point: usize, p: Vec3, reach: f32) -> (f32, Vec3) {
        let q = self.carried(p);
        let (d, n) = match self.pose() {
            Some((posed, t, r)) => {
                match posed.distance(point, r.inverse() * (q - t), self.fraction) {
                    Some((d, n)) => (d, r * n),
                    None => (f32::INFINITY, Vec3::Y),
                }
            }
            None => self.collider.distance_within(q, reach),
        };
        (d, self.turned_back(n))
    }

    /// As [`Collider::bound_distance`], the collider where it stands now
    /// (a posed body's bounds are those of its two poses this tick).
    #[inline]
    pub fn bound_distance(&self, p: Vec3) -> f32 {
        let q = self.carried(p);
        match self.pose() {
            Some((posed, t, r)) => {
                let (lo, hi) = posed.bounds;
                super::box_distance(r.inverse() * (q - t), lo, hi)
            }
            None => self.collider.bound_distance(q),
        }
    }

    /// How far the collider's surface at `p` (weave point `point`) moved
    /// during this substep: the rigid motion, and a posed body's own.
    #[inline]
    pub fn surface_shift(&self, point: usize, p: Vec3) -> Vec3 {
        let rigid = match &self.frame {
            None => Vec3::ZERO,
            Some(f) => p - (f.back_turn * (p - f.centre) + f.centre - f.back_shift),
        };
        match self.pose() {
            Some((posed, t, r)) => {
                let local = r.inverse() * (self.carried(p) - t);
                let own = posed.surface_shift(point, local, self.fraction, self.step);
                rigid + self.turned_back(r * own)
            }
            None => rigid,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_moving_box_is_met_where_it_stands_mid_tick() {
        let at = |x: f32| Shape::Box {
            center: Vec3::new(x, 0.0, 0.0),
            half_extents: Vec3::splat(0.5),
            rotation: Quat::IDENTITY,
        };
        let motion = Motion::between(&at(0.0), &at(1.0)).unwrap();
        let end = Collider::new(at(1.0));
        // Half way through the tick the box is centred at x = 0.5.
        let half = Placed::new(&end, Some(motion), 0.5, 0.25);
        let (d, n) = half.distance(0, Vec3::new(0.5, 0.75, 0.0), 1.0);
        assert!((d - 0.25).abs() < 1e-6 && (n - Vec3::Y).length() < 1e-6);
        // A quarter of the shift per substep of a quarter tick.
        let s = half.surface_shift(0, Vec3::new(0.5, 0.5, 0.0));
        assert!((s - Vec3::new(0.25, 0.0, 0.0)).length() < 1e-6, "{s}");
        // At the end it is where its shape says.
        let done = Placed::new(&end, Some(motion), 1.0, 0.25);
        assert!((done.distance(0, Vec3::new(1.0, 0.75, 0.0), 1.0).0 - 0.25).abs() < 1e-6);
        assert!(Motion::between(&at(1.0), &at(1.0)).is_none());
    }

    #[test]
    fn a_turning_capsule_moves_its_surface_tangentially() {
        let arm = |angle: f32| {
            let d = Vec3::new(angle.cos(), angle.sin(), 0.0);
            Shape::Capsule {
                a: Vec3::ZERO,
                b: d * 2.0,
                radius: 0.1,
            }
        };
        let motion = Motion::between(&arm(0.0), &arm(0.2)).unwrap();
        let end = Collider::new(arm(0.2));
        let placed = Placed::new(&end, Some(motion), 0.5, 0.5);
        // Half way: the tip points at angle 0.1 (within the 5 mm the
        // centre's straight path cuts from its arc).
        let tip = Vec3::new(0.1f32.cos(), 0.1f32.sin(), 0.0) * 2.0;
        let (d, _) = placed.distance(0, tip + Vec3::new(0.0, 0.0, 0.1), 1.0);
        assert!(d.abs() < 5e-4, "{d}");
        // The surface there moved about r·Δθ = (2 − ~0)·0.1 along +y-ish.
        let s = placed.surface_shift(0, tip);
        assert!((s.length() - 0.2).abs() < 0.02 && s.y > 0.0, "{s}");
    }
}
