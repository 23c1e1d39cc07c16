//! The WebSocket handshake: the session, the origin, the token's role, the
//! client's name and room in the session; then the connection.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use axum::extract::ws::WebSocketUpgrade;
use axum::extract::{ConnectInfo, Path, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use crate::api::MAX_NAME_CHARS;

use super::connection::connection;
use super::*;

#[derive(Deserialize)]
pub(super) struct WsQuery {
    token: Option<String>,
    name: Option<String>,
}

/// Same-origin (the Origin's host:port is the request's Host) or listed.
fn origin_allowed(headers: &HeaderMap, allowed: &[String]) -> bool {
    let Some(origin) = headers.get(header::ORIGIN) else {
        return true;
    };
    let Ok(origin) = origin.to_str() else {
        return false;
    };
    if allowed.iter().any(|a| a == "*" || a == origin) {
        return true;
    }
    let host = headers
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .unwrap_or("");
    let origin_host = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))
        .unwrap_or("");
    !host.is_empty() && origin_host == host
}

fn refuse(app: &App, status: StatusCode, why: String) -> Response {
    app.ctx.metrics.connections_refused.inc();
    tracing::info!(%status, %why, "websocket refused");
    (status, why).into_response()
}

pub(super) async fn ws(
    State(app): State<Arc<App>>,
    Path(session): Path<String>,
    Query(q): Query<WsQuery>,
    ConnectInfo(peer): ConnectInfo<std::net::SocketAddr>,
    headers: HeaderMap,
    upgrade: WebSocketUpgrade,
) -> Response {
    let s = match app.running(&session) {
        Some(s) => s,
        None => match restore_for(&app, &session, q.token.clone()).await {
            Ok(s) => s,
            Err(refusal) => return refusal,
        },
    };
    if !origin_allowed(&headers, &app.ctx.config.allowed_origins) {
        let origin = headers
            .get(header::ORIGIN)
            .and_then(|o| o.to_str().ok())
            .unwrap_or("?")
            .to_owned();
        return refuse(
            &app,
            StatusCode::FORBIDDEN,
            format!("origin {origin} is not allowed\n"),
        );
    }
    let Some(role) = q.token.as_deref().and_then(|t| s.role_of(t)) else {
        return refuse(
            &app,
            StatusCode::UNAUTHORIZED,
            format!(
                "a valid viewer or editor token for session {session:?} is required (?token=...)\n"
            ),
        );
    };
    let name = q.name.unwrap_or_default();
    if name.chars().count() > MAX_NAME_CHARS {
        return refuse(
            &app,
            StatusCode::BAD_REQUEST,
            format!("name is longer than {MAX_NAME_CHARS} characters\n"),
        );
    }
    if s.is_full() {
        return refuse(
            &app,
            StatusCode::SERVICE_UNAVAILABLE,
            format!("session {session:?} is full\n"),
        );
    }
    if app.ctx.shutting_down.load(Ordering::SeqCst) {
        return refuse(
            &app,
            StatusCode::SERVICE_UNAVAILABLE,
            "server shutting down\n".into(),
        );
    }
    // Messages up to the limit are read and answered (TOO_LARGE past the
    // configured limit); the transport's hard cap sits above it.
    let max = app.ctx.config.limits.max_message_bytes as usize;
    let span = tracing::info_span!("client", instance = %app.ctx.config.instance_id, session = %s.name, name = %name);
    upgrade
        .max_message_size(2 * max + 4096)
        .max_frame_size(2 * max + 4096)
        .on_upgrade(move |socket| {
            tracing::Instrument::instrument(connection(socket, app, s, role, name, peer.ip()), span)
        })
}

/// A saved session that does not run here, restored for a client that
/// holds one of its tokens: the token is checked against the session's
/// saved tokens first (nothing is restored for a client without one), and
/// the reading and replaying run off the async runtime.
pub(super) async fn restore_for(
    app: &Arc<App>,
    session: &str,
    token: Option<String>,
) -> Result<Arc<SessionHandle>, Response> {
    let not_found = || {
        refuse(
            app,
            StatusCode::NOT_FOUND,
            format!("no session {session:?}\n"),
        )
    };
    let Some(root) = app.ctx.config.state_dir.clone() else {
        return Err(not_found());
    };
    if !valid_session_name(session) {
        return Err(not_found());
    }
    let name = session.to_owned();
    let tokens = tokio::task::spawn_blocking(move || crate::store::Store::tokens(&root, &name))
        .await
        .ok()
        .and_then(|r| r.ok())
        .flatten();
    let Some((viewer, editor)) = tokens else {
        return Err(not_found());
    };
    let granted = token.is_some_and(|t| {
        crate::auth::tokens_match(&t, &viewer) || crate::auth::tokens_match(&t, &editor)
    });
    if !granted {
        return Err(refuse(
            app,
            StatusCode::UNAUTHORIZED,
            format!(
                "a valid viewer or editor token for session {session:?} is required (?token=...)\n"
            ),
        ));
    }
    let (restorer, name) = (app.clone(), session.to_owned());
    match tokio::task::spawn_blocking(move || restorer.restore(&name)).await {
        Ok(Restore::Running(s)) => Ok(s),
        Ok(Restore::Owned(who)) => Err(refuse(app, StatusCode::CONFLICT, format!("{who}\n"))),
        _ => Err(not_found()),
    }
}
