//! `AddBody` and `RemoveBody`: a body file read, repaired and given its
//! distance grid here, off the session thread (a 70k-triangle body takes
//! ~2 s to grid), so the command the session applies holds the built body.

use std::sync::Arc;

use twill_proto::v1 as pb;
use twill_sim::Body;

use super::*;
use crate::api::command::BodyUpload;

/// The distance-grid cells an upload may ask for, m (finer is slower to
/// build and coarsened to the grid's sample budget anyway).
pub const BODY_CELL_RANGE: std::ops::RangeInclusive<f32> = 1e-3..=5e-2;

/// A body name: what a URL path segment carries without escaping.
pub fn body_name(v: &str, field: &str) -> ApiResult<String> {
    let plain = !v.is_empty()
        && v.len() <= MAX_NAME_CHARS
        && !v.starts_with('.')
        && v.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
    if !plain {
        return Err(ApiError::invalid(
            field,
            format!(
                "{field} = {v:?}: a body's name is 1..={MAX_NAME_CHARS} of A-Z a-z 0-9 - _ . (not starting with .)"
            ),
        ));
    }
    Ok(v.to_owned())
}

pub(super) fn add_body(c: &pb::AddBody) -> ApiResult<Command> {
    let name = body_name(&c.name, "add_body.name")?;
    if c.data.is_empty() {
        return Err(ApiError::missing("add_body.data"));
    }
    let cell = if c.cell_m == 0.0 {
        twill_sim::body::DEFAULT_CELL_M
    } else {
        number(c.cell_m, "add_body.cell_m", BODY_CELL_RANGE)?
    };
    let bad = |e: twill_sim::body::BodyError| {
        ApiError::invalid("add_body.data", format!("body {name:?}: {e}"))
    };
    let (mesh, repairs, format, skin) = crate::body::read_skinned_body(&c.data).map_err(bad)?;
    let body = Body::new(name.clone(), mesh, cell).map_err(bad)?;
    let warnings = repairs
        .warnings()
        .into_iter()
        .map(|w| format!("body {name:?} ({}): {w}", format.name()))
        .collect();
    Ok(Command::AddBody(BodyUpload {
        body: Arc::new(body),
        skin: skin.map(Arc::new),
        warnings,
    }))
}

pub(super) fn remove_body(c: &pb::RemoveBody) -> ApiResult<Command> {
    Ok(Command::RemoveBody(body_name(&c.name, "remove_body.name")?))
}

/// What a client learns of a body (and its skin's joints, where it has one).
pub fn body_info(b: &Body, skin: Option<&twill_sim::body::Skin>) -> pb::BodyInfo {
    let (min, max) = b.bounds();
    pb::BodyInfo {
        name: b.name.clone(),
        vertices: b.mesh().positions.len() as u32,
        triangles: b.mesh().triangles.len() as u32,
        min: Some(vec3_to_proto(min)),
        max: Some(vec3_to_proto(max)),
        grid_bytes: b.bytes() as u64,
        cell_m: b.field().cell,
        joints: skin.map_or_else(Vec::new, |s| {
            s.joints.iter().map(|j| j.name.clone()).collect()
        }),
    }
}

/// `msg` as other clients hear of it: an upload without its file.
pub fn without_body_data(mut msg: pb::ClientMessage) -> pb::ClientMessage {
    if let Some(pb::client_message::Command::AddBody(c)) = &mut msg.command {
        c.data.clear();
    }
    msg
}
