//! Readers of single fields: vectors, points, rotations, numbers in range, enums, names, edges, counts.

use glam::{Quat, Vec3};
use twill_proto::v1 as pb;
use twill_sim::Edge;

use super::*;

pub(super) fn vec3(v: &Option<pb::Vec3>, field: &str) -> ApiResult<Vec3> {
    let v = v.as_ref().ok_or_else(|| ApiError::missing(field))?;
    point(v, field)
}

pub(super) fn point(v: &pb::Vec3, field: &str) -> ApiResult<Vec3> {
    let p = Vec3::new(v.x, v.y, v.z);
    if !p.is_finite() {
        return Err(ApiError::invalid(
            field,
            format!("{field} is not finite ({}, {}, {})", v.x, v.y, v.z),
        ));
    }
    if p.abs().max_element() > MAX_COORDINATE_M {
        return Err(ApiError::range(
            field,
            format!("{field} lies beyond ±{MAX_COORDINATE_M} m"),
        ));
    }
    Ok(p)
}

pub(super) fn quat(q: &Option<pb::Quat>, field: &str) -> ApiResult<Quat> {
    let Some(q) = q else {
        return Ok(Quat::IDENTITY);
    };
    let v = Quat::from_xyzw(q.x, q.y, q.z, q.w);
    if !v.is_finite() {
        return Err(ApiError::invalid(field, format!("{field} is not finite")));
    }
    if v.length_squared() == 0.0 {
        return Ok(Quat::IDENTITY);
    }
    if (v.length() - 1.0).abs() > 1e-3 {
        return Err(ApiError::invalid(
            field,
            format!("{field} is not a unit quaternion (length {})", v.length()),
        ));
    }
    Ok(v.normalize())
}

pub(super) fn number(v: f32, field: &str, range: std::ops::RangeInclusive<f32>) -> ApiResult<f32> {
    if !v.is_finite() {
        return Err(ApiError::invalid(
            field,
            format!("{field} is not finite ({v})"),
        ));
    }
    if !range.contains(&v) {
        return Err(ApiError::range(
            field,
            format!(
                "{field} = {v} is outside {}..={}",
                range.start(),
                range.end()
            ),
        ));
    }
    Ok(v)
}

/// An enum field's value, refusing values this server does not know.
pub(super) fn known<E: TryFrom<i32>>(v: i32, field: &str) -> ApiResult<E> {
    E::try_from(v)
        .map_err(|_| ApiError::invalid(field, format!("{field} = {v} is not a known value")))
}

pub(super) fn name(v: &str, field: &str) -> ApiResult<String> {
    if v.chars().count() > MAX_NAME_CHARS {
        return Err(ApiError::range(
            field,
            format!("{field} is longer than {MAX_NAME_CHARS} characters"),
        ));
    }
    Ok(v.to_owned())
}

pub(super) fn edge(v: i32, field: &str) -> ApiResult<Option<Edge>> {
    Ok(match known::<pb::Edge>(v, field)? {
        pb::Edge::Unspecified => None,
        pb::Edge::Top => Some(Edge::First),
        pb::Edge::Bottom => Some(Edge::Last),
        pb::Edge::Left => Some(Edge::Start),
        pb::Edge::Right => Some(Edge::End),
    })
}

pub(super) fn count(v: u32, field: &str) -> ApiResult<usize> {
    let lo = twill_sim::spec::MIN_YARNS as u32;
    let hi = twill_sim::spec::MAX_YARNS as u32;
    if !(lo..=hi).contains(&v) {
        return Err(ApiError::range(
            field,
            format!("{field} = {v} is outside {lo}..={hi}"),
        ));
    }
    Ok(v as usize)
}
