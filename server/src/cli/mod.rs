//! The `twill` binary's offline commands (the server itself is the
//! library's [`twill_server::serve`]).
//!
//! - `bake.rs`: `twill bake`, a scenario run offline and recorded to `.rrd`;
//! - `bench.rs`: `twill bench`, solver, tessellation and Rerun benchmarks;
//!   `bench_contact.rs` its contact rows (`--contact`);
//! - `body.rs`: `twill body`, a body file read and built as a collider;
//! - `demo.rs`: `twill demo`, the demo fabric stepped headless;
//! - `drape.rs`: `twill drape`, a sewing pattern sewn onto a body offline;
//! - `export.rs`: `twill export`, a fabric or scenario to `.glb` / `.obj`;
//! - `lab.rs`: `twill lab`, the fabric lab's standard tests per preset;
//!   `lab_plot.rs` draws its results (`--plot`);
//! - `pattern.rs`: `twill pattern`, a sewing pattern's panels and stitches;
//! - `render.rs`: `twill render`, pictures of a swatch at each scale;
//! - `wif.rs`: `twill wif`, a WIF file's drawdown and warnings.

pub mod bake;
pub mod bench;
pub mod bench_contact;
pub mod body;
pub mod demo;
pub mod drape;
pub mod export;
pub mod lab;
pub mod lab_plot;
pub mod pattern;
pub mod render;
pub mod wif;
