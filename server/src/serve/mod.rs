//! `twill serve`: the HTTP and WebSocket front of the sessions.
//!
//! Routes: `GET /healthz`, `GET /metrics` (Prometheus text), `GET /v1/sessions`
//! (JSON: names and client counts), `GET /v1/sessions/{session}/ws` (the API;
//! see `proto/twill/v1/twill.proto` for the handshake), `PUT` and `GET
//! /v1/sessions/{session}/bodies/{name}` (a body file up, its mesh down as
//! GLB) and `GET /` (the browser viewer's landing page).
//!
//! - `routes.rs`: the plain HTTP routes (health, metrics, session list and
//!   creation, the landing page);
//! - `bodies.rs`: body uploads and downloads;
//! - `ws.rs`: the WebSocket handshake (session, origin, token → role, room);
//! - `listen.rs`: the accept loop (connection cap, header timeout, the
//!   peer's address);
//! - `rate.rs`: command rate limits per session, role and address;
//! - `connection.rs`: one client's connection, its reader (size, rate
//!   limit, decode, validate, role) and writer (control first, then frames).

mod bodies;
mod connection;
mod listen;
mod rate;
mod routes;
mod ws;

use routes::{create_session, index, metrics, sessions};
use ws::ws;

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::sync::{Arc, RwLock};
use std::time::Duration;

use anyhow::{Context, Result};
use axum::Router;
use axum::routing::get;
use tokio::sync::oneshot;

use crate::api::{self};
use crate::config::Config;
use crate::demo::DEMO_SESSION;
use crate::priority::{REALTIME_PRIORITY, TickPriority};
use crate::session::{ServerCtx, SessionHandle};

/// Longest a single WebSocket write may take before the client is dropped.
const WRITE_TIMEOUT: Duration = Duration::from_secs(10);

struct App {
    ctx: Arc<ServerCtx>,
    sessions: RwLock<HashMap<String, Arc<SessionHandle>>>,
    rates: rate::RateLimits,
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
    /// The session `name` if it runs here. One that stopped after a
    /// failure is let go here (a saved one is restored by the caller).
    fn running(&self, name: &str) -> Option<Arc<SessionHandle>> {
        let s = self
            .sessions
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .get(name)
            .cloned()?;
        if s.is_alive() {
            return Some(s);
        }
        let mut sessions = self.sessions.write().unwrap_or_else(|e| e.into_inner());
        if sessions.get(name).is_some_and(|s| !s.is_alive()) {
            sessions.remove(name);
            tracing::info!(session = name, "a failed session let go");
        }
        None
    }

    /// A saved session restored now (an instance taking over the sessions
    /// of one that left), for a client whose token it grants. It blocks
    /// (reading, replaying): callers run it off the async runtime.
    fn restore(&self, name: &str) -> Restore {
        let Some(root) = self.ctx.config.state_dir.as_ref() else {
            return Restore::None;
        };
        if !valid_session_name(name)
            || !crate::store::Store::exists(root, name)
            || self.ctx.shutting_down.load(Ordering::SeqCst)
        {
            return Restore::None;
        }
        let mut sessions = self.sessions.write().unwrap_or_else(|e| e.into_inner());
        if let Some(s) = sessions.get(name) {
            return Restore::Running(s.clone());
        }
        match SessionHandle::spawn(name, None, None, self.ctx.clone()) {
            Ok(s) => {
                sessions.insert(name.to_owned(), s.clone());
                Restore::Running(s)
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Restore::Owned(e.to_string()),
            Err(e) => {
                tracing::error!(session = name, error = %e, "restoring a saved session failed");
                Restore::None
            }
        }
    }
}

/// What [`App::restore`] found.
enum Restore {
    Running(Arc<SessionHandle>),
    /// Another instance owns it (who, in words).
    Owned(String),
    None,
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

/// Starts the demo session, if configured (the curtain, or a scenario);
/// its (viewer, editor) tokens.
fn start_demo(app: &Arc<App>, ctx: &Arc<ServerCtx>) -> Result<Option<(String, String)>> {
    let mut demo_tokens = None;
    if ctx.config.demo.enabled {
        let (setup, later) = match &ctx.config.demo.scenario {
            Some(path) => crate::demo::scenario_setup(path)
                .with_context(|| format!("demo scenario {}", path.display()))?,
            None => {
                let setup = crate::demo::demo_commands(ctx.config.demo.size)
                    .into_iter()
                    .map(|msg| {
                        let cmd =
                            api::validate(&msg).map_err(|e| anyhow::anyhow!("demo setup: {e}"))?;
                        Ok((msg, cmd))
                    })
                    .collect::<anyhow::Result<Vec<_>>>()?;
                (setup, Vec::new())
            }
        };
        // The demo fabric is there from the first tick (a `serve` stream's
        // late viewer sees it from tick 1).
        match SessionHandle::spawn_with(
            DEMO_SESSION,
            ctx.config.demo.viewer_token.clone(),
            ctx.config.demo.editor_token.clone(),
            ctx.clone(),
            setup,
        ) {
            Ok(session) => {
                demo_tokens = Some((session.viewer_token.clone(), session.editor_token.clone()));
                if !session.restored {
                    tokio::spawn(send_later(session.clone(), later));
                }
                app.sessions
                    .write()
                    .unwrap_or_else(|e| e.into_inner())
                    .insert(DEMO_SESSION.to_owned(), session);
            }
            // Instances sharing a state directory: one of them runs it.
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                tracing::warn!("no demo session here: {e}");
            }
            Err(e) => return Err(e.into()),
        }
    }
    Ok(demo_tokens)
}

/// A demo scenario's later commands, each at its time (wall clock from
/// now, the session running at its rate) from the server itself.
async fn send_later(session: Arc<SessionHandle>, later: Vec<(f64, crate::demo::Setup)>) {
    let start = tokio::time::Instant::now();
    for (at_s, commands) in later {
        tokio::time::sleep_until(start + Duration::from_secs_f64(at_s)).await;
        for (msg, cmd) in commands {
            if let Err(e) = session.command(crate::session::SERVER_CLIENT, msg, cmd, 0) {
                tracing::warn!(session = %session.name, error = %e, "a demo scenario command was not sent");
            }
        }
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
        rates: rate::RateLimits::default(),
    });
    let demo_tokens = start_demo(&app, &ctx)?;
    let router = Router::new()
        .route("/healthz", get(|| async { "ok\n" }))
        .route("/metrics", get(metrics))
        .route("/v1/sessions", get(sessions).post(create_session))
        .route("/v1/sessions/{session}/ws", get(ws))
        .route(
            "/v1/sessions/{session}/bodies/{name}",
            get(bodies::get_body)
                .put(bodies::put_body)
                // The handler reads the body up to `limits.max_body_bytes`.
                .layer(axum::extract::DefaultBodyLimit::disable()),
        )
        .route(
            "/v1/sessions/{session}/colliders/{id}/pose",
            get(bodies::get_pose),
        );
    let web_root = &ctx.config.web_root;
    let router = if web_root.join("index.html").is_file() {
        router.fallback_service(tower_http::services::ServeDir::new(web_root))
    } else {
        tracing::warn!(path = %web_root.display(), "browser viewer not built (scripts/run builds it); serving a landing page at /");
        router.route("/", get(index))
    };
    let router = router.with_state(app.clone());
    let (stop, stopped) = oneshot::channel::<()>();
    let task = tokio::spawn(listen::serve(listener, router, ctx.clone(), stopped));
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
