//! `twill serve`: the HTTP and WebSocket front of the sessions.
//!
//! Routes: `GET /healthz`, `GET /metrics` (Prometheus text), `GET /v1/sessions`
//! (JSON: names and client counts), `GET /v1/sessions/{session}/ws` (the API;
//! see `proto/twill/v1/twill.proto` for the handshake) and `GET /` (the
//! browser viewer's landing page).

use std::collections::HashMap;
use std::hash::{BuildHasher, Hasher};
use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::sync::{Arc, RwLock};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use axum::Router;
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use futures_util::{SinkExt, StreamExt};
use prost::Message as _;
use serde::Deserialize;
use tokio::sync::oneshot;
use twill_proto::v1 as pb;

use crate::api::{self, ApiError, MAX_NAME_CHARS};
use crate::config::Config;
use crate::priority::{REALTIME_PRIORITY, TickPriority};
use crate::session::{ClientLink, Outgoing, ServerCtx, SessionHandle};

use pb::ErrorCode;

/// The session created at start.
pub const DEMO_SESSION: &str = "demo";
/// Longest a single WebSocket write may take before the client is dropped.
const WRITE_TIMEOUT: Duration = Duration::from_secs(10);

struct App {
    ctx: Arc<ServerCtx>,
    sessions: RwLock<HashMap<String, Arc<SessionHandle>>>,
}

/// Session names are path segments and directory names: 1..=64 of
/// `A-Z a-z 0-9 _ -`.
pub fn valid_session_name(name: &str) -> bool {
    (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

impl App {
    /// A running session, or a saved one restored now (an instance taking
    /// over the sessions of one that left).
    fn session(&self, name: &str) -> Option<Arc<SessionHandle>> {
        if let Some(s) = self
            .sessions
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .get(name)
            .cloned()
        {
            return Some(s);
        }
        let root = self.ctx.config.state_dir.as_ref()?;
        if !valid_session_name(name)
            || !crate::store::Store::exists(root, name)
            || self.ctx.shutting_down.load(Ordering::SeqCst)
        {
            return None;
        }
        let mut sessions = self.sessions.write().unwrap_or_else(|e| e.into_inner());
        if let Some(s) = sessions.get(name) {
            return Some(s.clone());
        }
        match SessionHandle::spawn(name, None, None, self.ctx.clone()) {
            Ok(s) => {
                sessions.insert(name.to_owned(), s.clone());
                Some(s)
            }
            Err(e) => {
                tracing::error!(session = name, error = %e, "restoring a saved session failed");
                None
            }
        }
    }
}

/// A running server.
pub struct Running {
    pub addr: SocketAddr,
    /// The base URL clients use: the configured public URL, or `http://addr`.
    pub base_url: String,
    /// The demo session's (viewer, editor) tokens, if it runs.
    pub demo_tokens: Option<(String, String)>,
    app: Arc<App>,
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
}

impl Running {
    pub fn metrics(&self) -> String {
        self.app.ctx.metrics.render()
    }

    /// Graceful shutdown: stop accepting, let every session finish its tick
    /// and close its clients with a reason, then wait for the connections.
    pub async fn shutdown(mut self) -> Result<()> {
        self.app.ctx.shutting_down.store(true, Ordering::SeqCst);
        let sessions: Vec<_> = self
            .app
            .sessions
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .values()
            .cloned()
            .collect();
        tokio::task::spawn_blocking(move || sessions.iter().for_each(|s| s.join_thread())).await?;
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        match tokio::time::timeout(Duration::from_secs(5), &mut self.task).await {
            Ok(r) => r??,
            Err(_) => tracing::warn!("connections still open 5 s after shutdown; leaving them"),
        }
        Ok(())
    }

    /// Serves until SIGINT or SIGTERM, then shuts down gracefully.
    pub async fn until_signal(self) -> Result<()> {
        wait_for_signal().await;
        tracing::info!("signal received: finishing the tick and closing clients");
        self.shutdown().await
    }
}

async fn wait_for_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}

/// A random token: 128 bits from two of std's randomly seeded hashers (each
/// `RandomState` draws its keys from the OS), so no RNG crate is needed for
/// the only random thing the server makes.
pub fn random_token() -> String {
    let mut out = String::new();
    for _ in 0..2 {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u128(Instant::now().elapsed().as_nanos());
        out.push_str(&format!("{:016x}", h.finish()));
    }
    out
}

/// Binds, starts the demo session (if configured) and serves in the background.
pub async fn start(config: Config) -> Result<Running> {
    let listener = tokio::net::TcpListener::bind(config.addr)
        .await
        .with_context(|| format!("binding {}", config.addr))?;
    let addr = listener.local_addr()?;
    let ctx = ServerCtx::new(config)?;
    match &ctx.backend.fallback {
        Some(why) => tracing::info!(
            backend = ctx.backend.name(),
            "solver backend: {} (auto: {why})",
            ctx.backend.describe()
        ),
        None => tracing::info!(
            backend = ctx.backend.name(),
            "solver backend: {}",
            ctx.backend.describe()
        ),
    }
    let pool = &ctx.tick_pool;
    match (ctx.config.tick_priority, pool.realtime()) {
        (TickPriority::Realtime, true) => tracing::info!(
            threads = pool.threads(),
            "tick threads under SCHED_FIFO, priority {REALTIME_PRIORITY}"
        ),
        (TickPriority::Realtime, false) => tracing::warn!(
            threads = pool.threads(),
            "tick threads at normal priority: SCHED_FIFO not permitted \
             (needs CAP_SYS_NICE or an RLIMIT_RTPRIO; in a container, --ulimit rtprio=10)"
        ),
        (TickPriority::Normal, _) => {
            tracing::info!(threads = pool.threads(), "tick threads at normal priority")
        }
    }
    let app = Arc::new(App {
        ctx: ctx.clone(),
        sessions: RwLock::new(HashMap::new()),
    });
    let mut demo_tokens = None;
    if ctx.config.demo.enabled {
        let setup = crate::demo::demo_commands(ctx.config.demo.size)
            .into_iter()
            .map(|msg| {
                let cmd = api::validate(&msg).map_err(|e| anyhow::anyhow!("demo setup: {e}"))?;
                Ok((msg, cmd))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        // The demo fabric is there from the first tick (a `serve` stream's
        // late viewer sees it from tick 1).
        let session = SessionHandle::spawn_with(
            DEMO_SESSION,
            ctx.config.demo.viewer_token.clone(),
            ctx.config.demo.editor_token.clone(),
            ctx.clone(),
            setup,
        )?;
        demo_tokens = Some((session.viewer_token.clone(), session.editor_token.clone()));
        app.sessions
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(DEMO_SESSION.to_owned(), session);
    }
    let router = Router::new()
        .route("/healthz", get(|| async { "ok\n" }))
        .route("/metrics", get(metrics))
        .route("/v1/sessions", get(sessions).post(create_session))
        .route("/v1/sessions/{session}/ws", get(ws));
    let web_root = &ctx.config.web_root;
    let router = if web_root.join("index.html").is_file() {
        router.fallback_service(tower_http::services::ServeDir::new(web_root))
    } else {
        tracing::warn!(path = %web_root.display(), "browser viewer not built (scripts/run builds it); serving a landing page at /");
        router.route("/", get(index))
    };
    let router = router.with_state(app.clone());
    let (stop, stopped) = oneshot::channel::<()>();
    let task = tokio::spawn(async move {
        axum::serve(listener, router)
            .with_graceful_shutdown(async move {
                let _ = stopped.await;
            })
            .await
    });
    let base_url = ctx
        .config
        .public_url
        .clone()
        .map(|u| u.trim_end_matches('/').to_owned())
        .unwrap_or_else(|| format!("http://{addr}"));
    tracing::info!(instance = %ctx.config.instance_id, %addr, %base_url, "listening");
    Ok(Running {
        addr,
        base_url,
        demo_tokens,
        app,
        stop: Some(stop),
        task,
    })
}

async fn metrics(State(app): State<Arc<App>>) -> impl IntoResponse {
    (
        [(
            header::CONTENT_TYPE,
            "application/openmetrics-text; version=1.0.0; charset=utf-8",
        )],
        app.ctx.metrics.render(),
    )
}

async fn sessions(State(app): State<Arc<App>>) -> impl IntoResponse {
    let list: Vec<serde_json::Value> = app
        .sessions
        .read()
        .unwrap_or_else(|e| e.into_inner())
        .values()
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
async fn create_session(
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
    if bearer != Some(admin) {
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
    if sessions.contains_key(&req.name) {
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

async fn index() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        "<!doctype html><title>twill</title><h1>twill</h1><p>The browser viewer is not built: run <code>scripts/run</code> \
         (or <code>npm ci && npm run build</code> in <code>clients/web</code>). The WebSocket API is at \
         <code>/v1/sessions/{session}/ws?token=TOKEN</code>; see <code>proto/twill/v1/twill.proto</code>. \
         Metrics: <a href=/metrics>/metrics</a>.</p>",
    )
}

#[derive(Deserialize)]
struct WsQuery {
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

async fn ws(
    State(app): State<Arc<App>>,
    Path(session): Path<String>,
    Query(q): Query<WsQuery>,
    headers: HeaderMap,
    upgrade: WebSocketUpgrade,
) -> Response {
    let Some(s) = app.session(&session) else {
        return refuse(
            &app,
            StatusCode::NOT_FOUND,
            format!("no session {session:?}\n"),
        );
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
            tracing::Instrument::instrument(connection(socket, app, s, role, name), span)
        })
}

fn error_bytes(e: &ApiError, seq: u32) -> axum::body::Bytes {
    pb::ServerMessage {
        body: Some(pb::server_message::Body::Error(e.to_proto(seq))),
    }
    .encode_to_vec()
    .into()
}

/// A token bucket: `rate` per second, up to `burst` at once.
struct Bucket {
    tokens: f64,
    rate: f64,
    burst: f64,
    last: Instant,
}

impl Bucket {
    fn take(&mut self) -> bool {
        let now = Instant::now();
        self.tokens = (self.tokens + (now - self.last).as_secs_f64() * self.rate).min(self.burst);
        self.last = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

async fn connection(
    socket: WebSocket,
    app: Arc<App>,
    session: Arc<SessionHandle>,
    role: pb::Role,
    name: String,
) {
    let (mut sink, mut stream) = socket.split();
    let link = match session.join(name, role) {
        Ok(l) => l,
        Err(e) => {
            let _ = sink.send(Message::Binary(error_bytes(&e, 0))).await;
            let _ = sink
                .send(Message::Close(Some(CloseFrame {
                    code: 1013,
                    reason: e.message.into(),
                })))
                .await;
            return;
        }
    };
    let ClientLink {
        id,
        control_tx,
        control,
        frames,
    } = link;
    let ctx = app.ctx.clone();
    let writer = tokio::spawn(write_loop(sink, control, frames, ctx.clone()));
    let limits = &ctx.config.limits;
    let mut bucket = Bucket {
        tokens: limits.command_burst as f64,
        rate: limits.commands_per_second as f64,
        burst: limits.command_burst as f64,
        last: Instant::now(),
    };
    let mut refusals = 0u32;
    let mut linger = false;
    let refuse = |e: ApiError, seq: u32, refusals: &mut u32| -> bool {
        ctx.metrics.commands_rejected.inc();
        *refusals += 1;
        control_tx
            .try_send(Outgoing::Message(error_bytes(&e, seq)))
            .is_ok()
    };
    while let Some(msg) = stream.next().await {
        let bytes = match msg {
            Ok(Message::Binary(b)) => b,
            Ok(Message::Text(_)) => {
                if !refuse(
                    ApiError::new(
                        ErrorCode::Malformed,
                        "",
                        "text frames are not part of the API: send binary twill.v1.ClientMessage frames",
                    ),
                    0,
                    &mut refusals,
                ) {
                    break;
                }
                continue;
            }
            Ok(Message::Close(_)) => break,
            Ok(_) => continue,
            Err(e) => {
                // Past the transport's hard size cap, or a broken frame.
                let reason = format!("unreadable WebSocket message: {e}");
                let _ = control_tx.try_send(Outgoing::Message(error_bytes(
                    &ApiError::new(ErrorCode::TooLarge, "", reason.clone()),
                    0,
                )));
                let _ = control_tx.try_send(Outgoing::Close(1009, truncate(&reason, 120)));
                linger = true;
                break;
            }
        };
        if refusals >= limits.max_refusals_in_a_row {
            let reason = format!("{refusals} refused messages in a row");
            let closing = pb::ServerMessage {
                body: Some(pb::server_message::Body::Closing(pb::Closing {
                    reason: reason.clone(),
                })),
            }
            .encode_to_vec();
            let _ = control_tx.try_send(Outgoing::Message(closing.into()));
            let _ = control_tx.try_send(Outgoing::Close(1008, reason));
            break;
        }
        if bytes.len() > limits.max_message_bytes as usize {
            let e = ApiError::new(
                ErrorCode::TooLarge,
                "",
                format!(
                    "message of {} bytes is over the limit of {}",
                    bytes.len(),
                    limits.max_message_bytes
                ),
            );
            if !refuse(e, 0, &mut refusals) {
                break;
            }
            continue;
        }
        if !bucket.take() {
            let seq = api::decode(&bytes).map(|m| m.seq).unwrap_or(0);
            let e = ApiError::new(
                ErrorCode::RateLimited,
                "",
                format!(
                    "over {} commands per second (burst {}); command dropped",
                    limits.commands_per_second, limits.command_burst
                ),
            );
            if !refuse(e, seq, &mut refusals) {
                break;
            }
            continue;
        }
        let msg = match api::decode(&bytes) {
            Ok(m) => m,
            Err(e) => {
                if !refuse(e, 0, &mut refusals) {
                    break;
                }
                continue;
            }
        };
        let seq = msg.seq;
        match api::validate(&msg) {
            Ok(cmd) if role != pb::Role::Editor && !cmd.viewer_may() => {
                let e = ApiError::new(
                    ErrorCode::PermissionDenied,
                    "",
                    "this client joined with the viewer token: it may only subscribe and set its camera",
                );
                if !refuse(e, seq, &mut refusals) {
                    break;
                }
            }
            Ok(cmd) => {
                refusals = 0;
                session.command(id, msg, cmd);
            }
            Err(e) => {
                if !refuse(e, seq, &mut refusals) {
                    break;
                }
            }
        }
    }
    session.leave(id);
    drop(control_tx);
    // The writer ends once the session drops its sender (on leave) or after
    // writing a close.
    let _ = tokio::time::timeout(WRITE_TIMEOUT, writer).await;
    if linger {
        // The unread rest of an oversized message sits in the socket: closing
        // now would reset the connection before the client reads our close
        // frame. Give it a moment.
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    drop(stream);
}

fn truncate(s: &str, max: usize) -> String {
    s.chars().take(max).collect()
}

async fn write_loop(
    mut sink: futures_util::stream::SplitSink<WebSocket, Message>,
    mut control: tokio::sync::mpsc::Receiver<Outgoing>,
    frames: Arc<crate::session::FrameQueue>,
    ctx: Arc<ServerCtx>,
) {
    let m = &ctx.metrics;
    loop {
        tokio::select! {
            biased;
            out = control.recv() => match out {
                Some(Outgoing::Message(b)) => {
                    let n = b.len();
                    if !matches!(tokio::time::timeout(WRITE_TIMEOUT, sink.send(Message::Binary(b))).await, Ok(Ok(()))) {
                        return;
                    }
                    m.bytes_out.inc_by(n as u64);
                }
                Some(Outgoing::Close(code, reason)) => {
                    let _ = tokio::time::timeout(WRITE_TIMEOUT, sink.send(Message::Close(Some(CloseFrame { code, reason: reason.into() })))).await;
                    return;
                }
                None => {
                    let _ = sink.close().await;
                    return;
                }
            },
            _ = frames.notify.notified() => {
                while let Some(b) = frames.pop() {
                    let n = b.len();
                    if !matches!(tokio::time::timeout(WRITE_TIMEOUT, sink.send(Message::Binary(b))).await, Ok(Ok(()))) {
                        return;
                    }
                    m.frames_sent.inc();
                    m.bytes_out.inc_by(n as u64);
                }
            }
        }
    }
}
