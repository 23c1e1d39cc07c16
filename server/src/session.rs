//! A session: fabrics, the scene they share, and the clients watching them,
//! ticked at a fixed rate on the session's own thread (DESIGN.md §4).
//!
//! The tick, in order: drain what connections sent → apply it (validated,
//! stamped with the tick it takes effect on) → step every fabric → publish
//! one immutable frame per fabric, shared by all subscribers → hand each
//! subscriber its frames. Connection tasks never touch simulation state: they
//! put [`Inbound`] messages into the session's channel and take bytes out of
//! their client's two queues. The control queue (acks, errors, events, link
//! edits) is ordered and never drops; the frame queue is short and drops its
//! oldest frame when full, so a slow client only ever loses frames.

use std::collections::{BTreeMap, BTreeSet, HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use axum::body::Bytes;
use glam::Vec3;
use prost::Message;
use tokio::sync::{Notify, mpsc};
use twill_proto::codec::{self, Grid};
use twill_proto::v1 as pb;
use twill_sim::tessellate::Tessellation;
use twill_sim::{Draft, Edge, LinkDir, LinkId, Model, Pin, PinWhich, Scene, SimParams, Solver};

use crate::api::{self, ApiError, ApiResult, Command, LinkIndices, WeaveEdit};
use crate::backend::Backend;
use crate::config::Config;
use crate::metrics::Metrics;
use crate::priority::TickPool;
use crate::store::{FabricSnapshot, Record, SNAPSHOT_VERSION, SessionSnapshot, Store};

use pb::ErrorCode;

pub type ClientId = u32;

/// What the server as a whole shares with its sessions.
pub struct ServerCtx {
    pub config: Config,
    pub metrics: Metrics,
    /// Particles over every session, against `limits.max_particles_per_server`.
    pub particles: AtomicU64,
    pub shutting_down: AtomicBool,
    /// Sessions streamed by `rerun.stream` so far (each `serve` stream takes
    /// the next port, each `save` the next file).
    pub rerun_streams: AtomicU32,
    /// The solver backend every fabric of the process runs on.
    pub backend: Backend,
    /// The threads every session's solver runs its parallel passes on.
    pub tick_pool: TickPool,
}

impl ServerCtx {
    /// With the backend `config.backend` asks for (an error: `gpu` without
    /// an adapter).
    pub fn new(config: Config) -> anyhow::Result<Arc<ServerCtx>> {
        let backend = Backend::select(config.backend)?;
        ServerCtx::with_backend(config, backend)
    }

    pub fn with_backend(config: Config, backend: Backend) -> anyhow::Result<Arc<ServerCtx>> {
        let tick_pool = TickPool::new(config.tick_priority)?;
        let mut metrics = Metrics::new(&config.instance_id);
        metrics.register_backend(
            backend.name(),
            &backend.adapter().unwrap_or_else(|| "cpu".into()),
        );
        metrics.tick_realtime.set(tick_pool.realtime() as i64);
        Ok(Arc::new(ServerCtx {
            metrics,
            config,
            particles: AtomicU64::new(0),
            shutting_down: AtomicBool::new(false),
            rerun_streams: AtomicU32::new(0),
            backend,
            tick_pool,
        }))
    }
}

/// Something for a connection to write.
#[derive(Debug)]
pub enum Outgoing {
    Message(Bytes),
    /// Close the WebSocket with this code and reason (after a `Closing` message).
    Close(u16, String),
}

struct QueuedFrame {
    fabric: u32,
    /// `Some(id)` for a keyframe.
    key: Option<u64>,
    /// `Some(id)` for a geometry frame carrying topology `id`.
    topology: Option<u64>,
    bytes: Bytes,
}

/// A client's frame queue: bounded, dropping the oldest frame when full.
pub struct FrameQueue {
    inner: Mutex<VecDeque<QueuedFrame>>,
    cap: usize,
    pub notify: Notify,
}

impl FrameQueue {
    fn new(cap: usize) -> FrameQueue {
        FrameQueue {
            inner: Mutex::new(VecDeque::with_capacity(cap)),
            cap: cap.max(1),
            notify: Notify::new(),
        }
    }

    /// Queues a frame; returns the frame it pushed out, if the queue was full.
    fn push(&self, frame: QueuedFrame) -> Option<QueuedFrame> {
        let mut q = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        let dropped = if q.len() >= self.cap {
            q.pop_front()
        } else {
            None
        };
        q.push_back(frame);
        drop(q);
        self.notify.notify_one();
        dropped
    }

    /// The oldest queued frame.
    pub fn pop(&self) -> Option<Bytes> {
        self.inner
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .pop_front()
            .map(|f| f.bytes)
    }
}

/// The connection's ends of a client's queues.
pub struct ClientLink {
    pub id: ClientId,
    /// For the connection's own answers (refusals of what never reached the
    /// session), ordered with the session's.
    pub control_tx: mpsc::Sender<Outgoing>,
    pub control: mpsc::Receiver<Outgoing>,
    pub frames: Arc<FrameQueue>,
}

/// What connections send a session.
pub enum Inbound {
    Join {
        id: ClientId,
        name: String,
        role: pb::Role,
        control: mpsc::Sender<Outgoing>,
        frames: Arc<FrameQueue>,
    },
    Leave {
        id: ClientId,
    },
    Command {
        client: ClientId,
        msg: Box<pb::ClientMessage>,
        cmd: Command,
    },
}

/// The async side's handle on a session.
pub struct SessionHandle {
    pub name: String,
    pub viewer_token: String,
    pub editor_token: String,
    /// It was restored from saved state (rather than started empty).
    pub restored: bool,
    tx: Mutex<Sender<Inbound>>,
    clients: Arc<AtomicU32>,
    next_client: AtomicU32,
    thread: Mutex<Option<JoinHandle<()>>>,
    ctx: Arc<ServerCtx>,
}

/// The id of the server itself as a command's author (setup commands).
pub const SERVER_CLIENT: ClientId = 0;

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
        let (tx, rx) = channel();
        let clients = Arc::new(AtomicU32::new(0));
        let mut session = Session::new(name, rx, ctx.clone());
        let mut restored = false;
        let (mut viewer, mut editor) = (viewer_token, editor_token);
        if let Some(root) = &ctx.config.state_dir {
            let store = Store::open(root, name)?;
            if let Some((snap, records)) = store.load()? {
                viewer = viewer.or_else(|| Some(snap.viewer_token.clone()));
                editor = editor.or_else(|| Some(snap.editor_token.clone()));
                let n = records.len();
                session
                    .restore(snap, records)
                    .map_err(std::io::Error::other)?;
                tracing::info!(
                    session = name,
                    tick = session.tick,
                    replayed = n,
                    "session restored"
                );
                restored = true;
            }
            session.store = Some(store);
        }
        let viewer = viewer.unwrap_or_else(crate::serve::random_token);
        let editor = editor.unwrap_or_else(crate::serve::random_token);
        session.tokens = (viewer.clone(), editor.clone());
        if !restored {
            // The journal starts from this empty session.
            session.save();
            for (msg, cmd) in setup {
                session.handle(Inbound::Command {
                    client: SERVER_CLIENT,
                    msg: Box::new(msg),
                    cmd,
                });
            }
        }
        session.start_configured_rerun();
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
            clients,
            next_client: AtomicU32::new(1),
            thread: Mutex::new(Some(thread)),
            ctx,
        }))
    }

    /// The role a token grants in this session.
    pub fn role_of(&self, token: &str) -> Option<pb::Role> {
        // Compare without an early exit, so timing tells nothing about a token.
        let eq = |a: &str, b: &str| {
            a.len() == b.len()
                && a.bytes()
                    .zip(b.bytes())
                    .fold(0u8, |acc, (x, y)| acc | (x ^ y))
                    == 0
        };
        if eq(token, &self.editor_token) {
            Some(pb::Role::Editor)
        } else if eq(token, &self.viewer_token) {
            Some(pb::Role::Viewer)
        } else {
            None
        }
    }

    fn send(&self, msg: Inbound) {
        // The session thread only ends at shutdown; a message sent after it
        // is moot.
        let _ = self.tx.lock().unwrap_or_else(|e| e.into_inner()).send(msg);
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
        let (control_tx, control) = mpsc::channel(limits.control_queue);
        let frames = Arc::new(FrameQueue::new(limits.frame_queue));
        self.ctx.metrics.clients.inc();
        self.send(Inbound::Join {
            id,
            name,
            role,
            control: control_tx.clone(),
            frames: frames.clone(),
        });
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

    pub fn command(&self, client: ClientId, msg: pb::ClientMessage, cmd: Command) {
        self.send(Inbound::Command {
            client,
            msg: Box::new(msg),
            cmd,
        });
    }

    /// Waits for the session thread to finish its tick and close its clients
    /// (after [`ServerCtx::shutting_down`] is set).
    pub fn join_thread(&self) {
        if let Some(t) = self.thread.lock().unwrap_or_else(|e| e.into_inner()).take() {
            let _ = t.join();
        }
    }
}

/// The particles of `spec` under `model`.
fn particle_count(spec: &twill_sim::FabricSpec, model: Model) -> u64 {
    (spec.pair_count() * model.species()) as u64
}

struct Key {
    id: u64,
    /// The `Session::rounds` it was made at.
    made_round: u64,
    grid: Grid,
    q: Vec<u16>,
    bytes: Bytes,
    /// Its coded data, bytes.
    data_len: usize,
    /// A delta against it coded larger than it: the next frame is a new
    /// keyframe.
    outgrown: bool,
}

struct Fabric {
    id: u32,
    name: String,
    preset: String,
    solver: Box<dyn Solver>,
    pin_edge: Option<Edge>,
    particles: u64,
    key: Option<Key>,
    next_key: u64,
    stats: pb::TickStats,
    /// Bumped whenever links or the draft change: geometry topology follows it.
    topology: u64,
}

struct Subscription {
    /// `None`: every fabric.
    only: Option<BTreeSet<u32>>,
    except: BTreeSet<u32>,
    every: u32,
    countdown: u32,
    /// Which Subscribe this is (a new one resends geometry topology).
    epoch: u64,
    /// `Some`: tessellated geometry instead of particle frames.
    geometry: Option<api::GeometrySub>,
}

impl Subscription {
    fn wants(&self, fabric: u32) -> bool {
        !self.except.contains(&fabric) && self.only.as_ref().is_none_or(|o| o.contains(&fabric))
    }
}

struct Client {
    name: String,
    role: pb::Role,
    control: mpsc::Sender<Outgoing>,
    frames: Arc<FrameQueue>,
    sub: Option<Subscription>,
    /// The keyframe id each fabric's deltas can be sent against.
    base: HashMap<u32, u64>,
    camera: Option<(Vec3, Vec3, f32)>,
    /// Its control queue overflowed or closed: removed at the end of the tick.
    dead: bool,
}

impl Client {
    fn info(&self, id: ClientId) -> pb::ClientInfo {
        pb::ClientInfo {
            client_id: id,
            name: self.name.clone(),
            role: self.role as i32,
        }
    }
}

struct Session {
    name: String,
    geometry_tx: std::sync::mpsc::SyncSender<GeometryJob>,
    next_epoch: u64,
    tokens: (String, String),
    store: Option<Store>,
    last_save: Instant,
    rx: Receiver<Inbound>,
    ctx: Arc<ServerCtx>,
    tick: u64,
    /// Calls of `publish`, one a pass of the loop, paused or not: the clock
    /// of the keyframe interval, so that a paused fabric is keyframed anew
    /// too (its deltas against an older keyframe would stay as large as
    /// they were when it stopped).
    rounds: u64,
    params: SimParams,
    paused: bool,
    steps_pending: u32,
    scene: Scene,
    collider_ids: Vec<u32>,
    next_collider: u32,
    fabrics: BTreeMap<u32, Fabric>,
    next_fabric: u32,
    clients: BTreeMap<ClientId, Client>,
    particles: u64,
    /// Simulated seconds (ticks at the rates they ran at).
    time_s: f64,
    /// Wall time of the last tick's stepping, ms.
    step_ms: f32,
    rerun: Option<twill_rerun::Stream>,
}

fn v3(v: Vec3) -> Option<pb::Vec3> {
    Some(pb::Vec3 {
        x: v.x,
        y: v.y,
        z: v.z,
    })
}

fn encode(body: pb::server_message::Body) -> Bytes {
    Bytes::from(pb::ServerMessage { body: Some(body) }.encode_to_vec())
}

/// Link ids as the wire numbers them (see the proto header).
fn link_indices(links: &[LinkId], m: usize) -> pb::Links {
    let mut out = pb::Links::default();
    for l in links {
        match l.dir {
            LinkDir::Weft => out.weft.push(l.t * (m as u32 - 1) + l.s),
            LinkDir::Warp => out.warp.push(l.t * m as u32 + l.s),
        }
    }
    out
}

/// Wire link indices as links of an `m`×`n` fabric.
fn links_from_indices(
    links: &LinkIndices,
    m: usize,
    n: usize,
    field: &str,
) -> ApiResult<Vec<LinkId>> {
    let (m32, n32) = (m as u32, n as u32);
    let mut out = Vec::with_capacity(links.weft.len() + links.warp.len());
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
    Ok(out)
}

fn pin_which(w: PinWhich) -> pb::PinWhich {
    match w {
        PinWhich::Pair => pb::PinWhich::Pair,
        PinWhich::Weft => pb::PinWhich::Weft,
        PinWhich::Warp => pb::PinWhich::Warp,
    }
}

impl Fabric {
    fn m(&self) -> usize {
        self.solver.spec().warp_count
    }

    fn pins(&self) -> Vec<pb::PinState> {
        self.solver
            .pins()
            .into_iter()
            .map(|(id, p)| pb::PinState {
                pin_id: id,
                s: p.s as u32,
                t: p.t as u32,
                which: pin_which(p.which) as i32,
                target: p.target.and_then(v3),
            })
            .collect()
    }

    fn info(&self) -> pb::FabricInfo {
        let spec = self.solver.spec();
        let model = self.solver.model();
        pb::FabricInfo {
            fabric_id: self.id,
            name: self.name.clone(),
            warp_count: spec.warp_count as u32,
            weft_count: spec.weft_count as u32,
            model: match model {
                Model::Pair => pb::Model::Pair,
                Model::Single => pb::Model::Single,
            } as i32,
            particles_per_point: model.species() as u32,
            warp_spacing_m: spec.warp_spacing_m,
            weft_spacing_m: spec.weft_spacing_m,
            yarn_diameter_m: spec.yarn_diameter_m,
            preset: self.preset.clone(),
            draft: Some(api::draft_to_proto(&spec.draft)),
            pins: self.pins(),
            torn: Some(link_indices(
                &self.solver.connectivity().broken(),
                spec.warp_count,
            )),
        }
    }

    fn check_point(&self, s: u32, t: u32, field: &str) -> ApiResult<()> {
        let spec = self.solver.spec();
        if s as usize >= spec.warp_count || t as usize >= spec.weft_count {
            return Err(ApiError::range(
                field,
                format!(
                    "weave point ({s},{t}) is outside the {}×{} fabric",
                    spec.warp_count, spec.weft_count
                ),
            ));
        }
        Ok(())
    }

    /// Every particle, weft species first, as the frame layout wants.
    fn points(&self) -> Vec<[f32; 3]> {
        let p = self.solver.particles();
        p.weft
            .iter()
            .chain(p.warp.iter())
            .map(|v| v.to_array())
            .collect()
    }
}

impl Session {
    fn new(name: &str, rx: Receiver<Inbound>, ctx: Arc<ServerCtx>) -> Session {
        let params = SimParams {
            rate_hz: ctx.config.tick_rate_hz,
            ..SimParams::default()
        };
        let (geometry_tx, geometry_rx) = std::sync::mpsc::sync_channel(1);
        let worker_ctx = ctx.clone();
        // If the worker cannot start, geometry frames are counted as dropped.
        if let Err(e) = std::thread::Builder::new()
            .name(format!("geometry-{name}"))
            .spawn(move || geometry_worker(geometry_rx, worker_ctx))
        {
            tracing::error!(session = name, error = %e, "no geometry worker");
        }
        Session {
            geometry_tx,
            next_epoch: 0,
            name: name.to_owned(),
            tokens: (String::new(), String::new()),
            store: None,
            last_save: Instant::now(),
            rx,
            ctx,
            tick: 0,
            rounds: 0,
            params,
            paused: false,
            steps_pending: 0,
            scene: Scene::default(),
            collider_ids: Vec::new(),
            next_collider: 1,
            fabrics: BTreeMap::new(),
            next_fabric: 1,
            clients: BTreeMap::new(),
            particles: 0,
            time_s: 0.0,
            step_ms: 0.0,
            rerun: None,
        }
    }

    /// Starts the stream `rerun.stream` asks for every session, if any.
    fn start_configured_rerun(&mut self) {
        let Some(spec) = self.ctx.config.rerun.stream.clone() else {
            return;
        };
        let nth = self.ctx.rerun_streams.fetch_add(1, Ordering::SeqCst);
        let target = match spec.parse::<twill_rerun::Target>() {
            Ok(twill_rerun::Target::Serve { addr, .. }) => nth_target(
                twill_rerun::Target::Serve {
                    addr,
                    memory_limit: self.ctx.config.rerun.memory_limit.clone(),
                },
                &self.name,
                nth,
            ),
            Ok(t) => nth_target(t, &self.name, nth),
            Err(e) => {
                tracing::error!(session = %self.name, error = %e, "no rerun stream");
                return;
            }
        };
        match twill_rerun::Stream::start(target.clone(), &self.name, self.ctx.config.rerun.log) {
            Ok(stream) => {
                tracing::info!(session = %self.name, rerun = %target, viewer = target.viewer_url().unwrap_or_default(), "rerun stream started");
                self.set_rerun(Some(stream));
            }
            Err(e) => tracing::error!(session = %self.name, error = %e, "no rerun stream"),
        }
    }

    /// Replaces (or ends) the session's Rerun stream.
    fn set_rerun(&mut self, stream: Option<twill_rerun::Stream>) {
        if stream.is_some() {
            self.ctx.metrics.rerun_streams.inc();
        }
        if let Some(old) = std::mem::replace(&mut self.rerun, stream) {
            self.ctx.metrics.rerun_streams.dec();
            // A file is closed before the ack (it must be complete when the
            // client hears it is); a viewer's stream may take a while to
            // flush to a slow viewer, so it ends on a thread of its own.
            if matches!(old.target(), twill_rerun::Target::Save { .. }) {
                old.finish();
            } else {
                std::thread::spawn(move || old.finish());
            }
        }
    }

    /// Steps, unless paused with no steps pending; whether it stepped.
    fn advance(&mut self) -> bool {
        if self.paused && self.steps_pending == 0 {
            return false;
        }
        self.steps_pending = self.steps_pending.saturating_sub(1);
        self.step();
        true
    }

    /// The Rerun stream, if there is one and this tick is due to it.
    fn rerun_due(&self) -> Option<&twill_rerun::Stream> {
        let stream = self.rerun.as_ref()?;
        self.tick
            .is_multiple_of(stream.options().every.max(1) as u64)
            .then_some(stream)
    }

    /// Hands this tick to the Rerun stream, if there is one and it is due.
    fn record(&self) {
        let Some(stream) = self.rerun_due() else {
            return;
        };
        let frame = self.rerun_frame();
        self.ctx.metrics.rerun_frames.inc();
        if !stream.offer(frame) {
            self.ctx.metrics.rerun_frames_dropped.inc();
        }
    }

    /// The session as the Rerun stream logs it: owned copies.
    fn rerun_frame(&self) -> twill_rerun::Frame {
        let fabrics = self
            .fabrics
            .values()
            .map(|f| {
                twill_rerun::FabricFrame::of(
                    f.id,
                    &f.name,
                    &*f.solver,
                    f.topology,
                    f.stats.kinetic_energy_j,
                    [f.stats.max_strain_weft, f.stats.max_strain_warp],
                )
            })
            .collect();
        twill_rerun::Frame {
            tick: self.tick,
            time_s: self.time_s,
            wind: self.scene.wind,
            colliders: self
                .collider_ids
                .iter()
                .zip(&self.scene.colliders)
                .map(|(&id, &collider)| twill_rerun::ColliderFrame { id, collider })
                .collect(),
            fabrics,
            tick_ms: self.step_ms,
            substeps: self.params.substeps,
        }
    }

    /// Where an `AttachRerun` goes, under this server's configuration.
    fn rerun_target(&self, target: &api::RerunWhere) -> ApiResult<twill_rerun::Target> {
        let config = &self.ctx.config.rerun;
        Ok(match target {
            api::RerunWhere::Connect(url) => twill_rerun::Target::Connect { url: url.clone() },
            api::RerunWhere::ServePort(port) => twill_rerun::Target::Serve {
                addr: std::net::SocketAddr::new(
                    config.bind.parse().unwrap_or([127, 0, 0, 1].into()),
                    *port,
                )
                .to_string(),
                memory_limit: config.memory_limit.clone(),
            },
            api::RerunWhere::SaveFile(name) => {
                let dir = self.ctx.config.state_dir.as_ref().ok_or_else(|| ApiError::new(ErrorCode::FailedPrecondition, "attach_rerun.save_file", "this server keeps no files (start it with --state-dir to record .rrd files)"))?;
                twill_rerun::Target::Save {
                    path: dir.join("recordings").join(name),
                }
            }
        })
    }

    fn run(mut self) {
        let span = tracing::info_span!("session", instance = %self.ctx.config.instance_id, session = %self.name);
        let _entered = span.enter();
        // The session thread runs commands and encodes frames between the
        // pool's passes: it takes the pool's priority.
        let realtime = self.ctx.tick_pool.realtime()
            && match crate::priority::raise_current_thread() {
                Ok(()) => true,
                Err(e) => {
                    tracing::warn!("session thread at normal priority: {e}");
                    false
                }
            };
        let mut next = Instant::now();
        let mut last_start: Option<Instant> = None;
        let mut inbox = Vec::new();
        loop {
            // Gather what arrives until the tick is due.
            loop {
                let now = Instant::now();
                if now >= next {
                    break;
                }
                match self.rx.recv_timeout(next - now) {
                    Ok(m) => inbox.push(m),
                    Err(RecvTimeoutError::Timeout) => break,
                    Err(RecvTimeoutError::Disconnected) => return,
                }
            }
            while let Ok(m) = self.rx.try_recv() {
                inbox.push(m);
            }
            let start = Instant::now();
            if let Some(prev) = last_start {
                self.ctx
                    .metrics
                    .tick_interval
                    .observe((start - prev).as_secs_f64());
            }
            last_start = Some(start);

            for m in inbox.drain(..) {
                self.handle(m);
            }
            let stepped = self.advance();
            self.publish();
            // A paused session has nothing new for the recording.
            if stepped {
                self.record();
            }
            self.reap();
            if self.store.is_some()
                && self.last_save.elapsed().as_secs_f32() >= self.ctx.config.snapshot_interval_s
            {
                self.save();
            }

            let period = Duration::from_secs_f32(1.0 / self.params.rate_hz);
            let work = start.elapsed();
            self.ctx.metrics.tick_duration.observe(work.as_secs_f64());
            self.ctx.metrics.ticks.inc();
            if work > period {
                self.ctx.metrics.tick_overruns.inc();
            }
            if self.ctx.shutting_down.load(Ordering::SeqCst) {
                self.close_all("server shutting down");
                return;
            }
            // Fixed rate. A late tick is followed at once by the next, but
            // never by a burst: at most one tick's lag is made up.
            next += period;
            let now = Instant::now();
            if next + period < now {
                next = now;
            }
            // At real-time priority a session that cannot keep its period
            // would hold the CPUs (up to the kernel's throttle) and starve
            // the API that could pause it: after an overrun, idle a while.
            if realtime && work > period {
                next = next.max(now + period.mul_f32(crate::priority::OVERRUN_IDLE));
            }
        }
    }

    /// The whole session as a snapshot.
    fn snapshot(&self) -> SessionSnapshot {
        SessionSnapshot {
            version: SNAPSHOT_VERSION,
            name: self.name.clone(),
            viewer_token: self.tokens.0.clone(),
            editor_token: self.tokens.1.clone(),
            tick: self.tick,
            params: self.params,
            paused: self.paused,
            steps_pending: self.steps_pending,
            wind: self.scene.wind,
            colliders: self
                .collider_ids
                .iter()
                .copied()
                .zip(self.scene.colliders.iter().copied())
                .collect(),
            next_collider: self.next_collider,
            fabrics: self
                .fabrics
                .values()
                .map(|f| FabricSnapshot {
                    id: f.id,
                    name: f.name.clone(),
                    preset: f.preset.clone(),
                    pin_edge: f.pin_edge,
                    state: f.solver.save(),
                })
                .collect(),
            next_fabric: self.next_fabric,
        }
    }

    /// Writes a snapshot (and empties the journal), if the session is saved.
    fn save(&mut self) {
        if self.store.is_none() {
            return;
        }
        let snap = self.snapshot();
        let t0 = Instant::now();
        if let Some(store) = self.store.as_mut() {
            match store.snapshot(&snap) {
                Ok(()) => {
                    tracing::debug!(session = %self.name, tick = self.tick, ms = t0.elapsed().as_secs_f64() * 1e3, "session saved")
                }
                Err(e) => {
                    tracing::error!(session = %self.name, error = %e, "saving the session failed")
                }
            }
        }
        self.last_save = Instant::now();
    }

    /// Rebuilds a saved session: its snapshot, then every journaled edit
    /// replayed at its tick (the solver is deterministic).
    fn restore(&mut self, snap: SessionSnapshot, records: Vec<Record>) -> Result<(), String> {
        self.tick = snap.tick;
        self.params = snap.params;
        self.paused = snap.paused;
        self.steps_pending = snap.steps_pending;
        self.scene.wind = snap.wind;
        self.collider_ids = snap.colliders.iter().map(|c| c.0).collect();
        self.scene.colliders = snap.colliders.iter().map(|c| c.1).collect();
        self.next_collider = snap.next_collider;
        self.next_fabric = snap.next_fabric;
        self.time_s = snap
            .fabrics
            .first()
            .map_or(snap.tick as f64 * snap.params.tick_secs() as f64, |f| {
                f.state.time_s
            });
        for f in snap.fabrics {
            let mut solver = self
                .ctx
                .backend
                .solver(f.state.spec.clone(), f.state.model, f.state.params)
                .map_err(|e| format!("fabric {}: {e}", f.id))?;
            solver
                .load(&f.state)
                .map_err(|e| format!("fabric {}: {e}", f.id))?;
            let particles = particle_count(solver.spec(), solver.model());
            self.particles += particles;
            self.ctx.particles.fetch_add(particles, Ordering::SeqCst);
            self.ctx.metrics.particles.inc_by(particles as i64);
            self.fabrics.insert(
                f.id,
                Fabric {
                    id: f.id,
                    name: f.name,
                    preset: f.preset,
                    solver,
                    pin_edge: f.pin_edge,
                    particles,
                    key: None,
                    next_key: 1,
                    stats: pb::TickStats::default(),
                    topology: 0,
                },
            );
        }
        for r in records {
            while self.tick < r.tick {
                if self.paused {
                    self.steps_pending = self.steps_pending.saturating_sub(1);
                }
                self.step();
            }
            match api::validate(&r.msg) {
                Ok(cmd) => {
                    if let Err(e) = self.apply(r.client, cmd) {
                        tracing::warn!(session = %self.name, error = %e, "a journaled edit no longer applies");
                    }
                }
                Err(e) => {
                    tracing::warn!(session = %self.name, error = %e, "a journaled edit no longer validates")
                }
            }
        }
        Ok(())
    }

    fn close_all(&mut self, reason: &str) {
        // Draining: saved before the clients go; a recording is closed.
        self.save();
        self.set_rerun(None);
        let closing = encode(pb::server_message::Body::Closing(pb::Closing {
            reason: reason.to_owned(),
        }));
        for c in self.clients.values() {
            let _ = c.control.try_send(Outgoing::Message(closing.clone()));
            let _ = c.control.try_send(Outgoing::Close(1001, reason.to_owned()));
        }
        self.clients.clear();
        self.ctx
            .particles
            .fetch_sub(self.particles, Ordering::SeqCst);
        self.ctx.metrics.particles.dec_by(self.particles as i64);
        self.ctx.metrics.sessions.dec();
    }

    /// Queues a control message for one client; a full or closed queue marks
    /// it dead.
    fn send_to(&mut self, id: ClientId, bytes: Bytes) {
        if let Some(c) = self.clients.get_mut(&id)
            && c.control.try_send(Outgoing::Message(bytes)).is_err()
        {
            c.dead = true;
        }
    }

    fn broadcast(&mut self, except: Option<ClientId>, bytes: Bytes) {
        for (&id, c) in self.clients.iter_mut() {
            if Some(id) != except
                && c.control
                    .try_send(Outgoing::Message(bytes.clone()))
                    .is_err()
            {
                c.dead = true;
            }
        }
    }

    fn reap(&mut self) {
        let dead: Vec<ClientId> = self
            .clients
            .iter()
            .filter(|(_, c)| c.dead)
            .map(|(&id, _)| id)
            .collect();
        for id in dead {
            if let Some(c) = self.clients.remove(&id) {
                // Tell it why, if the queue has room left at all.
                let _ = c.control.try_send(Outgoing::Close(
                    1008,
                    "client too slow: control queue full".into(),
                ));
                self.announce_left(id, c);
            }
        }
    }

    fn announce_left(&mut self, id: ClientId, c: Client) {
        let ev = pb::Event {
            client_id: id,
            client_name: c.name.clone(),
            tick: self.tick,
            what: Some(pb::event::What::Left(c.info(id))),
            outcome: None,
        };
        self.broadcast(None, encode(pb::server_message::Body::Event(ev)));
    }

    fn handle(&mut self, m: Inbound) {
        match m {
            Inbound::Join {
                id,
                name,
                role,
                control,
                frames,
            } => {
                let client = Client {
                    name,
                    role,
                    control,
                    frames,
                    sub: None,
                    base: HashMap::new(),
                    camera: None,
                    dead: false,
                };
                let info = client.info(id);
                self.clients.insert(id, client);
                let welcome = self.welcome(id, role);
                self.send_to(id, encode(pb::server_message::Body::Welcome(welcome)));
                let ev = pb::Event {
                    client_id: id,
                    client_name: info.name.clone(),
                    tick: self.tick,
                    what: Some(pb::event::What::Joined(info)),
                    outcome: None,
                };
                self.broadcast(Some(id), encode(pb::server_message::Body::Event(ev)));
            }
            Inbound::Leave { id } => {
                if let Some(c) = self.clients.remove(&id) {
                    self.announce_left(id, c);
                }
            }
            Inbound::Command { client, msg, cmd } => {
                let shared = cmd.is_shared();
                let journaled = cmd.is_journaled();
                let tick = self.tick + 1;
                match self.apply(client, cmd) {
                    Ok(outcome) => {
                        self.ctx.metrics.commands_accepted.inc();
                        if journaled {
                            // Journaled before the ack: what a client was told
                            // happened survives a crash.
                            if let Some(store) = self.store.as_mut()
                                && let Err(e) = store.append(self.tick, client, &msg)
                            {
                                tracing::error!(session = %self.name, error = %e, "journal write failed");
                            }
                        }
                        let ack = pb::Ack {
                            seq: msg.seq,
                            tick,
                            outcome: outcome.clone(),
                        };
                        self.send_to(client, encode(pb::server_message::Body::Ack(ack)));
                        if shared {
                            let name = self
                                .clients
                                .get(&client)
                                .map_or_else(|| "server".to_owned(), |c| c.name.clone());
                            let ev = pb::Event {
                                client_id: client,
                                client_name: name,
                                tick,
                                what: Some(pb::event::What::Command(*msg)),
                                outcome,
                            };
                            self.broadcast(
                                Some(client),
                                encode(pb::server_message::Body::Event(ev)),
                            );
                        }
                    }
                    Err(e) => {
                        self.ctx.metrics.commands_rejected.inc();
                        self.send_to(
                            client,
                            encode(pb::server_message::Body::Error(e.to_proto(msg.seq))),
                        );
                    }
                }
            }
        }
    }

    fn welcome(&self, id: ClientId, role: pb::Role) -> pb::Welcome {
        let l = &self.ctx.config.limits;
        pb::Welcome {
            client_id: id,
            session: self.name.clone(),
            role: role as i32,
            tick: self.tick,
            tick_rate_hz: self.params.rate_hz,
            substeps: self.params.substeps,
            paused: self.paused,
            wind: Some(api::wind_to_proto(&self.scene.wind)),
            colliders: self.collider_states(),
            fabrics: self.fabrics.values().map(Fabric::info).collect(),
            clients: self.clients.iter().map(|(&id, c)| c.info(id)).collect(),
            limits: Some(pb::Limits {
                max_message_bytes: l.max_message_bytes,
                max_particles_per_session: l.max_particles_per_session,
                max_particles_per_server: l.max_particles_per_server,
                commands_per_second: l.commands_per_second,
                command_burst: l.command_burst,
                max_clients_per_session: l.max_clients_per_session,
            }),
            server_version: env!("CARGO_PKG_VERSION").to_owned(),
        }
    }

    fn collider_states(&self) -> Vec<pb::ColliderState> {
        self.collider_ids
            .iter()
            .zip(&self.scene.colliders)
            .map(|(&id, c)| pb::ColliderState {
                collider_id: id,
                collider: Some(api::collider_to_proto(c)),
            })
            .collect()
    }

    fn fabric(&mut self, id: u32, field: &str) -> ApiResult<&mut Fabric> {
        self.fabrics.get_mut(&id).ok_or_else(|| {
            ApiError::not_found(field, format!("no fabric {id} in session {}", self.name))
        })
    }

    fn collider_index(&self, id: u32, field: &str) -> ApiResult<usize> {
        self.collider_ids
            .iter()
            .position(|&c| c == id)
            .ok_or_else(|| ApiError::not_found(field, format!("no collider {id}")))
    }

    /// Tells every client that links of `fabric` changed at `tick`.
    fn link_edits(
        &mut self,
        fabric: u32,
        tick: u64,
        torn: &[LinkId],
        mended: &[LinkId],
        reset: bool,
    ) {
        let Some(f) = self.fabrics.get_mut(&fabric) else {
            return;
        };
        f.topology += 1;
        let m = f.m();
        let edits = pb::LinkEdits {
            fabric_id: fabric,
            tick,
            torn: Some(link_indices(torn, m)),
            mended: Some(link_indices(mended, m)),
            reset,
        };
        self.broadcast(None, encode(pb::server_message::Body::LinkEdits(edits)));
    }

    /// Tears (`tear`) or mends links given by wire index; the links that
    /// changed go back in the outcome and to everyone as `LinkEdits`.
    fn set_links(
        &mut self,
        fabric: u32,
        links: &LinkIndices,
        tear: bool,
    ) -> ApiResult<Option<pb::Outcome>> {
        let field = if tear { "tear" } else { "mend" };
        let f = self.fabric(fabric, &format!("{field}.fabric_id"))?;
        let spec = f.solver.spec();
        let ids = links_from_indices(
            links,
            spec.warp_count,
            spec.weft_count,
            &format!("{field}.links"),
        )?;
        let changed = if tear {
            f.solver.tear_links(&ids)?
        } else {
            f.solver.mend_links(&ids)?
        };
        let out = Some(link_indices(&changed, f.m()));
        let tick = self.tick + 1;
        if tear {
            self.link_edits(fabric, tick, &changed, &[], false);
            Ok(Some(pb::Outcome {
                fabric_id: fabric,
                torn: out,
                ..Default::default()
            }))
        } else {
            self.link_edits(fabric, tick, &[], &changed, false);
            Ok(Some(pb::Outcome {
                fabric_id: fabric,
                mended: out,
                ..Default::default()
            }))
        }
    }

    fn apply(&mut self, client: ClientId, cmd: Command) -> ApiResult<Option<pb::Outcome>> {
        if let Some(c) = self.clients.get(&client) {
            // Also checked by the connection; the session is the authority.
            if c.role != pb::Role::Editor && !cmd.viewer_may() {
                return Err(ApiError::new(
                    ErrorCode::PermissionDenied,
                    "",
                    "viewers may only subscribe and set their camera",
                ));
            }
        }
        let outcome = |o: pb::Outcome| Ok(Some(o));
        match cmd {
            Command::CreateFabric(c) => {
                let particles = particle_count(&c.spec, c.model);
                let limits = &self.ctx.config.limits;
                if self.particles + particles > limits.max_particles_per_session {
                    return Err(ApiError::new(
                        ErrorCode::LimitExceeded,
                        "create_fabric.warp_count",
                        format!(
                            "{particles} more particles would pass the session limit of {} ({} in use)",
                            limits.max_particles_per_session, self.particles
                        ),
                    ));
                }
                let server_max = limits.max_particles_per_server;
                let before = self.ctx.particles.fetch_add(particles, Ordering::SeqCst);
                if before + particles > server_max {
                    self.ctx.particles.fetch_sub(particles, Ordering::SeqCst);
                    return Err(ApiError::new(
                        ErrorCode::LimitExceeded,
                        "create_fabric.warp_count",
                        format!(
                            "{particles} more particles would pass the server limit of {server_max} ({before} in use)"
                        ),
                    ));
                }
                let made = self
                    .ctx
                    .backend
                    .solver(c.spec, c.model, self.params)
                    .map_err(ApiError::from)
                    .and_then(|mut solver| {
                        if let Some(e) = c.pin_edge {
                            solver.pin_edge(e)?;
                        }
                        Ok(solver)
                    });
                let solver = match made {
                    Ok(s) => s,
                    Err(e) => {
                        self.ctx.particles.fetch_sub(particles, Ordering::SeqCst);
                        return Err(e);
                    }
                };
                self.particles += particles;
                self.ctx.metrics.particles.inc_by(particles as i64);
                let id = self.next_fabric;
                self.next_fabric += 1;
                let name = if c.name.is_empty() {
                    format!("fabric {id}")
                } else {
                    c.name
                };
                let f = Fabric {
                    id,
                    name,
                    preset: c.preset,
                    solver,
                    pin_edge: c.pin_edge,
                    particles,
                    key: None,
                    next_key: 1,
                    stats: pb::TickStats::default(),
                    topology: 0,
                };
                let info = f.info();
                self.fabrics.insert(id, f);
                outcome(pb::Outcome {
                    fabric_id: id,
                    fabric: Some(info),
                    ..Default::default()
                })
            }
            Command::RemoveFabric(id) => {
                let f = self.fabrics.remove(&id).ok_or_else(|| {
                    ApiError::not_found("remove_fabric.fabric_id", format!("no fabric {id}"))
                })?;
                self.particles -= f.particles;
                self.ctx.particles.fetch_sub(f.particles, Ordering::SeqCst);
                self.ctx.metrics.particles.dec_by(f.particles as i64);
                for c in self.clients.values_mut() {
                    c.base.remove(&id);
                }
                outcome(pb::Outcome {
                    fabric_id: id,
                    ..Default::default()
                })
            }
            Command::SetWind(w) => {
                self.scene.wind = w;
                Ok(None)
            }
            Command::Pin(p) => {
                let f = self.fabric(p.fabric, "pin.fabric_id")?;
                let ids = match p.edge {
                    Some(edge) => f.solver.pin_edge(edge)?,
                    None => {
                        f.check_point(p.s, p.t, "pin.s")?;
                        vec![f.solver.pin(Pin {
                            s: p.s as usize,
                            t: p.t as usize,
                            which: p.which,
                            target: p.target,
                        })?]
                    }
                };
                outcome(pb::Outcome {
                    fabric_id: p.fabric,
                    pin_ids: ids,
                    ..Default::default()
                })
            }
            Command::MovePin {
                fabric,
                pin,
                target,
            } => {
                let f = self.fabric(fabric, "move_pin.fabric_id")?;
                f.solver
                    .move_pin(pin, target)
                    .map_err(|e| relabel(e.into(), "move_pin.pin_id"))?;
                Ok(None)
            }
            Command::Unpin { fabric, pins } => {
                let f = self.fabric(fabric, "unpin.fabric_id")?;
                let known: BTreeSet<u32> = f.solver.pins().into_iter().map(|(id, _)| id).collect();
                if let Some(bad) = pins.iter().find(|id| !known.contains(id)) {
                    return Err(ApiError::not_found(
                        "unpin.pin_ids",
                        format!("no pin {bad} on fabric {fabric}"),
                    ));
                }
                for id in pins {
                    f.solver.unpin(id)?;
                }
                Ok(None)
            }
            Command::Cut { fabric, cut } => {
                let f = self.fabric(fabric, "tear.fabric_id")?;
                let torn = f.solver.cut(&cut)?;
                let links = link_indices(&torn, f.m());
                self.link_edits(fabric, self.tick + 1, &torn, &[], false);
                outcome(pb::Outcome {
                    fabric_id: fabric,
                    torn: Some(links),
                    ..Default::default()
                })
            }
            Command::TearLinks { fabric, links } => self.set_links(fabric, &links, true),
            Command::Mend { fabric, links } => self.set_links(fabric, &links, false),
            Command::EditWeave { fabric, edit } => {
                let f = self.fabric(fabric, "edit_weave.fabric_id")?;
                let old = f.solver.spec().draft.clone();
                let draft = match edit {
                    WeaveEdit::Replace {
                        mut draft,
                        keep_colours,
                    } => {
                        if keep_colours {
                            draft.warp_colours = old.warp_colours.clone();
                            draft.weft_colours = old.weft_colours.clone();
                        }
                        draft
                    }
                    WeaveEdit::Region {
                        s0,
                        t0,
                        width,
                        height,
                        warp_up,
                    } => edit_region(&old, f.solver.spec(), s0, t0, width, height, &warp_up)?,
                };
                f.solver.set_draft(draft)?;
                f.topology += 1;
                outcome(pb::Outcome {
                    fabric_id: fabric,
                    fabric: Some(f.info()),
                    ..Default::default()
                })
            }
            Command::AddCollider(c) => {
                let id = self.next_collider;
                self.next_collider += 1;
                self.collider_ids.push(id);
                self.scene.colliders.push(c);
                outcome(pb::Outcome {
                    collider_id: id,
                    ..Default::default()
                })
            }
            Command::MoveCollider(id, c) => {
                let i = self.collider_index(id, "move_collider.collider_id")?;
                self.scene.colliders[i] = c;
                Ok(None)
            }
            Command::RemoveCollider(id) => {
                let i = self.collider_index(id, "remove_collider.collider_id")?;
                self.collider_ids.remove(i);
                self.scene.colliders.remove(i);
                Ok(None)
            }
            Command::Reset(which) => {
                let ids: Vec<u32> = match which {
                    Some(id) => vec![self.fabric(id, "reset.fabric_id")?.id],
                    None => self.fabrics.keys().copied().collect(),
                };
                let mut info = None;
                for id in ids {
                    let f = self.fabrics.get_mut(&id).expect("listed above");
                    f.solver.reset();
                    if let Some(e) = f.pin_edge {
                        f.solver.pin_edge(e)?;
                    }
                    f.key = None;
                    info = Some(f.info());
                    self.link_edits(id, self.tick + 1, &[], &[], true);
                }
                outcome(pb::Outcome {
                    fabric_id: which.unwrap_or(0),
                    fabric: if which.is_some() { info } else { None },
                    ..Default::default()
                })
            }
            Command::Pause => {
                self.paused = true;
                Ok(None)
            }
            Command::Resume => {
                self.paused = false;
                self.steps_pending = 0;
                Ok(None)
            }
            Command::Step(n) => {
                if !self.paused {
                    return Err(ApiError::new(
                        ErrorCode::FailedPrecondition,
                        "step",
                        "step needs a paused session (send Pause first)",
                    ));
                }
                self.steps_pending = self.steps_pending.saturating_add(n);
                Ok(None)
            }
            Command::SetTickRate(rate) => {
                let params = SimParams {
                    rate_hz: rate,
                    ..self.params
                };
                params.validate()?;
                for f in self.fabrics.values_mut() {
                    f.solver.set_params(params)?;
                }
                self.params = params;
                Ok(None)
            }
            Command::Camera {
                eye,
                target,
                fov_y_rad,
            } => {
                if let Some(c) = self.clients.get_mut(&client) {
                    c.camera = Some((eye, target, fov_y_rad));
                }
                Ok(None)
            }
            Command::Subscribe {
                fabrics,
                rate_hz,
                geometry,
            } => {
                if let Some(bad) = fabrics.iter().find(|id| !self.fabrics.contains_key(id)) {
                    return Err(ApiError::not_found(
                        "subscribe.fabric_ids",
                        format!("no fabric {bad}"),
                    ));
                }
                let every = if rate_hz <= 0.0 {
                    1
                } else {
                    ((self.params.rate_hz / rate_hz).round() as u32).max(1)
                };
                if let Some(c) = self.clients.get_mut(&client) {
                    let only = (!fabrics.is_empty()).then(|| fabrics.into_iter().collect());
                    self.next_epoch += 1;
                    c.sub = Some(Subscription {
                        only,
                        except: BTreeSet::new(),
                        every,
                        countdown: 0,
                        epoch: self.next_epoch,
                        geometry,
                    });
                }
                Ok(None)
            }
            Command::AttachRerun(attach) => {
                let target = self.rerun_target(&attach.target)?;
                let field = match attach.target {
                    api::RerunWhere::Connect(_) => "attach_rerun.connect_url",
                    api::RerunWhere::ServePort(_) => "attach_rerun.serve_port",
                    api::RerunWhere::SaveFile(_) => "attach_rerun.save_file",
                };
                // Re-attaching to the stream's own port or file: the old one
                // lets go of it first. Otherwise the new one starts first, so
                // a refusal leaves the old one running.
                if self
                    .rerun
                    .as_ref()
                    .is_some_and(|old| old.target() == &target)
                {
                    self.set_rerun(None);
                }
                let stream = twill_rerun::Stream::start(target.clone(), &self.name, attach.options)
                    .map_err(|e| {
                        ApiError::new(ErrorCode::FailedPrecondition, field, e.to_string())
                    })?;
                let rerun = match &target {
                    twill_rerun::Target::Save { path } => path.display().to_string(),
                    t => t.viewer_url().unwrap_or_default(),
                };
                tracing::info!(session = %self.name, rerun = %target, "rerun stream attached");
                self.set_rerun(Some(stream));
                outcome(pb::Outcome {
                    rerun,
                    ..Default::default()
                })
            }
            Command::DetachRerun => {
                if self.rerun.is_none() {
                    return Err(ApiError::new(
                        ErrorCode::FailedPrecondition,
                        "detach_rerun",
                        "this session has no Rerun stream",
                    ));
                }
                self.set_rerun(None);
                Ok(None)
            }
            Command::Unsubscribe { fabrics } => {
                if let Some(c) = self.clients.get_mut(&client) {
                    if fabrics.is_empty() {
                        c.sub = None;
                    } else if let Some(sub) = c.sub.as_mut() {
                        match sub.only.as_mut() {
                            Some(only) => fabrics.iter().for_each(|f| {
                                only.remove(f);
                            }),
                            None => sub.except.extend(fabrics),
                        }
                    }
                }
                Ok(None)
            }
        }
    }

    fn step(&mut self) {
        self.tick += 1;
        self.time_s += self.params.tick_secs() as f64;
        let t_step = Instant::now();
        let mut edits = Vec::new();
        for f in self.fabrics.values_mut() {
            let t0 = Instant::now();
            let scene = &self.scene;
            let solver = &mut f.solver;
            let report = self.ctx.tick_pool.install(|| solver.tick(scene));
            f.stats = pb::TickStats {
                kinetic_energy_j: report.kinetic_energy_j as f32,
                max_strain_weft: report.max_strain[0],
                max_strain_warp: report.max_strain[1],
                step_ms: t0.elapsed().as_secs_f32() * 1e3,
            };
            if report.restored {
                self.ctx.metrics.rollbacks.inc();
                // A rollback may have mended links: resend the whole set.
                edits.push((f.id, f.solver.connectivity().broken(), true));
            } else if !report.torn.is_empty() {
                edits.push((f.id, report.torn, false));
            }
        }
        self.step_ms = t_step.elapsed().as_secs_f32() * 1e3;
        for (id, torn, reset) in edits {
            // Stamped with the tick that tore them.
            self.link_edits(id, self.tick, &torn, &[], reset);
        }
    }

    fn publish(&mut self) {
        self.rounds += 1;
        // Who is due a frame this tick.
        let mut due: Vec<ClientId> = Vec::new();
        for (&id, c) in self.clients.iter_mut() {
            if let Some(sub) = c.sub.as_mut() {
                if sub.countdown == 0 {
                    sub.countdown = sub.every - 1;
                    due.push(id);
                } else {
                    sub.countdown -= 1;
                }
            }
        }
        if due.is_empty() {
            return;
        }
        let colliders = self.collider_states();
        let wind = api::wind_to_proto(&self.scene.wind);
        let level = self.ctx.config.frame_compression_level;
        let interval = self.ctx.config.keyframe_interval_ticks as u64;
        let metrics = &self.ctx.metrics;
        // The coding runs its planes in parallel: on the tick pool, so that
        // under real-time ticks it keeps their priority.
        let pool = &self.ctx.tick_pool;
        for f in self.fabrics.values_mut() {
            let wanted: Vec<ClientId> = due
                .iter()
                .copied()
                .filter(|id| {
                    self.clients[id]
                        .sub
                        .as_ref()
                        .is_some_and(|s| s.wants(f.id) && s.geometry.is_none())
                })
                .collect();
            let wants_geometry: Vec<ClientId> = due
                .iter()
                .copied()
                .filter(|id| {
                    self.clients[id]
                        .sub
                        .as_ref()
                        .is_some_and(|s| s.wants(f.id) && s.geometry.is_some())
                })
                .collect();
            if !wants_geometry.is_empty() {
                let particles = f.solver.particles();
                if particles.is_finite() {
                    let spec = f.solver.spec();
                    let clients = wants_geometry
                        .iter()
                        .filter_map(|id| {
                            let c = &self.clients[id];
                            let sub = c.sub.as_ref()?;
                            Some(GeometryClient {
                                id: *id,
                                epoch: sub.epoch,
                                eye: c.camera.map(|(e, _, _)| e),
                                sub: sub.geometry?,
                                frames: c.frames.clone(),
                            })
                        })
                        .collect();
                    let job = GeometryJob {
                        fabric: f.id,
                        tick: self.tick,
                        topology: f.topology,
                        particles,
                        connectivity: f.solver.connectivity().clone(),
                        draft: spec.draft.clone(),
                        spacing_m: (spec.warp_spacing_m, spec.weft_spacing_m),
                        yarn_diameter_m: spec.yarn_diameter_m,
                        clients,
                    };
                    if self.geometry_tx.try_send(job).is_err() {
                        // The worker is still on an earlier frame.
                        metrics.frames_dropped.inc_by(wants_geometry.len() as u64);
                    }
                }
            }
            if wanted.is_empty() {
                continue;
            }
            let encode_start = Instant::now();
            let points = f.points();
            let species = f.solver.model().species() as u32;
            let point_count = f.solver.spec().pair_count() as u32;
            let row = f.solver.spec().warp_count as u32;
            let time_s = self.tick as f64 / self.params.rate_hz as f64;
            let (fid, pins, stats) = (f.id, f.pins(), f.stats);
            let tick = self.tick;
            let frame =
                |kind: pb::FrameKind, key_id: u64, grid: &Grid, predictor: u32, data: Vec<u8>| {
                    let g = |a: [f32; 3]| {
                        Some(pb::Vec3 {
                            x: a[0],
                            y: a[1],
                            z: a[2],
                        })
                    };
                    encode(pb::server_message::Body::Frame(pb::Frame {
                        fabric_id: fid,
                        tick,
                        time_s,
                        kind: kind as i32,
                        key_id,
                        grid_min: g(grid.min),
                        grid_max: g(grid.max),
                        point_count,
                        particles_per_point: species,
                        predictor,
                        data,
                        pins: pins.clone(),
                        colliders: colliders.clone(),
                        stats: Some(stats),
                        wind: Some(wind),
                        row_length: row,
                    }))
                };
            // A delta against the current keyframe, unless a new keyframe is
            // due: `keyframe_interval_ticks` after the last, or as soon as a
            // delta codes larger than its keyframe. Each viewer gets each
            // keyframe once, so a delta that saves nothing is not worth
            // sending again and again: a fabric that moves at the scale of
            // the weave (the demo curtain in its gusts) is then sent as
            // keyframes, one at rest as small deltas.
            let stale = f
                .key
                .as_ref()
                .is_none_or(|k| k.outgrown || self.rounds.saturating_sub(k.made_round) >= interval);
            let delta_q = if stale {
                None
            } else {
                f.key.as_ref().and_then(|k| k.grid.quantize(&points))
            };
            let delta = match delta_q {
                Some(q) => {
                    let k = f.key.as_mut().expect("delta needs a key");
                    let data = pool.install(|| {
                        codec::encode_delta(&q, &k.q, point_count as usize, row as usize, level)
                    });
                    k.outgrown |= data.len() > k.data_len;
                    Some(frame(
                        pb::FrameKind::Delta,
                        k.id,
                        &k.grid,
                        codec::PREDICTOR,
                        data,
                    ))
                }
                None => {
                    let grid = Grid::around(&points, 0.05);
                    match grid.quantize(&points) {
                        Some(q) => {
                            let id = f.next_key;
                            f.next_key += 1;
                            let data = pool.install(|| {
                                codec::encode_key(&q, point_count as usize, row as usize, level)
                            });
                            let data_len = data.len();
                            let bytes =
                                frame(pb::FrameKind::Key, id, &grid, codec::PREDICTOR, data);
                            f.key = Some(Key {
                                id,
                                made_round: self.rounds,
                                grid,
                                q,
                                bytes,
                                data_len,
                                outgrown: false,
                            });
                            None
                        }
                        // Not finite: the solver rolls back next tick; send nothing now.
                        None => continue,
                    }
                }
            };
            metrics
                .frame_encode
                .observe(encode_start.elapsed().as_secs_f64());
            let key = f.key.as_ref().expect("a key exists here");
            for id in wanted {
                let c = self.clients.get_mut(&id).expect("due clients exist");
                let mut queued = Vec::with_capacity(2);
                if c.base.get(&f.id) != Some(&key.id) {
                    queued.push(QueuedFrame {
                        fabric: f.id,
                        key: Some(key.id),
                        topology: None,
                        bytes: key.bytes.clone(),
                    });
                    c.base.insert(f.id, key.id);
                }
                if let Some(d) = &delta {
                    queued.push(QueuedFrame {
                        fabric: f.id,
                        key: None,
                        topology: None,
                        bytes: d.clone(),
                    });
                }
                for q in queued {
                    if let Some(lost) = c.frames.push(q) {
                        metrics.frames_dropped.inc();
                        // A lost keyframe: its deltas are useless, send a key next time.
                        if let Some(k) = lost.key
                            && c.base.get(&lost.fabric) == Some(&k)
                        {
                            c.base.remove(&lost.fabric);
                        }
                    }
                }
            }
        }
    }
}

/// One fabric's geometry to tessellate for some clients, handed from the
/// session thread to its geometry worker (an owned copy of the state).
struct GeometryJob {
    fabric: u32,
    tick: u64,
    topology: u64,
    particles: twill_sim::Particles,
    connectivity: twill_sim::Connectivity,
    draft: Draft,
    spacing_m: (f32, f32),
    yarn_diameter_m: f32,
    clients: Vec<GeometryClient>,
}

/// A geometry subscriber as the worker needs it.
struct GeometryClient {
    id: ClientId,
    /// Its subscription's epoch: a new Subscribe resends the topology.
    epoch: u64,
    eye: Option<Vec3>,
    sub: api::GeometrySub,
    frames: Arc<FrameQueue>,
}

/// Tessellations a geometry worker keeps beyond those in use, to rebuild
/// instead of allocating anew when a plan changes.
const SPARE_TESSELLATIONS: usize = 2;

/// A fabric absent from this many geometry jobs in a row loses its kept
/// tessellations (a few seconds at 60 Hz with a handful of fabrics).
const FORGET_AFTER_JOBS: u64 = 600;

/// Tessellation runs here, off the session thread, so a geometry client
/// never delays the tick: the session hands over one job at a time and, while
/// the worker is busy, skips (and counts) geometry frames.
fn geometry_worker(rx: Receiver<GeometryJob>, ctx: Arc<ServerCtx>) {
    let level = ctx.config.frame_compression_level;
    let metrics = &ctx.metrics;
    // (client, fabric) → (subscription epoch, topology sent).
    let mut sent: HashMap<(ClientId, u32), (u64, u64)> = HashMap::new();
    // (fabric, topology) → its tessellation, kept from job to job so that a
    // frame of an unchanged plan only refreshes positions and normals.
    let mut kept: HashMap<(u32, u64), Tessellation> = HashMap::new();
    let mut spare: Vec<Tessellation> = Vec::new();
    // Fabric → the job that last named it, to forget fabrics no one
    // subscribes to any more (or that were removed).
    let mut last_job: HashMap<u32, u64> = HashMap::new();
    let mut jobs = 0u64;
    while let Ok(job) = rx.recv() {
        jobs += 1;
        last_job.insert(job.fabric, jobs);
        last_job.retain(|_, &mut j| jobs - j < FORGET_AFTER_JOBS);
        kept.retain(|(f, _), _| last_job.contains_key(f));
        let fabric = twill_sim::tessellate::Fabric {
            particles: &job.particles,
            connectivity: &job.connectivity,
            draft: &job.draft,
            spacing_m: job.spacing_m,
            yarn_diameter_m: job.yarn_diameter_m,
        };
        let mut cache: HashMap<(u64, Option<[u32; 3]>), crate::geometry::Encoded> = HashMap::new();
        let mut used = BTreeSet::new();
        for GeometryClient {
            id,
            epoch,
            eye,
            sub,
            frames,
        } in &job.clients
        {
            let (patches, options) = crate::geometry::plan(&fabric, *eye, sub);
            let topology = crate::geometry::topology_id(&patches, sub.ribbons, job.topology);
            // Ribbons face the eye, so their positions depend on it.
            let key = (
                topology,
                sub.ribbons
                    .then(|| eye.unwrap_or_default().to_array().map(f32::to_bits)),
            );
            let t0 = Instant::now();
            let kept_key = (job.fabric, topology);
            if let Some(t) = kept.get_mut(&kept_key) {
                if !cache.contains_key(&key) {
                    t.update(&fabric, &patches, &options);
                }
            } else {
                // A new plan (an LOD switch, a tear): rebuild a spare one so
                // its buffers' memory is reused.
                let t = match spare.pop() {
                    Some(mut t) => {
                        t.rebuild(&fabric, &patches, &options);
                        t
                    }
                    None => Tessellation::new(&fabric, &patches, &options),
                };
                kept.insert(kept_key, t);
            }
            let tessellation = &kept[&kept_key];
            used.insert(topology);
            let encoded = cache.entry(key).or_insert_with(|| {
                crate::geometry::encode(
                    job.fabric,
                    job.tick,
                    tessellation.geometry(),
                    &patches,
                    topology,
                    level,
                )
            });
            metrics.frame_encode.observe(t0.elapsed().as_secs_f64());
            let first = sent.get(&(*id, job.fabric)) != Some(&(*epoch, topology));
            let bytes = if first {
                encoded.with_topology(tessellation.geometry())
            } else {
                encoded.without_topology.clone()
            };
            if first {
                sent.insert((*id, job.fabric), (*epoch, topology));
            }
            if let Some(lost) = frames.push(QueuedFrame {
                fabric: job.fabric,
                key: None,
                topology: first.then_some(topology),
                bytes,
            }) {
                metrics.frames_dropped.inc();
                // A lost topology: send it again with the next frame.
                if let Some(t) = lost.topology
                    && sent.get(&(*id, lost.fabric)) == Some(&(*epoch, t))
                {
                    sent.remove(&(*id, lost.fabric));
                }
            }
        }
        // Keep only the tessellations this fabric's clients use now; a few
        // others stay as spares for the next new plan.
        let stale: Vec<(u32, u64)> = kept
            .keys()
            .filter(|&&(f, t)| f == job.fabric && !used.contains(&t))
            .copied()
            .collect();
        for k in stale {
            if let Some(t) = kept.remove(&k)
                && spare.len() < SPARE_TESSELLATIONS
            {
                spare.push(t);
            }
        }
        // Forget clients that no longer subscribe to this fabric.
        let live: BTreeSet<ClientId> = job.clients.iter().map(|c| c.id).collect();
        sent.retain(|(c, f), _| *f != job.fabric || live.contains(c));
    }
}

/// A session with no thread and no clients, stepped as fast as the caller
/// steps it: scenarios (`twill bake`, `twill export`) run through the same
/// command handling as a live session.
pub struct Offline {
    session: Session,
    // Keeps the session's inbox open (nothing is ever sent to it).
    _inbox: Sender<Inbound>,
}

impl Offline {
    pub fn new(name: &str, mut config: crate::config::Config) -> anyhow::Result<Offline> {
        // Stepped as fast as it goes: real-time priority would only take
        // the machine from everything else.
        config.tick_priority = crate::priority::TickPriority::Normal;
        let (tx, rx) = channel();
        let mut session = Session::new(name, rx, ServerCtx::new(config)?);
        session.params.rate_hz = session.ctx.config.tick_rate_hz;
        Ok(Offline {
            session,
            _inbox: tx,
        })
    }

    /// Validates and applies one command, as the server would for an editor.
    pub fn command(&mut self, msg: &pb::ClientMessage) -> ApiResult<Option<pb::Outcome>> {
        let cmd = api::validate(msg)?;
        self.session.apply(SERVER_CLIENT, cmd)
    }

    /// One tick (unless paused with no steps pending), then the tick's frame
    /// to the Rerun stream, if one is attached (waiting for room: offline,
    /// nothing is dropped).
    pub fn tick(&mut self) {
        let s = &mut self.session;
        if s.advance()
            && let Some(stream) = s.rerun_due()
        {
            stream.send(s.rerun_frame());
        }
    }

    pub fn attach_rerun(&mut self, stream: twill_rerun::Stream) {
        self.session.set_rerun(Some(stream));
    }

    /// Ends the Rerun stream, if any: everything logged, the file closed.
    pub fn finish_rerun(&mut self) -> Option<Arc<twill_rerun::Counters>> {
        let stream = self.session.rerun.take()?;
        let counters = stream.counters().clone();
        stream.finish();
        Some(counters)
    }

    pub fn tick_count(&self) -> u64 {
        self.session.tick
    }

    pub fn time_s(&self) -> f64 {
        self.session.time_s
    }

    /// The fabrics' solvers, by id.
    pub fn solvers(&self) -> impl Iterator<Item = (u32, &dyn Solver)> {
        self.session.fabrics.values().map(|f| (f.id, &*f.solver))
    }

    /// The tick's frame as a Rerun stream gets it.
    pub fn rerun_frame(&self) -> twill_rerun::Frame {
        self.session.rerun_frame()
    }
}

/// The `nth` session's share of a server-wide Rerun target: the next port
/// for `serve`, a file of its own for `save`.
fn nth_target(target: twill_rerun::Target, session: &str, nth: u32) -> twill_rerun::Target {
    use twill_rerun::Target;
    match target {
        Target::Serve { addr, memory_limit } => {
            let addr = match addr.parse::<std::net::SocketAddr>() {
                Ok(mut a) => {
                    a.set_port(a.port().saturating_add(nth as u16));
                    a.to_string()
                }
                Err(_) => addr,
            };
            Target::Serve { addr, memory_limit }
        }
        Target::Save { path } => {
            let text = path.to_string_lossy();
            let safe: String = session
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            if text.contains("{session}") {
                Target::Save {
                    path: text.replace("{session}", &safe).into(),
                }
            } else if nth == 0 {
                Target::Save { path }
            } else {
                Target::Save {
                    path: path.with_file_name(format!(
                        "{}-{safe}.rrd",
                        path.file_stem().unwrap_or_default().to_string_lossy()
                    )),
                }
            }
        }
        t => t,
    }
}

fn relabel(mut e: ApiError, field: &str) -> ApiError {
    if e.code == ErrorCode::NotFound {
        e.field = field.to_owned();
    }
    e
}

/// The draft after a region edit (see `DraftRegion` in the proto).
fn edit_region(
    old: &Draft,
    spec: &twill_sim::FabricSpec,
    s0: u32,
    t0: u32,
    width: u32,
    height: u32,
    warp_up: &[u8],
) -> ApiResult<Draft> {
    let (s0, t0, w, h) = (s0 as usize, t0 as usize, width as usize, height as usize);
    let mut draft = if s0 + w <= old.ends() && t0 + h <= old.picks() {
        old.clone()
    } else {
        let (m, n) = (spec.warp_count, spec.weft_count);
        if s0 + w > m || t0 + h > n {
            return Err(ApiError::range(
                "edit_weave.region",
                format!("region {w}×{h} at ({s0},{t0}) is outside the {m}×{n} fabric"),
            ));
        }
        let mut bits = Vec::with_capacity(m * n);
        for t in 0..n {
            for s in 0..m {
                bits.push(u8::from(old.get(s as i64, t as i64)));
            }
        }
        let mut d = Draft::custom(m, n, &bits)?;
        d.warp_colours = (0..m).map(|s| old.warp_colour(s)).collect();
        d.weft_colours = (0..n).map(|t| old.weft_colour(t)).collect();
        d
    };
    for j in 0..h {
        for i in 0..w {
            draft.set((s0 + i) as i64, (t0 + j) as i64, warp_up[j * w + i] != 0);
        }
    }
    Ok(draft)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_session_gets_its_own_share_of_a_server_wide_rerun_target() {
        use twill_rerun::Target;
        let serve = Target::Serve {
            addr: "127.0.0.1:9876".into(),
            memory_limit: "1GiB".into(),
        };
        assert_eq!(nth_target(serve.clone(), "demo", 0), serve);
        assert_eq!(
            nth_target(serve, "b", 2),
            Target::Serve {
                addr: "127.0.0.1:9878".into(),
                memory_limit: "1GiB".into()
            }
        );
        let save = Target::Save {
            path: "rec/twill.rrd".into(),
        };
        assert_eq!(nth_target(save.clone(), "demo", 0), save);
        assert_eq!(
            nth_target(save, "fit 2", 1),
            Target::Save {
                path: "rec/twill-fit_2.rrd".into()
            }
        );
        assert_eq!(
            nth_target(
                Target::Save {
                    path: "{session}.rrd".into()
                },
                "a/b",
                0
            ),
            Target::Save {
                path: "a_b.rrd".into()
            }
        );
    }
}
