//! `twill`: the woven-fabric simulation server.
//!
//! Today the binary runs the simulation core headless (`twill demo`, the
//! default) and its benchmark (`twill bench`); the WebSocket API, streaming
//! and the viewer arrive with the server issue.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod bench;
mod demo;
mod export;
mod render;

#[derive(Parser)]
#[command(name = "twill", version, about = "Woven-fabric simulation server (particle pair system)")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run the demo fabric (hanging plain-weave cotton in the wind) in real
    /// time and print its state once a second.
    Demo(demo::DemoArgs),
    /// Measure solver throughput: substeps and particle updates per second.
    Bench(bench::BenchArgs),
    /// Export a fabric tessellated at one scale as .glb or .obj.
    Export(export::ExportArgs),
    /// Draw a denim swatch at the panel, yarn and fiber scales to PNG files.
    Render(render::RenderArgs),
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command.unwrap_or(Command::Demo(demo::DemoArgs::default())) {
        Command::Demo(args) => demo::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Export(args) => export::run(args),
        Command::Render(args) => render::run(args),
    }
}
