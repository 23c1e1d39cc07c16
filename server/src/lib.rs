//! # twill-server
//!
//! The twill server: sessions that own fabrics and tick them at a fixed
//! rate on their own threads ([`session`]), the protobuf WebSocket API in
//! front of them ([`serve`], [`api`]), configuration ([`config`]) and
//! Prometheus metrics ([`metrics`]). The binary `twill` adds the offline
//! commands (bench, export, render).

pub mod api;
pub mod auth;
pub mod backend;
pub mod body;
pub mod body_skin;
pub mod bucket;
pub mod config;
pub mod context;
pub mod demo;
pub mod fault;
pub mod fit_out;
pub mod geometry;
pub mod gltf_out;
pub mod metrics;
pub mod priority;
pub mod scenario;
pub mod serve;
pub mod session;
pub mod store;
