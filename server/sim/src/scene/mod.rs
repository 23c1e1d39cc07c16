//! What surrounds the fabrics of a session: wind and colliders, and how
//! the colliders move during a tick.

mod motion;

use std::sync::Arc;

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

pub use motion::{Motion, Placed};

use crate::body::{Body, PoseMotion};

use crate::error::{CommandError, CommandResult};
use crate::params::MAX_COORDINATE_M;

/// The smallest turbulent eddy a wind may ask for, m.
pub const MIN_EDDY_M: f32 = 1e-3;

/// Most colliders in one scene; each costs a pass over every particle.
pub const MAX_COLLIDERS: usize = 64;

/// A wind field: a uniform velocity, optionally varied in time by gusts and
/// in space and time by turbulence. Deterministic in simulated time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Wind {
    /// Mean air velocity, m/s, world frame.
    pub velocity: Vec3,
    /// Gust strength as a fraction of the mean speed (0 = steady).
    pub gust_amplitude: f32,
    /// Gust frequency, Hz.
    pub gust_frequency_hz: f32,
    /// Turbulent velocity as a fraction of the mean speed (0 = none).
    pub turbulence: f32,
    /// Size of turbulent eddies, m.
    pub turbulence_scale_m: f32,
}

impl Wind {
    /// The demo's gusting 1.5 m/s breeze along +z: the wind the demo
    /// curtain hangs in (`twill serve`, `twill demo`), and the one the
    /// tests hang curtains in to check it neither tears nor goes still.
    pub fn demo_breeze() -> Wind {
        Wind {
            velocity: Vec3::new(0.0, 0.0, 1.5),
            gust_amplitude: 0.5,
            gust_frequency_hz: 0.4,
            turbulence: 0.3,
            turbulence_scale_m: 0.2,
        }
    }

    pub fn steady(velocity: Vec3) -> Wind {
        Wind {
            velocity,
            ..Wind::default()
        }
    }

    pub fn validate(&self) -> CommandResult<()> {
        if !self.velocity.is_finite() {
            return Err(CommandError::NotFinite {
                field: "wind.velocity",
            });
        }
        if self.velocity.length() > 100.0 {
            return Err(CommandError::OutOfRange {
                field: "wind.velocity",
                message: "faster than 100 m/s".into(),
            });
        }
        // Eddies under a millimetre: the field's `point / scale` overflows
        // for a subnormal scale, and nothing woven is that fine.
        let scale = self.turbulence_scale_m;
        if scale.is_finite() && scale != 0.0 && scale.abs() < MIN_EDDY_M {
            return Err(CommandError::OutOfRange {
                field: "wind.turbulence_scale_m",
                message: format!("{scale} is below {MIN_EDDY_M} m (0 for none)"),
            });
        }
        for (field, v, hi) in [
            ("wind.gust_amplitude", self.gust_amplitude, 10.0),
            ("wind.gust_frequency_hz", self.gust_frequency_hz, 100.0),
            ("wind.turbulence", self.turbulence, 10.0),
            ("wind.turbulence_scale_m", self.turbulence_scale_m, 1e3),
        ] {
            if !v.is_finite() {
                return Err(CommandError::NotFinite { field });
            }
            if !(0.0..=hi).contains(&v) {
                return Err(CommandError::OutOfRange {
                    field,
                    message: format!("{v} is outside 0..={hi}"),
                });
            }
        }
        Ok(())
    }

    /// Air velocity at `point` at simulated time `time_s`.
    #[inline]
    pub fn at(&self, point: Vec3, time_s: f32) -> Vec3 {
        let speed = self.velocity.length();
        let mut v = self.velocity;
        if self.gust_amplitude > 0.0 {
            let phase = std::f32::consts::TAU * self.gust_frequency_hz * time_s;
            // Two incommensurate sines so gusts do not repeat exactly.
            v *= 1.0 + self.gust_amplitude * 0.5 * (phase.sin() + (1.618 * phase + 1.3).sin());
        }
        if self.turbulence > 0.0 && self.turbulence_scale_m > 0.0 {
            let q = point / self.turbulence_scale_m;
            let w = std::f32::consts::TAU * time_s * speed / self.turbulence_scale_m.max(1e-3);
            let n = Vec3::new(
                (q.y * 1.7 + q.z * 0.9 + w * 0.31).sin() + (q.x * 2.3 - w * 0.17).sin() * 0.5,
                (q.z * 1.3 + q.x * 1.1 + w * 0.23).sin() + (q.y * 2.9 + w * 0.13).sin() * 0.5,
                (q.x * 1.9 + q.y * 0.7 + w * 0.29).sin() + (q.z * 2.1 - w * 0.11).sin() * 0.5,
            );
            v += n * (self.turbulence * speed / 1.5);
        }
        v
    }
}

/// The shape of a collider, world frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// The half-space behind a plane through `point` with outward `normal`.
    Plane {
        point: Vec3,
        normal: Vec3,
    },
    Sphere {
        center: Vec3,
        radius: f32,
    },
    /// A segment `a`–`b` swept by `radius`.
    Capsule {
        a: Vec3,
        b: Vec3,
        radius: f32,
    },
    /// An oriented box.
    Box {
        center: Vec3,
        half_extents: Vec3,
        rotation: Quat,
    },
    /// A body's closed mesh, placed by a rigid transform (body frame to
    /// world: rotate, then translate).
    Mesh {
        body: Arc<Body>,
        translation: Vec3,
        rotation: Quat,
    },
}

/// A rigid obstacle the fabric cannot enter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Collider {
    pub shape: Shape,
    /// Extra clearance kept between the surface and a particle, m (on top of
    /// half the yarn diameter).
    pub thickness_m: f32,
    /// Coulomb friction coefficient (combined with the fabric's by geometric mean).
    pub friction: f32,
}

impl Collider {
    pub fn new(shape: Shape) -> Collider {
        Collider {
            shape,
            thickness_m: 1e-3,
            friction: 0.5,
        }
    }

    pub fn validate(&self) -> CommandResult<()> {
        let finite = |v: Vec3| v.is_finite() && v.abs().max_element() < MAX_COORDINATE_M;
        let unit = |q: Quat| q.is_finite() && (q.length() - 1.0).abs() < 1e-3;
        let ok = match &self.shape {
            &Shape::Plane { point, normal } => {
                finite(point) && finite(normal) && normal.length() > 1e-6
            }
            &Shape::Sphere { center, radius } => {
                finite(center) && radius.is_finite() && radius > 0.0 && radius < MAX_COORDINATE_M
            }
            &Shape::Capsule { a, b, radius } => {
                finite(a)
                    && finite(b)
                    && radius.is_finite()
                    && radius > 0.0
                    && radius < MAX_COORDINATE_M
            }
            &Shape::Box {
                center,
                half_extents,
                rotation,
            } => {
                finite(center)
                    && finite(half_extents)
                    && half_extents.min_element() > 0.0
                    && unit(rotation)
            }
            Shape::Mesh {
                translation,
                rotation,
                ..
            } => finite(*translation) && unit(*rotation),
        };
        if !ok {
            return Err(CommandError::OutOfRange {
                field: "collider.shape",
                message: "needs finite positions, positive sizes and a unit normal or rotation"
                    .into(),
            });
        }
        if !self.thickness_m.is_finite() || !(0.0..=1.0).contains(&self.thickness_m) {
            return Err(CommandError::OutOfRange {
                field: "collider.thickness_m",
                message: "must be 0..=1 m".into(),
            });
        }
        if !self.friction.is_finite() || !(0.0..=10.0).contains(&self.friction) {
            return Err(CommandError::OutOfRange {
                field: "collider.friction",
                message: "must be 0..=10".into(),
            });
        }
        Ok(())
    }

    /// Signed distance from `p` to the surface (negative inside) and the
    /// outward unit normal there.
    #[inline]
    pub fn distance(&self, p: Vec3) -> (f32, Vec3) {
        self.distance_within(p, self.thickness_m + 5e-3)
    }

    /// [`Collider::distance`], exact out to `reach` (a body's grid is
    /// exact near its surface; past that it holds a lower bound).
    #[inline]
    pub fn distance_within(&self, p: Vec3, reach: f32) -> (f32, Vec3) {
        match &self.shape {
            &Shape::Plane { point, normal } => {
                let n = normal.normalize();
                ((p - point).dot(n), n)
            }
            &Shape::Sphere { center, radius } => {
                let d = p - center;
                let len = d.length();
                (len - radius, if len > 1e-12 { d / len } else { Vec3::Y })
            }
            &Shape::Capsule { a, b, radius } => {
                let ab = b - a;
                let h = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
                let d = p - (a + ab * h);
                let len = d.length();
                (len - radius, if len > 1e-12 { d / len } else { Vec3::Y })
            }
            &Shape::Box {
                center,
                half_extents,
                rotation,
            } => {
                let local = rotation.inverse() * (p - center);
                let q = local.abs() - half_extents;
                if q.max_element() > 0.0 {
                    let outside = q.max(Vec3::ZERO);
                    let len = outside.length();
                    let n_local = outside * local.signum() / len.max(1e-12);
                    (len, rotation * n_local)
                } else {
                    // Inside: the nearest face.
                    let axis = if q.x > q.y && q.x > q.z {
                        Vec3::X * local.x.signum()
                    } else if q.y > q.z {
                        Vec3::Y * local.y.signum()
                    } else {
                        Vec3::Z * local.z.signum()
                    };
                    (q.max_element(), rotation * axis)
                }
            }
            Shape::Mesh {
                body,
                translation,
                rotation,
            } => {
                let (d, n) = body.distance(rotation.inverse() * (p - *translation), reach);
                (d, *rotation * n)
            }
        }
    }

    /// A lower bound on [`Collider::distance`] that changes by at most the
    /// distance `p` moves (what row culling needs): the distance itself
    /// for the analytic shapes, the distance to the mesh's bounding box for
    /// a body (the grid's interpolated distance is not 1-Lipschitz).
    #[inline]
    pub fn bound_distance(&self, p: Vec3) -> f32 {
        match &self.shape {
            Shape::Mesh {
                body,
                translation,
                rotation,
            } => {
                let (lo, hi) = body.bounds();
                box_distance(rotation.inverse() * (p - *translation), lo, hi)
            }
            _ => self.distance(p).0,
        }
    }
}

/// Signed distance from `p` to the box `lo..hi` (negative inside): a true
/// lower bound on the distance to anything the box holds.
#[inline]
pub(crate) fn box_distance(p: Vec3, lo: Vec3, hi: Vec3) -> f32 {
    let q = (p - 0.5 * (lo + hi)).abs() - 0.5 * (hi - lo);
    q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
}

/// Everything around the fabrics that the solver reads each tick.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    pub wind: Wind,
    /// Each collider as it stands when the tick ends.
    pub colliders: Vec<Collider>,
    /// How `colliders[i]` moves during the tick, where it does (missing or
    /// `None`: it stands still; a collider that changed shape jumps).
    #[serde(default)]
    pub motions: Vec<Option<Motion>>,
    /// How the vertices of `colliders[i]`'s body move during the tick,
    /// where it is posed (then its mesh is met as posed, not as built;
    /// `crate::body::pose`). Not saved with a scene: a session keeps its
    /// poses itself.
    #[serde(skip)]
    pub poses: Vec<Option<PoseMotion>>,
}

impl Scene {
    pub fn validate(&self) -> CommandResult<()> {
        self.wind.validate()?;
        if self.colliders.len() > MAX_COLLIDERS {
            return Err(CommandError::OutOfRange {
                field: "colliders",
                message: format!("at most {MAX_COLLIDERS}"),
            });
        }
        if self.motions.len() > self.colliders.len() {
            return Err(CommandError::OutOfRange {
                field: "motions",
                message: "one per collider at most".into(),
            });
        }
        self.motions
            .iter()
            .flatten()
            .try_for_each(Motion::validate)?;
        if self.poses.len() > self.colliders.len() {
            return Err(CommandError::OutOfRange {
                field: "poses",
                message: "one per collider at most".into(),
            });
        }
        for (c, pose) in self.colliders.iter().zip(&self.poses) {
            let Some(pose) = pose else { continue };
            let Shape::Mesh { body, .. } = &c.shape else {
                return Err(CommandError::OutOfRange {
                    field: "poses",
                    message: "only a body collider can be posed".into(),
                });
            };
            for positions in [&pose.from, &pose.to] {
                crate::body::check_pose(body, positions).map_err(|e| CommandError::OutOfRange {
                    field: "poses",
                    message: e.to_string(),
                })?;
            }
        }
        self.colliders.iter().try_for_each(Collider::validate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(shape: Shape, p: Vec3, distance: f32, normal: Vec3) {
        let (d, n) = Collider::new(shape.clone()).distance(p);
        assert!(
            (d - distance).abs() < 1e-5,
            "{shape:?} at {p}: distance {d}, expected {distance}"
        );
        assert!(
            (n - normal).length() < 1e-5,
            "{shape:?} at {p}: normal {n}, expected {normal}"
        );
    }

    #[test]
    fn signed_distances() {
        check(
            Shape::Plane {
                point: Vec3::ZERO,
                normal: Vec3::Y * 2.0,
            },
            Vec3::new(3.0, -0.5, 1.0),
            -0.5,
            Vec3::Y,
        );
        check(
            Shape::Sphere {
                center: Vec3::ZERO,
                radius: 1.0,
            },
            Vec3::new(0.0, 0.0, 2.0),
            1.0,
            Vec3::Z,
        );
        check(
            Shape::Capsule {
                a: Vec3::ZERO,
                b: Vec3::X * 2.0,
                radius: 0.5,
            },
            Vec3::new(1.0, 0.25, 0.0),
            -0.25,
            Vec3::Y,
        );
        check(
            Shape::Capsule {
                a: Vec3::ZERO,
                b: Vec3::X * 2.0,
                radius: 0.5,
            },
            Vec3::new(3.0, 0.0, 0.0),
            0.5,
            Vec3::X,
        );
        let boxed = Shape::Box {
            center: Vec3::ZERO,
            half_extents: Vec3::new(1.0, 2.0, 3.0),
            rotation: Quat::IDENTITY,
        };
        check(boxed.clone(), Vec3::new(0.0, 2.5, 0.0), 0.5, Vec3::Y);
        check(boxed, Vec3::new(0.9, 0.0, 0.0), -0.1, Vec3::X);
        let turned = Shape::Box {
            center: Vec3::ZERO,
            half_extents: Vec3::new(1.0, 2.0, 3.0),
            rotation: Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        };
        check(turned, Vec3::new(0.0, 1.5, 0.0), 0.5, Vec3::Y);
    }

    #[test]
    fn bad_colliders_and_wind_are_refused() {
        assert!(
            Collider::new(Shape::Sphere {
                center: Vec3::NAN,
                radius: 1.0
            })
            .validate()
            .is_err()
        );
        assert!(
            Collider::new(Shape::Sphere {
                center: Vec3::ZERO,
                radius: -1.0
            })
            .validate()
            .is_err()
        );
        assert!(
            Collider::new(Shape::Plane {
                point: Vec3::ZERO,
                normal: Vec3::ZERO
            })
            .validate()
            .is_err()
        );
        assert!(
            Wind::steady(Vec3::new(f32::INFINITY, 0.0, 0.0))
                .validate()
                .is_err()
        );
        assert!(
            Wind {
                gust_amplitude: -1.0,
                ..Wind::default()
            }
            .validate()
            .is_err()
        );
        Wind::steady(Vec3::X * 5.0).validate().unwrap();
    }
}
