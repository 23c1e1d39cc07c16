//! The plain HTTP routes: `/healthz`, `/metrics`, `GET` and `POST
//! /v1/sessions`, and the landing page when no viewer is built.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use crate::session::SessionHandle;

use super::*;

pub(super) async fn metrics(State(app): State<Arc<App>>) -> impl IntoResponse {
    (
        [(
            header::CONTENT_TYPE,
            "application/openmetrics-text; version=1.0.0; charset=utf-8",
        )],
        app.ctx.metrics.render(),
    )
}

pub(super) async fn sessions(State(app): State<Arc<App>>) -> impl IntoResponse {
    let list: Vec<serde_json::Value> = app
        .sessions
        .read()
        .unwrap_or_else(|e| e.into_inner())
        .values()
        .filter(|s| s.is_alive())
        .map(|s| {
            let path = twill_proto::ws_path(&s.name);
            let ws = match &app.ctx.config.public_url {
                Some(base) => format!(
                    "{}{path}",
                    base.trim_end_matches('/').replacen("http", "ws", 1)
                ),
                None => path,
            };
            serde_json::json!({ "name": s.name, "ws": ws, "instance": app.ctx.config.instance_id })
        })
        .collect();
    (
        [(header::CONTENT_TYPE, "application/json")],
        serde_json::to_string(&list).unwrap_or_default(),
    )
}

#[derive(Deserialize)]
struct NewSession {
    name: String,
    viewer_token: Option<String>,
    editor_token: Option<String>,
}

/// `POST /v1/sessions` with `Authorization: Bearer ADMIN_TOKEN` and a JSON
/// body `{"name": …, "viewer_token"?: …, "editor_token"?: …}`: starts an
/// empty session (or restores a saved one of that name) and answers its
/// tokens and WebSocket path.
pub(super) async fn create_session(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
    body: axum::body::Bytes,
) -> Response {
    let Some(admin) = app.ctx.config.admin_token.as_deref() else {
        return (
            StatusCode::FORBIDDEN,
            "creating sessions is disabled (no admin token configured)\n",
        )
            .into_response();
    };
    let bearer = headers
        .get(header::AUTHORIZATION)
        .and_then(|h| h.to_str().ok())
        .and_then(|h| h.strip_prefix("Bearer "));
    if !bearer.is_some_and(|b| crate::auth::tokens_match(b, admin)) {
        return (
            StatusCode::UNAUTHORIZED,
            "Authorization: Bearer ADMIN_TOKEN is required\n",
        )
            .into_response();
    }
    let req: NewSession = match serde_json::from_slice(&body) {
        Ok(r) => r,
        Err(e) => return (StatusCode::BAD_REQUEST, format!("body: {e}\n")).into_response(),
    };
    if !valid_session_name(&req.name) {
        return (StatusCode::BAD_REQUEST, "name: 1..=64 of A-Z a-z 0-9 _ -\n").into_response();
    }
    if app.ctx.shutting_down.load(Ordering::SeqCst) {
        return (
            StatusCode::SERVICE_UNAVAILABLE,
            "draining: no new sessions\n",
        )
            .into_response();
    }
    let mut sessions = app.sessions.write().unwrap_or_else(|e| e.into_inner());
    if sessions.get(&req.name).is_some_and(|s| s.is_alive()) {
        return (
            StatusCode::CONFLICT,
            format!("session {:?} exists\n", req.name),
        )
            .into_response();
    }
    let s = match SessionHandle::spawn(
        &req.name,
        req.viewer_token,
        req.editor_token,
        app.ctx.clone(),
    ) {
        Ok(s) => s,
        Err(e) => {
            return (
                StatusCode::INTERNAL_SERVER_ERROR,
                format!("starting the session: {e}\n"),
            )
                .into_response();
        }
    };
    sessions.insert(req.name.clone(), s.clone());
    let json = serde_json::json!({ "name": s.name, "viewer_token": s.viewer_token, "editor_token": s.editor_token, "ws": twill_proto::ws_path(&s.name), "restored": s.restored });
    (
        StatusCode::CREATED,
        [(header::CONTENT_TYPE, "application/json")],
        json.to_string(),
    )
        .into_response()
}

pub(super) async fn index() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        "<!doctype html><title>twill</title><h1>twill</h1><p>The browser viewer is not built: run <code>scripts/run</code> \
         (or <code>npm ci && npm run build</code> in <code>clients/web</code>). The WebSocket API is at \
         <code>/v1/sessions/{session}/ws?token=TOKEN</code>; see <code>proto/twill/v1/twill.proto</code>. \
         Metrics: <a href=/metrics>/metrics</a>.</p>",
    )
}
