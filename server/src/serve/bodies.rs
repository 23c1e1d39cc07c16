//! `PUT /v1/sessions/{session}/bodies/{name}`: a body file uploaded as the
//! request's body (a 70k-triangle GLB is ~1.3 MB, past the WebSocket's
//! message limit), with the editor token, at most `limits.max_body_bytes`.
//! It is the `AddBody` command (read and gridded off the runtime, taking
//! one of the server's body-build permits, journaled before the answer),
//! answered as JSON: `201` with the body as read, or the refusal's code,
//! field and message with a matching HTTP status.
//!
//! `GET` of the same path, with either token, answers the body's repaired
//! mesh as GLB (`model/gltf-binary`): what the browser viewer draws.
//! `GET /v1/sessions/{session}/colliders/{id}/pose` answers a posed body
//! collider's vertices, in its body's frame and mesh order, as
//! little-endian f32 x, y, z (`application/octet-stream`), its pose tag
//! (`ColliderState.pose`) in `X-Twill-Pose`; `404` where it is at rest.

use std::sync::Arc;

use axum::extract::{ConnectInfo, Path, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use twill_proto::v1 as pb;

use crate::api::{self, ApiError};
use crate::session::SessionHandle;

use super::*;
use pb::ErrorCode;

#[derive(Deserialize)]
pub(super) struct BodyQuery {
    token: Option<String>,
    /// The distance grid's cell, mm (default 4).
    cell_mm: Option<f32>,
}

/// The bearer token, else `?token=`.
fn token(headers: &HeaderMap, q: &BodyQuery) -> Option<String> {
    let bearer = headers
        .get(header::AUTHORIZATION)
        .and_then(|h| h.to_str().ok())
        .and_then(|h| h.strip_prefix("Bearer "));
    bearer.map(str::to_owned).or_else(|| q.token.clone())
}

/// A refusal as JSON, with the HTTP status its code means.
fn refusal(e: &ApiError) -> Response {
    let status = match e.code {
        ErrorCode::Malformed
        | ErrorCode::Missing
        | ErrorCode::InvalidArgument
        | ErrorCode::OutOfRange => StatusCode::BAD_REQUEST,
        ErrorCode::NotFound => StatusCode::NOT_FOUND,
        ErrorCode::PermissionDenied => StatusCode::FORBIDDEN,
        ErrorCode::RateLimited => StatusCode::TOO_MANY_REQUESTS,
        ErrorCode::TooLarge => StatusCode::PAYLOAD_TOO_LARGE,
        ErrorCode::LimitExceeded | ErrorCode::FailedPrecondition => StatusCode::CONFLICT,
        ErrorCode::Unspecified | ErrorCode::Internal => StatusCode::INTERNAL_SERVER_ERROR,
    };
    let json = serde_json::json!({
        "code": e.code.as_str_name().trim_start_matches("ERROR_CODE_"),
        "field": e.field,
        "message": e.message,
    });
    let mut r = (
        status,
        [(header::CONTENT_TYPE, "application/json")],
        json.to_string(),
    )
        .into_response();
    if status == StatusCode::TOO_MANY_REQUESTS {
        r.headers_mut()
            .insert(header::RETRY_AFTER, header::HeaderValue::from_static("1"));
    }
    r
}

fn refuse(code: ErrorCode, field: &str, message: impl Into<String>) -> Response {
    refusal(&ApiError::new(code, field, message))
}

/// Refuses any role but the editor's.
fn editor_only(role: Option<pb::Role>, session: &str) -> Result<(), Response> {
    match role {
        Some(pb::Role::Editor) => Ok(()),
        Some(_) => Err(refuse(
            ErrorCode::PermissionDenied,
            "",
            "the viewer token may not add bodies; use the editor token",
        )),
        None => Err(refuse(
            ErrorCode::PermissionDenied,
            "",
            format!(
                "the editor token of session {session:?} is required (Authorization: Bearer TOKEN, or ?token=)"
            ),
        )),
    }
}

/// The session, running or restored for this token, and the role the
/// token grants in it.
async fn session_for(
    app: &Arc<App>,
    session: &str,
    token: Option<String>,
) -> Result<(Arc<SessionHandle>, Option<pb::Role>), Response> {
    let s = match app.running(session) {
        Some(s) => s,
        None => super::ws::restore_for(app, session, token.clone()).await?,
    };
    let role = token.as_deref().and_then(|t| s.role_of(t));
    Ok((s, role))
}

pub(super) async fn put_body(
    State(app): State<Arc<App>>,
    Path((session, name)): Path<(String, String)>,
    Query(q): Query<BodyQuery>,
    ConnectInfo(peer): ConnectInfo<std::net::SocketAddr>,
    headers: HeaderMap,
    body: axum::body::Body,
) -> Response {
    let (s, role) = match session_for(&app, &session, token(&headers, &q)).await {
        Ok(found) => found,
        Err(r) => return r,
    };
    if let Err(r) = editor_only(role, &session) {
        return r;
    }
    if app.ctx.shutting_down.load(Ordering::SeqCst) {
        return refuse(ErrorCode::FailedPrecondition, "", "server shutting down");
    }
    let limits = &app.ctx.config.limits;
    let max = limits.max_body_bytes as usize;
    let too_large = |n: String| {
        refuse(
            ErrorCode::TooLarge,
            "add_body.data",
            format!("a body file of {n} bytes is over limits.max_body_bytes = {max}"),
        )
    };
    let declared = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if let Some(n) = declared.filter(|&n| n > max as u64) {
        return too_large(n.to_string());
    }
    let shared = app.rates.bucket(
        &s.name,
        pb::Role::Editor,
        peer.ip(),
        limits.commands_per_second as f64 * rate::ADDRESS_SHARE,
        limits.command_burst as f64 * rate::ADDRESS_SHARE,
    );
    if !shared.lock().unwrap_or_else(|e| e.into_inner()).take() {
        return refuse(
            ErrorCode::RateLimited,
            "",
            "over this address's commands per second; body dropped",
        );
    }
    let Ok(permit) = app.ctx.body_builds.clone().try_acquire_owned() else {
        return refuse(
            ErrorCode::RateLimited,
            "",
            format!(
                "{} bodies are being read on this server now; send it again shortly",
                crate::context::BODY_BUILDS
            ),
        );
    };
    let data = match axum::body::to_bytes(body, max).await {
        Ok(d) => d,
        Err(_) => return too_large(format!("more than {max}")),
    };
    let cell_m = q.cell_mm.map_or(0.0, |mm| mm * 1e-3);
    let msg = pb::ClientMessage {
        seq: 1,
        command: Some(pb::client_message::Command::AddBody(pb::AddBody {
            name,
            data: data.to_vec(),
            cell_m,
        })),
    };
    let bytes = data.len();
    drop(data);
    let checked = tokio::task::spawn_blocking(move || {
        let checked = api::validate(&msg);
        drop(permit);
        (msg, checked)
    })
    .await;
    let (msg, cmd) = match checked {
        Ok((msg, Ok(cmd))) => (msg, cmd),
        Ok((_, Err(e))) => return refusal(&e),
        Err(_) => return refuse(ErrorCode::Internal, "", "reading the body failed"),
    };
    let reply = match s.command_replying(msg, cmd, bytes) {
        Ok(rx) => rx,
        Err(e) => return refusal(&e),
    };
    answered(reply.await.ok())
}

/// The session's answer to an upload, as the HTTP reply.
fn answered(reply: Option<pb::server_message::Body>) -> Response {
    match reply {
        Some(pb::server_message::Body::Ack(ack)) => {
            let b = ack.outcome.and_then(|o| o.body).unwrap_or_default();
            let v = |p: Option<pb::Vec3>| p.map(|p| [p.x, p.y, p.z]);
            let json = serde_json::json!({
                "name": b.name,
                "tick": ack.tick,
                "vertices": b.vertices,
                "triangles": b.triangles,
                "min": v(b.min),
                "max": v(b.max),
                "grid_bytes": b.grid_bytes,
                "cell_m": b.cell_m,
                "joints": b.joints,
                "warnings": ack.warnings,
            });
            (
                StatusCode::CREATED,
                [(header::CONTENT_TYPE, "application/json")],
                json.to_string(),
            )
                .into_response()
        }
        Some(pb::server_message::Body::Error(e)) => refusal(&ApiError::new(
            ErrorCode::try_from(e.code).unwrap_or(ErrorCode::Internal),
            e.field,
            e.message,
        )),
        _ => refuse(
            ErrorCode::Internal,
            "",
            "the session stopped before it answered; nothing of the body was kept",
        ),
    }
}

/// Session `session`, where `token` grants a role in it (viewer or
/// editor); else the refusal.
async fn reader(
    app: &Arc<App>,
    session: &str,
    token: Option<String>,
) -> Result<Arc<SessionHandle>, Response> {
    let (s, role) = session_for(app, session, token).await?;
    match role {
        Some(_) => Ok(s),
        None => Err(refuse(
            ErrorCode::PermissionDenied,
            "",
            format!("a viewer or editor token of session {session:?} is required"),
        )),
    }
}

pub(super) async fn get_pose(
    State(app): State<Arc<App>>,
    Path((session, id)): Path<(String, u32)>,
    Query(q): Query<BodyQuery>,
    headers: HeaderMap,
) -> Response {
    let s = match reader(&app, &session, token(&headers, &q)).await {
        Ok(s) => s,
        Err(r) => return r,
    };
    let Some((tag, vertices)) = s.pose(id) else {
        return refuse(
            ErrorCode::NotFound,
            "id",
            format!(
                "collider {id} of session {session:?} is not posed: no such collider, no body, or its body at rest (GET …/bodies/{{name}})"
            ),
        );
    };
    let bytes = api::vertex_bytes(&vertices);
    (
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_owned()),
            (header::CACHE_CONTROL, "no-cache".to_owned()),
            (
                header::HeaderName::from_static("x-twill-pose"),
                tag.to_string(),
            ),
        ],
        bytes,
    )
        .into_response()
}

pub(super) async fn get_body(
    State(app): State<Arc<App>>,
    Path((session, name)): Path<(String, String)>,
    Query(q): Query<BodyQuery>,
    headers: HeaderMap,
) -> Response {
    let s = match reader(&app, &session, token(&headers, &q)).await {
        Ok(s) => s,
        Err(r) => return r,
    };
    let Some(body) = s.body(&name) else {
        return refuse(
            ErrorCode::NotFound,
            "name",
            format!("no body {name:?} in session {session:?}"),
        );
    };
    match tokio::task::spawn_blocking(move || crate::gltf_out::body_glb(body.mesh())).await {
        Ok(Ok(glb)) => (
            [
                (header::CONTENT_TYPE, "model/gltf-binary"),
                (header::CACHE_CONTROL, "no-cache"),
            ],
            glb,
        )
            .into_response(),
        _ => refuse(ErrorCode::Internal, "", "writing the body's GLB failed"),
    }
}
