//! The edge of the wire: `twill.v1` messages in, validated [`Command`]s out,
//! and the errors that answer what could not be read. Everything here is
//! pure and checks only what needs no session state (types, enums, finite
//! numbers, ranges); the session checks ids and indices against its fabrics.
//! The conversions from the simulation's types back to the wire's are here
//! too (`convert.rs`), so one module knows both sides.
//!
//! - `error.rs`: [`ApiError`], naming the field of every refusal;
//! - `command.rs`: [`Command`] and its parts;
//! - `validate.rs`: [`validate`], one message to one command;
//! - `fields.rs`, `fabric.rs`, `scene.rs`, `body.rs`: the readers it uses
//!   (`body.rs` reads and grids an uploaded body: the one costly check;
//!   `contact.rs` reads contact settings);
//! - `convert.rs`: simulation → wire.

mod body;
mod command;
mod contact;
mod convert;
mod error;
mod fabric;
mod fields;
mod garment;
mod pose;
mod scene;
#[cfg(test)]
mod tests;
mod validate;

use prost::Message;
use twill_proto::v1 as pb;

pub use body::{BODY_CELL_RANGE, body_info, body_name, without_body_data};
pub use command::{
    BodyUpload, ColliderSpec, Command, CreateCmd, GeometrySub, LinkIndices, PinCmd, RerunAttach,
    RerunWhere, WeaveEdit, viewer_may_send,
};
pub use contact::{ContactSpec, contact, contact_to_proto};
pub use convert::{
    collider_to_proto, draft_to_proto, encode, link_indices, links_from_indices, pin_which,
    vec3_to_proto, wind_to_proto,
};
pub use error::{ApiError, ApiResult};
pub use fabric::{draft_from_proto, weave, weave_read};
pub use garment::{GARMENT_SPACING_M, garment_info};
pub use pose::{MAX_POSE_VERTICES, PoseSpec, encode_vertices, vertex_bytes};
pub use scene::{collider, collider_spec, wind};
pub use validate::{MAX_VERTEX_BUDGET, validate};

use fabric::create;
use fields::{count, edge, known, name, number, point, quat, vec3};

use pb::ErrorCode;

/// Coordinates beyond this (m) are refused (see [`twill_sim::MAX_COORDINATE_M`]).
pub use twill_sim::MAX_COORDINATE_M;

/// Most fabric-name and client-name characters.
pub const MAX_NAME_CHARS: usize = 64;

/// Most ticks one `Step` advances.
pub const MAX_STEP_TICKS: u32 = 600;

/// Tick rates a session accepts, Hz.
pub const TICK_RATE_RANGE: std::ops::RangeInclusive<f32> = 1.0..=240.0;

/// Largest WIF text, bytes.
pub const MAX_WIF_BYTES: usize = 1 << 20;

/// Decodes one binary WebSocket message.
pub fn decode(bytes: &[u8]) -> ApiResult<pb::ClientMessage> {
    pb::ClientMessage::decode(bytes).map_err(|e| {
        ApiError::new(
            ErrorCode::Malformed,
            "",
            format!("not a twill.v1.ClientMessage: {e}"),
        )
    })
}
