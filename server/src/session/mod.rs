//! A session: fabrics, the scene they share, and the clients watching them,
//! ticked at a fixed rate on the session's own thread (docs/model.md, "The
//! server").
//!
//! The tick ([`Session::run`]), in order:
//! - ingest (`inbox.rs`): what connections sent, joins, leaves and commands;
//! - apply (`commands/`): each command validated against the session,
//!   stamped with the tick it takes effect on, journaled (`persist.rs`),
//!   acked or refused, and told to the others as an `Event`;
//! - step ([`Session::step`]): every fabric's solver, unless paused;
//! - publish (`publish.rs`): one immutable frame per fabric, shared by all
//!   subscribers, and geometry jobs for the geometry worker
//!   (`geometry_worker.rs`);
//! - record (`rerun.rs`): the tick's owned copy to the Rerun stream;
//! - reap (`clients.rs`): clients whose control queue overflowed.
//!
//! Connection tasks never touch simulation state: they put [`Inbound`]
//! messages into the session's channel and take bytes out of their client's
//! two queues (`queues.rs`). The control queue (acks, errors, events, link
//! edits) is ordered and never drops; the frame queue is short and drops its
//! oldest frame when full, so a slow client only ever loses frames.

mod budget;
mod clients;
mod commands;
mod fabric;
mod failure;
mod fit;
mod geometry_worker;
mod handle;
mod inbox;
mod offline;
mod persist;
mod publish;
mod queues;
mod rerun;

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use twill_proto::v1 as pb;
use twill_sim::{Motion, Scene, Shape, SimParams};

use crate::store::Store;

pub use crate::context::ServerCtx;
pub use handle::SessionHandle;
pub use offline::Offline;
pub use queues::{
    ClientLink, ControlRx, ControlTx, FrameQueue, Inbound, Outgoing, Reply, control_queue,
};

use crate::api::{encode, link_indices, pin_which, vec3_to_proto};
use budget::ParticleBudget;
use clients::Client;
use fabric::SessionFabric;
use fabric::particle_count;
use geometry_worker::{GeometryJob, geometry_worker};
use queues::QueuedFrame;

pub type ClientId = u32;

/// The id of the server itself as a command's author (setup commands).
pub const SERVER_CLIENT: ClientId = 0;

struct Session {
    name: String,
    geometry_tx: std::sync::mpsc::SyncSender<GeometryJob>,
    next_epoch: u64,
    tokens: (String, String),
    store: Option<Store>,
    /// Whether the last save succeeded.
    save_ok: bool,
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
    /// Colliders moved since the last tick, by id: the shape each had when
    /// that tick ended. The next tick moves them from there
    /// (`scene.motions`), so friction carries what rests on them.
    moved_from: BTreeMap<u32, Shape>,
    /// Bodies colliders may name (`ColliderSpec::Body`), by name.
    bodies: BTreeMap<String, Arc<twill_sim::Body>>,
    /// The skins of the bodies that have one (`PoseBody.joints`), by name.
    skins: BTreeMap<String, Arc<twill_sim::body::Skin>>,
    /// Posed body colliders' vertices, by collider id (`PoseBody`).
    poses: BTreeMap<u32, Arc<[glam::Vec3]>>,
    /// Colliders posed since the last tick: the vertices each had when
    /// that tick ended (`moved_from`'s kin).
    posed_from: BTreeMap<u32, Arc<[glam::Vec3]>>,
    /// A copy of `bodies` the HTTP side reads (`GET …/bodies/{name}`).
    bodies_out: SharedBodies,
    /// Each posed collider's pose tag (`ColliderState.pose`).
    pose_tags: BTreeMap<u32, u32>,
    /// A copy of `poses` the HTTP side reads (`GET …/colliders/{id}/pose`).
    poses_out: SharedPoses,
    next_collider: u32,
    fabrics: BTreeMap<u32, SessionFabric>,
    next_fabric: u32,
    clients: BTreeMap<ClientId, Client>,
    /// Simulated seconds (ticks at the rates they ran at).
    time_s: f64,
    /// Wall time of the last tick's stepping, ms.
    step_ms: f32,
    rerun: Option<twill_rerun::Stream>,
    /// Bytes of commands sent and not yet taken (`limits.inbox_bytes`).
    inbox: Arc<std::sync::atomic::AtomicUsize>,
    /// What cuts may still spend, in links (`limits.cut_links_per_second`,
    /// up to two seconds' worth).
    cut_budget: crate::bucket::Bucket,
    /// Cleared when the session thread stops after a failure.
    alive: Arc<std::sync::atomic::AtomicBool>,
}

/// A session's bodies by name, as the HTTP side sees them.
pub type SharedBodies = Arc<std::sync::Mutex<BTreeMap<String, Arc<twill_sim::Body>>>>;
/// Posed colliders' vertices and pose tags, by collider id.
pub type SharedPoses = Arc<std::sync::Mutex<BTreeMap<u32, (u32, Arc<[glam::Vec3]>)>>>;

impl Session {
    fn new(name: &str, rx: Receiver<Inbound>, ctx: Arc<ServerCtx>) -> Session {
        let params = SimParams {
            rate_hz: ctx.config.tick_rate_hz,
            ..SimParams::for_method(ctx.config.solver)
        };
        let (geometry_tx, geometry_rx) = std::sync::mpsc::sync_channel(1);
        let cut_rate = ctx.config.limits.cut_links_per_second as f64;
        let cut_budget = crate::bucket::Bucket::new(cut_rate, 2.0 * cut_rate);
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
            save_ok: true,
            rx,
            ctx,
            tick: 0,
            rounds: 0,
            params,
            paused: false,
            steps_pending: 0,
            scene: Scene::default(),
            collider_ids: Vec::new(),
            moved_from: BTreeMap::new(),
            bodies: BTreeMap::new(),
            skins: BTreeMap::new(),
            poses: BTreeMap::new(),
            posed_from: BTreeMap::new(),
            bodies_out: SharedBodies::default(),
            pose_tags: BTreeMap::new(),
            poses_out: SharedPoses::default(),
            next_collider: 1,
            fabrics: BTreeMap::new(),
            next_fabric: 1,
            clients: BTreeMap::new(),
            time_s: 0.0,
            step_ms: 0.0,
            rerun: None,
            inbox: Arc::default(),
            cut_budget,
            alive: Arc::new(std::sync::atomic::AtomicBool::new(true)),
        }
    }

    /// Steps, unless paused with no steps pending; whether it stepped.
    fn advance(&mut self) -> bool {
        if self.paused && self.steps_pending == 0 {
            // No time passes: a collider moved (or posed) meanwhile jumps.
            self.moved_from.clear();
            self.posed_from.clear();
            return false;
        }
        self.steps_pending = self.steps_pending.saturating_sub(1);
        self.step();
        true
    }

    /// The session thread: waits for each tick, then runs it
    /// ([`Session::tick_once`]), at a fixed rate until shutdown.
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
            if !self.gather(next, &mut inbox) {
                return;
            }
            let start = Instant::now();
            if let Some(prev) = last_start {
                self.ctx
                    .metrics
                    .tick_interval
                    .observe((start - prev).as_secs_f64());
            }
            last_start = Some(start);

            // A bug in a command or a solver (a panic) stops this session
            // alone: its clients hear why, and a saved session comes back
            // from its last good state on the next connection.
            let ticked = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                self.tick_once(&mut inbox)
            }));
            if let Err(panic) = ticked {
                self.fail(&failure::panic_message(&*panic), std::mem::take(&mut inbox));
                return;
            }
            if let Some(why) = self.device_lost() {
                self.fail(&why, std::mem::take(&mut inbox));
                return;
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
            next = next_tick(next, period, realtime && work > period);
        }
    }

    /// Gathers what arrives into `inbox` until the tick at `next` is due;
    /// false when every sender is gone.
    fn gather(&mut self, next: Instant, inbox: &mut Vec<Inbound>) -> bool {
        loop {
            let now = Instant::now();
            if now >= next {
                break;
            }
            match self.rx.recv_timeout(next - now) {
                Ok(m) => inbox.push(m),
                Err(RecvTimeoutError::Timeout) => break,
                Err(RecvTimeoutError::Disconnected) => return false,
            }
        }
        while let Ok(m) = self.rx.try_recv() {
            inbox.push(m);
        }
        true
    }

    /// One tick, stage by stage:
    /// 1. ingest and apply what arrived (`inbox.rs`, `commands/`);
    /// 2. step every fabric, unless paused;
    /// 3. publish frames to the subscribers due one;
    /// 4. record the tick to the Rerun stream, if it stepped;
    /// 5. reap clients whose control queue overflowed;
    /// 6. snapshot, when the snapshot interval has passed or the journal
    ///    is past `journal_snapshot_bytes`.
    fn tick_once(&mut self, inbox: &mut Vec<Inbound>) {
        for m in inbox.drain(..) {
            self.handle(m);
        }
        let stepped = self.advance();
        self.publish();
        // A paused session has nothing new for the recording.
        if stepped {
            self.record();
            self.bound_recording();
        }
        self.reap();
        if let Some(store) = &self.store {
            let config = &self.ctx.config;
            let since = self.last_save.elapsed().as_secs_f32();
            // A journal past its size snapshots now; after a failed save
            // (a full disk), not again within a second.
            let full = store.journal_bytes() >= config.journal_snapshot_bytes
                && (self.save_ok || since >= 1.0);
            if since >= config.snapshot_interval_s || full {
                self.save();
            }
        }
    }

    /// The particles the session's fabrics hold.
    fn particles(&self) -> u64 {
        self.fabrics.values().map(|f| f.budget.count()).sum()
    }

    fn step(&mut self) {
        self.tick += 1;
        self.time_s += self.params.tick_s() as f64;
        let t_step = Instant::now();
        let mut edits = Vec::new();
        if !self.moved_from.is_empty() {
            self.scene.motions = self
                .collider_ids
                .iter()
                .zip(&self.scene.colliders)
                .map(|(id, c)| Motion::between(self.moved_from.get(id)?, &c.shape))
                .collect();
            self.moved_from.clear();
        }
        self.scene.poses = self.take_poses();
        self.share_surfaces();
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
        self.scene.motions.clear();
        self.step_ms = t_step.elapsed().as_secs_f32() * 1e3;
        for (id, torn, reset) in edits {
            // Stamped with the tick that tore them.
            self.link_edits(id, self.tick, &torn, &[], reset);
        }
    }
}

/// When the tick after one due at `due` is: one period later, at a fixed
/// rate. A late tick is followed at once by the next, but never by a burst:
/// at most one tick's lag is made up. At real-time priority a session that
/// cannot keep its period would hold the CPUs (up to the kernel's throttle)
/// and starve the API that could pause it: after an overrun
/// (`idle_after_overrun`), it idles a while.
fn next_tick(due: Instant, period: Duration, idle_after_overrun: bool) -> Instant {
    let mut next = due + period;
    let now = Instant::now();
    if next + period < now {
        next = now;
    }
    if idle_after_overrun {
        next = next.max(now + period.mul_f32(crate::priority::OVERRUN_IDLE));
    }
    next
}
