//! The clients of a session: who they are, what they subscribe to, and
//! how the session writes to them (one client, everyone, the reaping of
//! clients whose control queue overflowed).

use std::collections::{BTreeSet, HashMap};
use std::sync::Arc;

use axum::body::Bytes;
use glam::Vec3;
use twill_proto::v1 as pb;

use crate::api::{self};

use super::*;

pub(super) struct Subscription {
    /// `None`: every fabric.
    pub(super) only: Option<BTreeSet<u32>>,
    pub(super) except: BTreeSet<u32>,
    pub(super) every: u32,
    pub(super) countdown: u32,
    /// Which Subscribe this is (a new one resends geometry topology).
    pub(super) epoch: u64,
    /// `Some`: tessellated geometry instead of particle frames.
    pub(super) geometry: Option<api::GeometrySub>,
    /// A garment's fit map after each of its particle frames.
    pub(super) fit_map: bool,
}

impl Subscription {
    pub(super) fn wants(&self, fabric: u32) -> bool {
        !self.except.contains(&fabric) && self.only.as_ref().is_none_or(|o| o.contains(&fabric))
    }
}

pub(super) struct Client {
    pub(super) name: String,
    pub(super) role: pb::Role,
    pub(super) control: ControlTx,
    pub(super) frames: Arc<FrameQueue>,
    pub(super) sub: Option<Subscription>,
    /// The keyframe id each fabric's deltas can be sent against.
    pub(super) base: HashMap<u32, u64>,
    pub(super) camera: Option<(Vec3, Vec3, f32)>,
    /// Its control queue overflowed or closed: removed at the end of the tick.
    pub(super) dead: bool,
}

impl Client {
    pub(super) fn info(&self, id: ClientId) -> pb::ClientInfo {
        pb::ClientInfo {
            client_id: id,
            name: self.name.clone(),
            role: self.role as i32,
        }
    }
}

impl Session {
    pub(super) fn close_all(&mut self, reason: &str) {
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
        // The fabrics' particle budgets go back as the session drops.
        self.ctx.metrics.sessions.dec();
    }

    /// Queues a control message for one client; a full or closed queue marks
    /// it dead.
    pub(super) fn send_to(&mut self, id: ClientId, bytes: Bytes) {
        if let Some(c) = self.clients.get_mut(&id)
            && c.control.try_send(Outgoing::Message(bytes)).is_err()
        {
            c.dead = true;
        }
    }

    pub(super) fn broadcast(&mut self, except: Option<ClientId>, bytes: Bytes) {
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

    pub(super) fn reap(&mut self) {
        let dead: Vec<ClientId> = self
            .clients
            .iter()
            .filter(|(_, c)| c.dead)
            .map(|(&id, _)| id)
            .collect();
        for id in dead {
            if let Some(c) = self.clients.remove(&id) {
                // Its queue is dropped unsent and its slot freed now.
                self.ctx.metrics.clients_too_slow.inc();
                c.control.kill(format!(
                    "client too slow: its control queue passed {} messages or {} bytes",
                    self.ctx.config.limits.control_queue,
                    self.ctx.config.limits.control_queue_bytes
                ));
                self.announce_left(id, c);
            }
        }
    }

    pub(super) fn announce_left(&mut self, id: ClientId, c: Client) {
        let ev = pb::Event {
            client_id: id,
            client_name: c.name.clone(),
            tick: self.tick,
            what: Some(pb::event::What::Left(c.info(id))),
            outcome: None,
        };
        self.broadcast(None, encode(pb::server_message::Body::Event(ev)));
    }

    pub(super) fn welcome(&self, id: ClientId, role: pb::Role) -> pb::Welcome {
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
            fabrics: self.fabrics.values().map(SessionFabric::info).collect(),
            clients: self.clients.iter().map(|(&id, c)| c.info(id)).collect(),
            limits: Some(pb::Limits {
                max_message_bytes: l.max_message_bytes,
                max_particles_per_session: l.max_particles_per_session,
                max_particles_per_server: l.max_particles_per_server,
                commands_per_second: l.commands_per_second,
                command_burst: l.command_burst,
                max_clients_per_session: l.max_clients_per_session,
                max_fabrics_per_session: l.max_fabrics_per_session,
                max_pins_per_fabric: l.max_pins_per_fabric,
                max_colliders_per_session: l.max_colliders_per_session,
                max_draft_cells: l.max_draft_cells,
                idle_timeout_s: l.idle_timeout_s,
                max_body_bytes: l.max_body_bytes,
                max_bodies_per_session: l.max_bodies_per_session,
            }),
            server_version: env!("CARGO_PKG_VERSION").to_owned(),
            bodies: (self.bodies.values())
                .map(|b| api::body_info(b, self.skins.get(&b.name).map(|s| &**s)))
                .collect(),
        }
    }

    pub(super) fn collider_states(&self) -> Vec<pb::ColliderState> {
        self.collider_ids
            .iter()
            .zip(&self.scene.colliders)
            .map(|(&id, c)| pb::ColliderState {
                collider_id: id,
                collider: Some(api::collider_to_proto(c)),
                pose: self.pose_tag(id),
            })
            .collect()
    }
}
