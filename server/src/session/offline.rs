//! [`Offline`]: a session with no thread and no clients, for scenarios.

use std::sync::Arc;
use std::sync::mpsc::{Sender, channel};

use twill_proto::v1 as pb;
use twill_sim::Solver;

use crate::api::{self, ApiResult};

use super::*;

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
            stream.send(s.rerun_record());
        }
    }

    /// A body the commands may place by name (with its skin, for
    /// `PoseBody.joints`).
    pub fn add_body(
        &mut self,
        body: twill_sim::Body,
        skin: Option<twill_sim::body::Skin>,
    ) -> ApiResult<()> {
        self.session
            .add_skinned_body(Arc::new(body), skin.map(Arc::new))
    }

    /// The mesh colliders standing now: the body, its mesh as posed now
    /// (`PoseBody`; its own where it is not posed), its placement.
    pub fn bodies(
        &self,
    ) -> Vec<(
        Arc<twill_sim::Body>,
        twill_sim::body::BodyMesh,
        glam::Vec3,
        glam::Quat,
    )> {
        let s = &self.session;
        (s.collider_ids.iter().zip(&s.scene.colliders))
            .filter_map(|(id, c)| match &c.shape {
                twill_sim::Shape::Mesh {
                    body,
                    translation,
                    rotation,
                } => {
                    let mut mesh = body.mesh().clone();
                    if let Some(p) = s.poses.get(id) {
                        mesh.positions = p.to_vec();
                    }
                    Some((body.clone(), mesh, *translation, *rotation))
                }
                _ => None,
            })
            .collect()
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
    pub fn rerun_record(&self) -> twill_rerun::TickRecord {
        self.session.rerun_record()
    }
}
