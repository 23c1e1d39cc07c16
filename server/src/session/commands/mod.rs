//! Applying a validated command to the session: a short dispatch to one
//! file per command family. Each returns the outcome the `Ack` carries, or
//! refuses with nothing changed.

mod bodies;
mod clock;
mod contact;
mod fabrics;
mod links;
mod pins;
mod pose;
mod rerun;
mod scene;
mod subscribe;
mod weave;

use twill_proto::v1 as pb;

use crate::api::{ApiError, ApiResult, Command};
use crate::session::{ClientId, Session, SessionFabric};

use pb::ErrorCode;

/// A command's answer: the outcome its `Ack` carries, if any.
type Applied = ApiResult<Option<pb::Outcome>>;

impl Session {
    /// Applies `cmd` from `client` (refused for a viewer unless it only
    /// changes the viewer's own stream).
    pub(in crate::session) fn apply(&mut self, client: ClientId, cmd: Command) -> Applied {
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
        match cmd {
            Command::CreateFabric(c) => self.create_fabric(*c),
            Command::RemoveFabric(id) => self.remove_fabric(id),
            Command::Reset(which) => self.reset(which),
            Command::SetWind(w) => self.set_wind(w),
            Command::AddCollider(c) => self.add_collider(c),
            Command::MoveCollider(id, c) => self.move_collider(id, c),
            Command::RemoveCollider(id) => self.remove_collider(id),
            Command::Pin(p) => self.pin(p),
            Command::MovePin {
                fabric,
                pin,
                target,
            } => self.move_pin(fabric, pin, target),
            Command::Unpin { fabric, pins } => self.unpin(fabric, pins),
            Command::Cut { fabric, cut } => self.cut(fabric, &cut),
            Command::TearLinks { fabric, links } => self.set_links(fabric, &links, true),
            Command::Mend { fabric, links } => self.set_links(fabric, &links, false),
            Command::EditWeave { fabric, edit } => self.edit_weave(fabric, edit),
            Command::Pause => self.pause(),
            Command::Resume => self.resume(),
            Command::Step(n) => self.step_paused(n),
            Command::SetTickRate(rate) => self.set_tick_rate(rate),
            Command::Camera {
                eye,
                target,
                fov_y_rad,
            } => self.set_camera(client, eye, target, fov_y_rad),
            Command::Subscribe {
                fabrics,
                rate_hz,
                geometry,
                fit_map,
            } => self.subscribe(client, fabrics, rate_hz, geometry, fit_map),
            Command::Unsubscribe { fabrics } => self.unsubscribe(client, fabrics),
            Command::AttachRerun(attach) => self.attach_rerun(attach),
            Command::DetachRerun => self.detach_rerun(),
            Command::AddBody(upload) => self.upload_body(upload),
            Command::RemoveBody(name) => self.remove_body(name),
            Command::SetContact { fabric, contact } => self.set_contact(fabric, contact),
            Command::PoseBody(id, pose) => self.pose_body(id, pose),
        }
    }

    /// Fabric `id`, or a refusal naming `field`.
    fn fabric(&mut self, id: u32, field: &str) -> ApiResult<&mut SessionFabric> {
        self.fabrics.get_mut(&id).ok_or_else(|| {
            ApiError::not_found(field, format!("no fabric {id} in session {}", self.name))
        })
    }
}

/// An outcome for the `Ack`.
fn outcome(o: pb::Outcome) -> Applied {
    Ok(Some(o))
}
