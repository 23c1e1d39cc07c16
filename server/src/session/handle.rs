//! [`SessionHandle`]: the async side's handle on a session thread (spawn,
//! the tokens' roles, joins and leaves, commands in).

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize, Ordering};
use std::sync::mpsc::{Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use twill_proto::v1 as pb;

use crate::api::{ApiError, ApiResult, Command};
use crate::store::Store;

use pb::ErrorCode;

use super::*;
use crate::auth::{random_token, tokens_match};

/// The async side's handle on a session.
pub struct SessionHandle {
    pub name: String,
    pub viewer_token: String,
    pub editor_token: String,
    /// It was restored from saved state (rather than started empty).
    pub restored: bool,
    tx: Mutex<Sender<Inbound>>,
    /// Bytes of commands on their way to the thread (the session's count).
    inbox: Arc<AtomicUsize>,
    /// False once the thread stopped after a failure.
    alive: Arc<AtomicBool>,
    clients: Arc<AtomicU32>,
    next_client: AtomicU32,
    thread: Mutex<Option<JoinHandle<()>>>,
    bodies: SharedBodies,
    poses: SharedPoses,
    ctx: Arc<ServerCtx>,
}

impl SessionHandle {
    /// Starts a session's thread. With a state directory configured, a saved
    /// session of this name is restored (its tokens too, unless given here)
    /// and the session is saved from then on.
    pub fn spawn(
        name: &str,
        viewer_token: Option<String>,
        editor_token: Option<String>,
        ctx: Arc<ServerCtx>,
    ) -> std::io::Result<Arc<SessionHandle>> {
        Self::spawn_with(name, viewer_token, editor_token, ctx, Vec::new())
    }

    /// [`SessionHandle::spawn`], running `setup` (validated commands, as
    /// from the server itself) before the first tick unless the session was
    /// restored. Sent after the thread starts, they could arrive a tick or
    /// more late, and the first ticks would go out without them.
    pub fn spawn_with(
        name: &str,
        viewer_token: Option<String>,
        editor_token: Option<String>,
        ctx: Arc<ServerCtx>,
        setup: Vec<(pb::ClientMessage, Command)>,
    ) -> std::io::Result<Arc<SessionHandle>> {
        let (mut tx, mut rx) = channel();
        let clients = Arc::new(AtomicU32::new(0));
        let mut session = Session::new(name, rx, ctx.clone());
        let mut restored = false;
        let (mut viewer, mut editor) = (viewer_token, editor_token);
        if let Some(root) = &ctx.config.state_dir {
            let mut store = Store::open(root, name, &ctx.config.instance_id)?;
            let loaded = store.load()?;
            set_aside_logged(name, &ctx, loaded.quarantined);
            if loaded.cut_bytes > 0 {
                tracing::warn!(
                    session = name,
                    bytes = loaded.cut_bytes,
                    "journal: a torn last record was cut"
                );
            }
            if let Some((snap, records)) = loaded.saved {
                let tokens = (snap.viewer_token.clone(), snap.editor_token.clone());
                let n = records.len();
                match session.restore(snap, records) {
                    Ok(()) => {
                        viewer = viewer.or(Some(tokens.0));
                        editor = editor.or(Some(tokens.1));
                        restored = true;
                        tracing::info!(
                            session = name,
                            tick = session.tick,
                            replayed = n,
                            "session restored"
                        );
                    }
                    Err(why) => {
                        // It reads but does not rebuild (a fabric its backend
                        // refuses): set aside, and the session starts anew.
                        tracing::error!(session = name, %why, "saved session does not restore");
                        set_aside_logged(name, &ctx, store.set_aside(&why)?);
                        (tx, rx) = channel();
                        session = Session::new(name, rx, ctx.clone());
                    }
                }
            }
            session.store = Some(store);
            if restored && loaded.legacy_journal {
                // Never append to an earlier build's journal.
                session.save();
            }
        }
        let viewer = match viewer {
            Some(v) => v,
            None => random_token()?,
        };
        let editor = match editor {
            Some(e) => e,
            None => random_token()?,
        };
        session.tokens = (viewer.clone(), editor.clone());
        if !restored {
            // The journal starts from this empty session.
            session.save();
            for (msg, cmd) in setup {
                session.handle(Inbound::Command {
                    bytes: 0,
                    client: SERVER_CLIENT,
                    msg: Box::new(msg),
                    cmd,
                    reply: None,
                });
            }
        }
        session.start_configured_rerun();
        let inbox = session.inbox.clone();
        let alive = session.alive.clone();
        let bodies = session.bodies_out.clone();
        let poses = session.poses_out.clone();
        let thread = std::thread::Builder::new()
            .name(format!("session-{name}"))
            .spawn(move || session.run())?;
        ctx.metrics.sessions.inc();
        Ok(Arc::new(SessionHandle {
            name: name.to_owned(),
            viewer_token: viewer,
            editor_token: editor,
            restored,
            tx: Mutex::new(tx),
            inbox,
            alive,
            clients,
            next_client: AtomicU32::new(1),
            thread: Mutex::new(Some(thread)),
            bodies,
            poses,
            ctx,
        }))
    }

    /// Body `name` as the session holds it now.
    pub fn body(&self, name: &str) -> Option<Arc<twill_sim::Body>> {
        let bodies = self.bodies.lock().unwrap_or_else(|e| e.into_inner());
        bodies.get(name).cloned()
    }

    /// Collider `id`'s pose tag and posed vertices, if it is posed now.
    pub fn pose(&self, id: u32) -> Option<(u32, Arc<[glam::Vec3]>)> {
        let poses = self.poses.lock().unwrap_or_else(|e| e.into_inner());
        poses.get(&id).cloned()
    }

    /// The role a token grants in this session.
    pub fn role_of(&self, token: &str) -> Option<pb::Role> {
        if tokens_match(token, &self.editor_token) {
            Some(pb::Role::Editor)
        } else if tokens_match(token, &self.viewer_token) {
            Some(pb::Role::Viewer)
        } else {
            None
        }
    }

    pub(super) fn send(&self, msg: Inbound) {
        // The session thread only ends at shutdown; a message sent after it
        // is moot.
        let _ = self.tx.lock().unwrap_or_else(|e| e.into_inner()).send(msg);
    }

    /// Whether the session thread runs (it stops after a failure).
    pub fn is_alive(&self) -> bool {
        self.alive.load(Ordering::SeqCst)
    }

    /// Whether a client would be refused for lack of room now.
    pub fn is_full(&self) -> bool {
        self.clients.load(Ordering::SeqCst) >= self.ctx.config.limits.max_clients_per_session
    }

    /// Admits a client, or refuses it when the session is full.
    pub fn join(&self, name: String, role: pb::Role) -> ApiResult<ClientLink> {
        let limits = &self.ctx.config.limits;
        let max = limits.max_clients_per_session;
        if self.clients.fetch_add(1, Ordering::SeqCst) >= max {
            self.clients.fetch_sub(1, Ordering::SeqCst);
            return Err(ApiError::new(
                ErrorCode::LimitExceeded,
                "",
                format!("session {} is full ({max} clients)", self.name),
            ));
        }
        let id = self.next_client.fetch_add(1, Ordering::SeqCst);
        let (control_tx, control) = control_queue(limits.control_queue, limits.control_queue_bytes);
        let frames = Arc::new(FrameQueue::new(limits.frame_queue));
        self.ctx.metrics.clients.inc();
        self.send(Inbound::Join {
            id,
            name,
            role,
            control: control_tx.clone(),
            frames: frames.clone(),
        });
        // The session may have stopped meanwhile: a join sent after it
        // drained its channel would wait for a Welcome forever.
        if !self.is_alive() {
            self.clients.fetch_sub(1, Ordering::SeqCst);
            self.ctx.metrics.clients.dec();
            return Err(ApiError::new(
                ErrorCode::FailedPrecondition,
                "",
                format!("session {} stopped just now; reconnect", self.name),
            ));
        }
        Ok(ClientLink {
            id,
            control_tx,
            control,
            frames,
        })
    }

    pub fn leave(&self, id: ClientId) {
        self.clients.fetch_sub(1, Ordering::SeqCst);
        self.ctx.metrics.clients.dec();
        self.send(Inbound::Leave { id });
    }

    /// Sends a command of `bytes` on the wire to the session thread, or
    /// refuses it while the session's inbox holds `limits.inbox_bytes`.
    pub fn command(
        &self,
        client: ClientId,
        msg: pb::ClientMessage,
        cmd: Command,
        bytes: usize,
    ) -> ApiResult<()> {
        self.command_to(client, msg, cmd, bytes, None)
    }

    /// [`SessionHandle::command`] from no joined client (an HTTP request):
    /// its Ack or Error comes back on the receiver.
    pub fn command_replying(
        &self,
        msg: pb::ClientMessage,
        cmd: Command,
        bytes: usize,
    ) -> ApiResult<tokio::sync::oneshot::Receiver<pb::server_message::Body>> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        let client = self.next_client.fetch_add(1, Ordering::SeqCst);
        self.command_to(client, msg, cmd, bytes, Some(tx))?;
        Ok(rx)
    }

    fn command_to(
        &self,
        client: ClientId,
        msg: pb::ClientMessage,
        cmd: Command,
        bytes: usize,
        reply: Option<Reply>,
    ) -> ApiResult<()> {
        let max = self.ctx.config.limits.inbox_bytes;
        if self.inbox.fetch_add(bytes, Ordering::SeqCst) + bytes > max {
            self.inbox.fetch_sub(bytes, Ordering::SeqCst);
            return Err(ApiError::new(
                ErrorCode::RateLimited,
                "",
                format!(
                    "session {} is busy: {max} bytes of commands wait for its tick (limits.inbox_bytes); command dropped",
                    self.name
                ),
            ));
        }
        self.send(Inbound::Command {
            client,
            msg: Box::new(msg),
            cmd,
            bytes,
            reply,
        });
        Ok(())
    }

    /// Waits for the session thread to finish its tick and close its clients
    /// (after [`ServerCtx::shutting_down`] is set).
    pub fn join_thread(&self) {
        if let Some(t) = self.thread.lock().unwrap_or_else(|e| e.into_inner()).take() {
            let _ = t.join();
        }
    }
}

/// Logs (and counts) saved files set aside because they did not read.
fn set_aside_logged(session: &str, ctx: &ServerCtx, files: Vec<(std::path::PathBuf, String)>) {
    for (file, why) in files {
        tracing::error!(session, file = %file.display(), %why, "saved state set aside");
        ctx.metrics.state_quarantined.inc();
    }
}
