//! Conversions from the simulation's types to the wire's, in one place.

use axum::body::Bytes;
use glam::{Quat, Vec3};
use prost::Message;
use twill_proto::v1 as pb;
use twill_sim::{Collider, Draft, LinkDir, LinkId, PinWhich, Shape, Wind};

use super::{ApiError, ApiResult, LinkIndices};

/// A vector as the wire carries it.
pub fn vec3_to_proto(v: Vec3) -> pb::Vec3 {
    pb::Vec3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

pub fn draft_to_proto(d: &Draft) -> pb::Draft {
    let mut warp_up = Vec::with_capacity(d.ends() * d.picks());
    for t in 0..d.picks() {
        for s in 0..d.ends() {
            warp_up.push(u8::from(d.get(s as i64, t as i64)));
        }
    }
    let rgb = |c: twill_sim::Rgb| (c.0[0] as u32) << 16 | (c.0[1] as u32) << 8 | c.0[2] as u32;
    pb::Draft {
        ends: d.ends() as u32,
        picks: d.picks() as u32,
        warp_up,
        warp_colours: (0..d.ends()).map(|s| rgb(d.warp_colour(s))).collect(),
        weft_colours: (0..d.picks()).map(|t| rgb(d.weft_colour(t))).collect(),
    }
}

pub fn collider_to_proto(c: &Collider) -> pb::Collider {
    use pb::collider::Shape as S;
    let v = |v: Vec3| Some(vec3_to_proto(v));
    let q = |q: Quat| {
        Some(pb::Quat {
            x: q.x,
            y: q.y,
            z: q.z,
            w: q.w,
        })
    };
    let shape = match c.shape.clone() {
        Shape::Plane { point, normal } => S::Plane(pb::Plane {
            point: v(point),
            normal: v(normal),
        }),
        Shape::Sphere { center, radius } => S::Sphere(pb::Sphere {
            center: v(center),
            radius,
        }),
        Shape::Capsule { a, b, radius } => S::Capsule(pb::Capsule {
            a: v(a),
            b: v(b),
            radius,
        }),
        Shape::Box {
            center,
            half_extents,
            rotation,
        } => S::Box(pb::Box {
            center: v(center),
            half_extents: v(half_extents),
            rotation: q(rotation),
        }),
        Shape::Mesh {
            body,
            translation,
            rotation,
        } => S::Mesh(pb::BodyPlacement {
            body: body.name.clone(),
            translation: v(translation),
            rotation: q(rotation),
        }),
    };
    pb::Collider {
        shape: Some(shape),
        thickness_m: c.thickness_m,
        friction: c.friction,
    }
}

pub fn wind_to_proto(w: &Wind) -> pb::Wind {
    pb::Wind {
        velocity: Some(vec3_to_proto(w.velocity)),
        gust_amplitude: w.gust_amplitude,
        gust_frequency_hz: w.gust_frequency_hz,
        turbulence: w.turbulence,
        turbulence_scale_m: w.turbulence_scale_m,
    }
}

pub fn encode(body: pb::server_message::Body) -> Bytes {
    Bytes::from(pb::ServerMessage { body: Some(body) }.encode_to_vec())
}

/// Link ids as the wire numbers them (see the proto header).
pub fn link_indices(links: &[LinkId], m: usize) -> pb::Links {
    let mut out = pb::Links::default();
    for l in links {
        match l.dir {
            LinkDir::Weft => out.weft.push(l.t * (m as u32 - 1) + l.s),
            LinkDir::Warp => out.warp.push(l.t * m as u32 + l.s),
            LinkDir::Seam => out.seam.push(l.s),
        }
    }
    out
}

/// Wire link indices as links of an `m`×`n` fabric with `seams` stitches.
pub fn links_from_indices(
    links: &LinkIndices,
    m: usize,
    n: usize,
    seams: usize,
    field: &str,
) -> ApiResult<Vec<LinkId>> {
    let (m32, n32) = (m as u32, n as u32);
    let mut out = Vec::with_capacity(links.weft.len() + links.warp.len() + links.seam.len());
    for &i in &links.weft {
        let (s, t) = (i % (m32 - 1), i / (m32 - 1));
        if t >= n32 {
            return Err(ApiError::range(
                format!("{field}.weft"),
                format!(
                    "weft link {i} is outside the {m}×{n} fabric ({} weft links)",
                    (m - 1) * n
                ),
            ));
        }
        out.push(LinkId {
            dir: LinkDir::Weft,
            s,
            t,
        });
    }
    for &i in &links.warp {
        let (s, t) = (i % m32, i / m32);
        if t >= n32 - 1 {
            return Err(ApiError::range(
                format!("{field}.warp"),
                format!(
                    "warp link {i} is outside the {m}×{n} fabric ({} warp links)",
                    m * (n - 1)
                ),
            ));
        }
        out.push(LinkId {
            dir: LinkDir::Warp,
            s,
            t,
        });
    }
    for &k in &links.seam {
        if k as usize >= seams {
            return Err(ApiError::range(
                format!("{field}.seam"),
                format!("seam link {k} is outside the fabric's {seams} stitches"),
            ));
        }
        out.push(LinkId::seam(k as usize));
    }
    Ok(out)
}

pub fn pin_which(w: PinWhich) -> pb::PinWhich {
    match w {
        PinWhich::Pair => pb::PinWhich::Pair,
        PinWhich::Weft => pb::PinWhich::Weft,
        PinWhich::Warp => pb::PinWhich::Warp,
    }
}
