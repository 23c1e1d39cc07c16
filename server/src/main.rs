//! `twill`: the woven-fabric simulation server.
//!
//! `twill` (or `twill serve`) runs the server with its demo session; the
//! other subcommands work offline on the simulation core.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod cli;

use cli::{bake, bench, body, demo, drape, export, lab, pattern, render, wif};

#[derive(Parser)]
#[command(
    name = "twill",
    version,
    about = "Woven-fabric simulation server (particle pair system)"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run the server (the default): the demo session and the WebSocket API.
    Serve(Box<twill_server::config::ServeArgs>),
    /// Run the demo fabric (hanging plain-weave cotton in the wind) in real
    /// time and print its state once a second.
    Demo(demo::DemoArgs),
    /// Measure solver throughput: substeps and particle updates per second.
    Bench(bench::BenchArgs),
    /// Run the fabric lab's standard textile tests (cantilever bending,
    /// strip tensile) on the presets: measured against each one's target.
    Lab(lab::LabArgs),
    /// Export a fabric tessellated at one scale as .glb or .obj.
    Export(export::ExportArgs),
    /// Run a scenario file offline as fast as it can and record it for the
    /// Rerun viewer (.rrd), optionally with the last frame as .glb.
    Bake(bake::BakeArgs),
    /// Draw a denim swatch at the panel, yarn and fiber scales to PNG files.
    Render(render::RenderArgs),
    /// Read a sewing pattern (GarmentCode JSON) as the server would: its
    /// panels, their areas and placements, its stitches.
    Pattern(pattern::PatternArgs),
    /// Sew a sewing pattern (GarmentCode JSON) onto a body and settle it
    /// offline: the fit figures, and the draped garment as `.glb`.
    Drape(drape::DrapeArgs),
    /// Read a WIF file as the server would: its drawdown, how its picks
    /// are driven, and each liberty it takes with the format.
    Wif(wif::WifArgs),
    /// Read a body mesh (GLB/OBJ) as the server would, repair it and build
    /// its collider; or write twill's own mannequin.
    Body(body::BodyArgs),
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli
        .command
        .unwrap_or_else(|| Command::Serve(Box::new(ServeOnly::parse_from(["twill"]).args)))
    {
        Command::Serve(args) => serve(*args),
        Command::Demo(args) => demo::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Export(args) => export::run(args),
        Command::Lab(args) => lab::run(args),
        Command::Render(args) => render::run(args),
        Command::Bake(args) => bake::run(args),
        Command::Wif(args) => wif::run(args),
        Command::Pattern(args) => pattern::run(args),
        Command::Drape(args) => drape::run(args),
        Command::Body(args) => body::run(args),
    }
}

#[derive(Parser)]
struct ServeOnly {
    #[command(flatten)]
    args: twill_server::config::ServeArgs,
}

fn serve(args: twill_server::config::ServeArgs) -> Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("TWILL_LOG")
                .unwrap_or_else(|_| "info".into()),
        )
        .init();
    let config = args.resolve()?;
    // A write past the file-size limit (RLIMIT_FSIZE) raises SIGXFSZ, which
    // kills the process by default. Ignored, the write fails with EFBIG,
    // and a journaled edit is refused like on a full disk.
    // SAFETY: setting a signal's disposition to SIG_IGN at start-up, before
    // any other thread exists, is async-signal-safe and races with nothing.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    // Every log line names this instance (several run behind one gateway).
    let _instance = tracing::info_span!("twill", instance = %config.instance_id).entered();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("twill-io")
        .build()?;
    runtime.block_on(async move {
        let running = twill_server::serve::start(config).await?;
        // Machine-readable first line: tests and scripts read the address from it.
        println!("twill listening on http://{}", running.addr);
        if let Some((viewer, editor)) = &running.demo_tokens {
            let base = &running.base_url;
            let ws_base = base.replacen("http", "ws", 1);
            let ws = |t: &str| {
                format!(
                    "{ws_base}{}?token={t}",
                    twill_proto::ws_path(twill_server::demo::DEMO_SESSION)
                )
            };
            println!("demo session: viewer token {viewer}, editor token {editor}");
            println!("  browser, editing:   {base}/?token={editor}&name=designer");
            println!("  browser, read only: {base}/?token={viewer}&name=guest");
            println!("  WebSocket, editor:  {}", ws(editor));
            println!("  WebSocket, viewer:  {}", ws(viewer));
        }
        use std::io::Write as _;
        std::io::stdout().flush()?;
        running.until_signal().await
    })
}
