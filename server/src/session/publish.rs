//! The publishing stage of the tick: per fabric, one keyframe or delta
//! coded once and shared by every subscriber due a frame, and geometry jobs
//! for the geometry worker.
//!
//! A delta is coded against the fabric's current keyframe, unless a new
//! keyframe is due: `keyframe_interval_ticks` after the last, or as soon as
//! a delta codes larger than its keyframe. Each viewer gets each keyframe
//! once, so a delta that saves nothing is not worth sending again and
//! again: a fabric that moves at the scale of the weave (the demo curtain in
//! its gusts) is then sent as keyframes, one at rest as small deltas.

use std::time::Instant;

use axum::body::Bytes;
use twill_proto::codec::{self, Grid};
use twill_proto::v1 as pb;

use super::fabric::Keyframe;
use super::geometry_worker::GeometryClient;
use super::queues::QueuedFrame;
use super::{ClientId, GeometryJob, Session, SessionFabric};
use crate::api::{self, encode, vec3_to_proto};

/// What every particle frame of a tick carries besides a fabric's own data.
struct TickFrameCommon {
    tick: u64,
    time_s: f64,
    colliders: Vec<pb::ColliderState>,
    wind: pb::Wind,
}

impl Session {
    /// Publishes this tick's frames to every subscriber due one.
    pub(super) fn publish(&mut self) {
        self.rounds += 1;
        let due = self.due_clients();
        if due.is_empty() {
            return;
        }
        let common = TickFrameCommon {
            tick: self.tick,
            time_s: self.tick as f64 / self.params.rate_hz as f64,
            colliders: self.collider_states(),
            wind: api::wind_to_proto(&self.scene.wind),
        };
        let ids: Vec<u32> = self.fabrics.keys().copied().collect();
        for id in ids {
            let (particles, geometry) = self.wanting(id, &due);
            if !geometry.is_empty() {
                self.send_geometry_job(id, &geometry);
            }
            if !particles.is_empty() {
                self.publish_particles(id, &particles, &common);
                self.publish_fit(id, &particles);
            }
        }
    }

    /// The clients due a frame this tick (counting down the others).
    fn due_clients(&mut self) -> Vec<ClientId> {
        let mut due = Vec::new();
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
        due
    }

    /// Of the `due` clients, those that want fabric `id`'s particle frames
    /// and those that want its geometry.
    fn wanting(&self, id: u32, due: &[ClientId]) -> (Vec<ClientId>, Vec<ClientId>) {
        let wants = |c: &ClientId, geometry: bool| {
            self.clients[c]
                .sub
                .as_ref()
                .is_some_and(|s| s.wants(id) && s.geometry.is_some() == geometry)
        };
        (
            due.iter().copied().filter(|c| wants(c, false)).collect(),
            due.iter().copied().filter(|c| wants(c, true)).collect(),
        )
    }

    /// Hands fabric `id`'s state to the geometry worker for `clients`, or
    /// counts their frames dropped while the worker is busy.
    fn send_geometry_job(&self, id: u32, clients: &[ClientId]) {
        let f = &self.fabrics[&id];
        let particles = f.solver.particles();
        if !particles.is_finite() {
            return;
        }
        let spec = f.solver.spec();
        let geometry_clients = clients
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
            clients: geometry_clients,
        };
        if self.geometry_tx.try_send(job).is_err() {
            // The worker is still on an earlier frame.
            self.ctx.metrics.frames_dropped.inc_by(clients.len() as u64);
        }
    }

    /// Codes fabric `id`'s particle frame (a new keyframe, or a delta
    /// against the current one) and queues it for `clients`.
    fn publish_particles(&mut self, id: u32, clients: &[ClientId], common: &TickFrameCommon) {
        let level = self.ctx.config.frame_compression_level;
        let interval = self.ctx.config.keyframe_interval_ticks as u64;
        let rounds = self.rounds;
        let encode_start = Instant::now();
        // The coding runs its planes in parallel: on the tick pool, so that
        // under real-time ticks it keeps their priority.
        let pool = &self.ctx.tick_pool;
        let f = self.fabrics.get_mut(&id).expect("listed fabric");
        let points = f.points();
        let (point_count, row) = (f.solver.spec().pair_count(), f.solver.spec().warp_count);
        let stale = f
            .keyframe
            .as_ref()
            .is_none_or(|k| k.outgrown || rounds.saturating_sub(k.made_round) >= interval);
        // The keyframe to code a delta against, and the points quantized in
        // its grid (none if they left its box).
        let base = f
            .keyframe
            .as_ref()
            .filter(|_| !stale)
            .and_then(|k| Some((k, k.grid.quantize(&points)?)));
        let delta = match base {
            Some((k, q)) => {
                let data = pool.install(|| codec::encode_delta(&q, &k.q, point_count, row, level));
                let outgrown = data.len() > k.data_len;
                let bytes = particle_frame(f, common, pb::FrameKind::Delta, k.id, &k.grid, data);
                if outgrown && let Some(k) = f.keyframe.as_mut() {
                    k.outgrown = true;
                }
                Some(bytes)
            }
            None => {
                let grid = Grid::around(&points, 0.05);
                // Not finite: the solver rolls back next tick; send nothing now.
                let Some(q) = grid.quantize(&points) else {
                    return;
                };
                let id = f.next_keyframe;
                f.next_keyframe += 1;
                let data = pool.install(|| codec::encode_key(&q, point_count, row, level));
                let data_len = data.len();
                let bytes = particle_frame(f, common, pb::FrameKind::Key, id, &grid, data);
                f.keyframe = Some(Keyframe {
                    id,
                    made_round: rounds,
                    grid,
                    q,
                    bytes,
                    data_len,
                    outgrown: false,
                });
                None
            }
        };
        self.ctx
            .metrics
            .frame_encode
            .observe(encode_start.elapsed().as_secs_f64());
        self.queue_particle_frames(id, clients, delta);
    }

    /// Queues the keyframe (for clients that lack it) and the delta, if
    /// any, for `clients`. A keyframe pushed out of a full queue makes the
    /// next frame a keyframe for that client.
    fn queue_particle_frames(&mut self, fabric: u32, clients: &[ClientId], delta: Option<Bytes>) {
        let metrics = &self.ctx.metrics;
        let f = &self.fabrics[&fabric];
        let key = f.keyframe.as_ref().expect("a keyframe exists here");
        for id in clients {
            let c = self.clients.get_mut(id).expect("due clients exist");
            let mut queued = Vec::with_capacity(2);
            if c.base.get(&fabric) != Some(&key.id) {
                queued.push(QueuedFrame {
                    fabric,
                    key: Some(key.id),
                    topology: None,
                    bytes: key.bytes.clone(),
                });
                c.base.insert(fabric, key.id);
            }
            if let Some(d) = &delta {
                queued.push(QueuedFrame {
                    fabric,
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

/// One particle frame of `f` as the wire carries it.
fn particle_frame(
    f: &SessionFabric,
    common: &TickFrameCommon,
    kind: pb::FrameKind,
    key_id: u64,
    grid: &Grid,
    data: Vec<u8>,
) -> Bytes {
    let spec = f.solver.spec();
    encode(pb::server_message::Body::Frame(pb::Frame {
        fabric_id: f.id,
        tick: common.tick,
        time_s: common.time_s,
        kind: kind as i32,
        key_id,
        grid_min: Some(vec3_to_proto(grid.min.into())),
        grid_max: Some(vec3_to_proto(grid.max.into())),
        point_count: spec.pair_count() as u32,
        particles_per_point: f.solver.model().species() as u32,
        predictor: codec::PREDICTOR,
        data,
        pins: f.pins(),
        colliders: common.colliders.clone(),
        stats: Some(f.stats),
        wind: Some(common.wind),
        row_length: spec.warp_count as u32,
    }))
}
