//! The per-session geometry worker: tessellation and geometry frames off
//! the session thread.

use std::collections::{BTreeSet, HashMap};
use std::sync::Arc;
use std::sync::mpsc::Receiver;
use std::time::Instant;

use glam::Vec3;
use twill_sim::Draft;
use twill_sim::tessellate::Tessellation;

use crate::api::{self};

use super::*;

/// One fabric's geometry to tessellate for some clients, handed from the
/// session thread to its geometry worker (an owned copy of the state).
pub(super) struct GeometryJob {
    pub(super) fabric: u32,
    pub(super) tick: u64,
    pub(super) topology: u64,
    pub(super) particles: twill_sim::Particles,
    pub(super) connectivity: twill_sim::Connectivity,
    pub(super) draft: Draft,
    pub(super) spacing_m: (f32, f32),
    pub(super) yarn_diameter_m: f32,
    pub(super) clients: Vec<GeometryClient>,
}

/// A geometry subscriber as the worker needs it.
pub(super) struct GeometryClient {
    pub(super) id: ClientId,
    /// Its subscription's epoch: a new Subscribe resends the topology.
    pub(super) epoch: u64,
    pub(super) eye: Option<Vec3>,
    pub(super) sub: api::GeometrySub,
    pub(super) frames: Arc<FrameQueue>,
}

/// Tessellations a geometry worker keeps beyond those in use, to rebuild
/// instead of allocating anew when a plan changes.
pub(super) const SPARE_TESSELLATIONS: usize = 2;

/// A fabric absent from this many geometry jobs in a row loses its kept
/// tessellations (a few seconds at 60 Hz with a handful of fabrics).
pub(super) const FORGET_AFTER_JOBS: u64 = 600;

/// Tessellation runs here, off the session thread, so a geometry client
/// never delays the tick: the session hands over one job at a time and, while
/// the worker is busy, skips (and counts) geometry frames.
pub(super) fn geometry_worker(rx: Receiver<GeometryJob>, ctx: Arc<ServerCtx>) {
    let mut worker = Worker {
        ctx,
        sent: HashMap::new(),
        kept: HashMap::new(),
        spare: Vec::new(),
        last_job: HashMap::new(),
        jobs: 0,
    };
    while let Ok(job) = rx.recv() {
        worker.run(&job);
    }
}

/// What the worker keeps from job to job.
struct Worker {
    ctx: Arc<ServerCtx>,
    /// (client, fabric) → (subscription epoch, topology sent).
    sent: HashMap<(ClientId, u32), (u64, u64)>,
    /// (fabric, topology) → its tessellation, kept from job to job so that
    /// a frame of an unchanged plan only refreshes positions and normals.
    kept: HashMap<(u32, u64), Tessellation>,
    spare: Vec<Tessellation>,
    /// Fabric → the job that last named it, to forget fabrics no one
    /// subscribes to any more (or that were removed).
    last_job: HashMap<u32, u64>,
    jobs: u64,
}

impl Worker {
    /// One job: every client's frame, then the tessellations and clients
    /// this fabric no longer needs are let go.
    fn run(&mut self, job: &GeometryJob) {
        self.jobs += 1;
        let jobs = self.jobs;
        self.last_job.insert(job.fabric, jobs);
        self.last_job
            .retain(|_, &mut j| jobs - j < FORGET_AFTER_JOBS);
        let last_job = &self.last_job;
        self.kept.retain(|(f, _), _| last_job.contains_key(f));
        let fabric = twill_sim::tessellate::FabricView {
            particles: &job.particles,
            connectivity: &job.connectivity,
            draft: &job.draft,
            spacing_m: job.spacing_m,
            yarn_diameter_m: job.yarn_diameter_m,
        };
        // Clients with the same plan (and, for ribbons, the same eye) share
        // one encoding.
        let mut cache: HashMap<(u64, Option<[u32; 3]>), crate::geometry::Encoded> = HashMap::new();
        let mut used = BTreeSet::new();
        for client in &job.clients {
            let topology = self.serve(job, &fabric, client, &mut cache);
            used.insert(topology);
        }
        self.let_go(job, &used);
    }

    /// One client's frame: its plan's tessellation brought up to date (or
    /// built), encoded (once per plan), with the topology if the client
    /// lacks it. Returns the plan's topology id.
    fn serve(
        &mut self,
        job: &GeometryJob,
        fabric: &twill_sim::tessellate::FabricView,
        client: &GeometryClient,
        cache: &mut HashMap<(u64, Option<[u32; 3]>), crate::geometry::Encoded>,
    ) -> u64 {
        let GeometryClient {
            id,
            epoch,
            eye,
            sub,
            frames,
        } = client;
        let (patches, options) = crate::geometry::plan(fabric, *eye, sub);
        let topology = crate::geometry::topology_id(&patches, sub.ribbons, job.topology);
        // Ribbons face the eye, so their positions depend on it.
        let key = (
            topology,
            sub.ribbons
                .then(|| eye.unwrap_or_default().to_array().map(f32::to_bits)),
        );
        let t0 = Instant::now();
        let kept_key = (job.fabric, topology);
        if let Some(t) = self.kept.get_mut(&kept_key) {
            if !cache.contains_key(&key) {
                t.update(fabric, &patches, &options);
            }
        } else {
            // A new plan (an LOD switch, a tear): rebuild a spare one so
            // its buffers' memory is reused.
            let t = match self.spare.pop() {
                Some(mut t) => {
                    t.rebuild(fabric, &patches, &options);
                    t
                }
                None => Tessellation::new(fabric, &patches, &options),
            };
            self.kept.insert(kept_key, t);
        }
        let tessellation = &self.kept[&kept_key];
        let level = self.ctx.config.frame_compression_level;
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
        let metrics = &self.ctx.metrics;
        metrics.frame_encode.observe(t0.elapsed().as_secs_f64());
        let first = self.sent.get(&(*id, job.fabric)) != Some(&(*epoch, topology));
        let bytes = if first {
            encoded.with_topology(tessellation.geometry())
        } else {
            encoded.without_topology.clone()
        };
        if first {
            self.sent.insert((*id, job.fabric), (*epoch, topology));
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
                && self.sent.get(&(*id, lost.fabric)) == Some(&(*epoch, t))
            {
                self.sent.remove(&(*id, lost.fabric));
            }
        }
        topology
    }

    /// Keeps only the tessellations this fabric's clients use now (a few
    /// others stay as spares for the next new plan), and forgets clients
    /// that no longer subscribe to it.
    fn let_go(&mut self, job: &GeometryJob, used: &BTreeSet<u64>) {
        let stale: Vec<(u32, u64)> = self
            .kept
            .keys()
            .filter(|&&(f, t)| f == job.fabric && !used.contains(&t))
            .copied()
            .collect();
        for k in stale {
            if let Some(t) = self.kept.remove(&k)
                && self.spare.len() < SPARE_TESSELLATIONS
            {
                self.spare.push(t);
            }
        }
        let live: BTreeSet<ClientId> = job.clients.iter().map(|c| c.id).collect();
        self.sent
            .retain(|(c, f), _| *f != job.fabric || live.contains(c));
    }
}
