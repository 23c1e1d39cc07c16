//! Wind and colliders, checked.

use glam::Vec3;
use twill_proto::v1 as pb;
use twill_sim::{Collider, Shape, Wind};

use super::*;

pub fn wind(w: &pb::Wind, field: &str) -> ApiResult<Wind> {
    let wind = Wind {
        // No velocity: still air.
        velocity: match &w.velocity {
            Some(v) => point(v, &format!("{field}.velocity"))?,
            None => Vec3::ZERO,
        },
        gust_amplitude: w.gust_amplitude,
        gust_frequency_hz: w.gust_frequency_hz,
        turbulence: w.turbulence,
        turbulence_scale_m: w.turbulence_scale_m,
    };
    wind.validate().map_err(|e| {
        let mut a = ApiError::from(e);
        a.field = a.field.replacen("wind", field, 1);
        a
    })?;
    Ok(wind)
}

/// A collider as a command gives it: a shape, checked, or a body by name,
/// its placement checked (the name is resolved by the session).
pub fn collider_spec(c: &pb::Collider, field: &str) -> ApiResult<ColliderSpec> {
    use pb::collider::Shape as S;
    let Some(S::Mesh(m)) = &c.shape else {
        return collider(c, field).map(ColliderSpec::Shape);
    };
    let f = |k: &str| format!("{field}.{k}");
    if m.body.is_empty() || m.body.len() > 64 {
        return Err(ApiError::invalid(
            f("mesh.body"),
            "a body's name is 1..=64 bytes",
        ));
    }
    Ok(ColliderSpec::Body {
        name: m.body.clone(),
        // Unset: where the body file put it.
        translation: match &m.translation {
            Some(v) => point(v, &f("mesh.translation"))?,
            None => Vec3::ZERO,
        },
        rotation: quat(&m.rotation, &f("mesh.rotation"))?,
        thickness_m: number(c.thickness_m, &f("thickness_m"), 0.0..=1.0)?,
        friction: number(c.friction, &f("friction"), 0.0..=5.0)?,
    })
}

/// A collider of an analytic shape (a body needs the session: see
/// [`collider_spec`]).
pub fn collider(c: &pb::Collider, field: &str) -> ApiResult<Collider> {
    use pb::collider::Shape as S;
    let f = |k: &str| format!("{field}.{k}");
    let radius = |r: f32, k: &str| number(r, &f(k), 1e-4..=MAX_COORDINATE_M);
    let shape = match c
        .shape
        .as_ref()
        .ok_or_else(|| ApiError::missing(f("shape")))?
    {
        S::Plane(p) => {
            let normal = vec3(&p.normal, &f("plane.normal"))?;
            if normal.length() < 1e-6 {
                return Err(ApiError::invalid(f("plane.normal"), "plane normal is zero"));
            }
            Shape::Plane {
                point: vec3(&p.point, &f("plane.point"))?,
                normal: normal.normalize(),
            }
        }
        S::Sphere(s) => Shape::Sphere {
            center: vec3(&s.center, &f("sphere.center"))?,
            radius: radius(s.radius, "sphere.radius")?,
        },
        S::Capsule(s) => Shape::Capsule {
            a: vec3(&s.a, &f("capsule.a"))?,
            b: vec3(&s.b, &f("capsule.b"))?,
            radius: radius(s.radius, "capsule.radius")?,
        },
        S::Box(b) => {
            let half = vec3(&b.half_extents, &f("box.half_extents"))?;
            if half.min_element() <= 0.0 {
                return Err(ApiError::range(
                    f("box.half_extents"),
                    "every half extent must be > 0",
                ));
            }
            Shape::Box {
                center: vec3(&b.center, &f("box.center"))?,
                half_extents: half,
                rotation: quat(&b.rotation, &f("box.rotation"))?,
            }
        }
        S::Mesh(m) => {
            return Err(ApiError::invalid(
                f("mesh"),
                format!("body {:?}: a body is placed through a session", m.body),
            ));
        }
    };
    let collider = Collider {
        shape,
        thickness_m: number(c.thickness_m, &f("thickness_m"), 0.0..=1.0)?,
        friction: number(c.friction, &f("friction"), 0.0..=5.0)?,
    };
    collider.validate()?;
    Ok(collider)
}
