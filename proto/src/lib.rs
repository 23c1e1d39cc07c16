//! # twill-proto
//!
//! The wire contract of the twill server, package `twill.v1`: the prost types
//! generated from `proto/twill/v1/twill.proto` (read that file: every message
//! and field is documented there, with units), and [`codec`], the particle
//! frame encoding that file specifies, shared by the server and every Rust
//! client.

pub mod codec;

/// Package `twill.v1`.
pub mod v1 {
    #![allow(clippy::all)]
    include!(concat!(env!("OUT_DIR"), "/twill.v1.rs"));
    #[cfg(feature = "json")]
    include!(concat!(env!("OUT_DIR"), "/twill.v1.serde.rs"));
}

/// The WebSocket path of a session's API.
pub fn ws_path(session: &str) -> String {
    format!("/v1/sessions/{session}/ws")
}
