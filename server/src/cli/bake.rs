//! `twill bake`: a scenario file run offline as fast as it can, recorded to
//! an `.rrd` for the Rerun viewer (and optionally the last frame as `.glb`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use twill_server::config::Config;
use twill_server::scenario::Scenario;
use twill_server::session::Offline;
use twill_sim::tessellate::{Geometry, Scale};

use crate::cli::export;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum LogScale {
    Panel,
    Yarn,
    Fiber,
    /// Particles only.
    None,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ColorArg {
    Yarn,
    Strain,
}

#[derive(Args, Debug)]
pub struct BakeArgs {
    /// Scenario file (.toml or .json), e.g. server/scenarios/drape.toml.
    pub scenario: PathBuf,
    /// The recording to write (.rrd).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the last frame, tessellated at `--glb-scale`, as .glb or .obj.
    #[arg(long)]
    pub glb: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "panel")]
    pub glb_scale: export::ScaleArg,
    /// Geometry logged besides the particles.
    #[arg(long, value_enum, default_value = "panel")]
    pub scale: LogScale,
    /// Particle colours.
    #[arg(long, value_enum, default_value = "yarn")]
    pub color_by: ColorArg,
    /// Log every n-th tick.
    #[arg(long, default_value_t = 1)]
    pub every: u32,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `scenario` through an offline session: each command applied before
/// the tick its time falls in, then the tick. `each` sees the session after
/// every tick. A command the session refuses stops the run with its error.
/// With `rerun`, every tick is recorded to it.
pub fn run_scenario(
    scenario: &Scenario,
    rerun: Option<twill_rerun::Stream>,
    mut each: impl FnMut(&mut Offline),
) -> Result<Offline> {
    let config = Config {
        tick_rate_hz: scenario.tick_rate_hz,
        solver: scenario.solver,
        ..Config::default()
    };
    let mut offline = Offline::new(&scenario.name, config)?;
    for (body, skin) in scenario.load_bodies()? {
        offline
            .add_body(body, skin)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    if let Some(stream) = rerun {
        offline.attach_rerun(stream);
    }
    for tick in 0..scenario.ticks() {
        for (i, c) in scenario.due(tick) {
            offline
                .command(&c.message)
                .map_err(|e| anyhow::anyhow!("command[{i}] (at {} s, tick {tick}): {e}", c.at_s))?;
        }
        offline.tick();
        each(&mut offline);
    }
    Ok(offline)
}

/// Every fabric's geometry at `scale`, as one.
pub fn geometry(offline: &Offline, scale: Scale) -> Geometry {
    merged(
        offline
            .solvers()
            .map(|(_, solver)| export::geometry_of(solver, scale)),
    )
}

/// `parts` in one geometry, each one's indices past the ones before.
pub fn merged(parts: impl IntoIterator<Item = Geometry>) -> Geometry {
    let mut all = Geometry::default();
    for g in parts {
        let base = all.triangles.positions.len() as u32;
        all.triangles
            .indices
            .extend(g.triangles.indices.iter().map(|i| i + base));
        all.triangles.positions.extend(g.triangles.positions);
        all.triangles.normals.extend(g.triangles.normals);
        all.triangles.colors.extend(g.triangles.colors);
        all.triangles.uvs.extend(g.triangles.uvs);
        let lbase = all.lines.positions.len() as u32;
        let skip = usize::from(!all.lines.strip_offsets.is_empty());
        all.lines
            .strip_offsets
            .extend(g.lines.strip_offsets.iter().skip(skip).map(|o| o + lbase));
        all.lines.positions.extend(g.lines.positions);
        all.lines.colors.extend(g.lines.colors);
    }
    all
}

pub fn run(args: BakeArgs) -> Result<()> {
    if args.out.extension().is_none_or(|e| e != "rrd") {
        bail!(
            "--out {}: the recording must be an .rrd file",
            args.out.display()
        );
    }
    if !(1..=600).contains(&args.every) {
        bail!("--every {} is outside 1..=600", args.every);
    }
    let scenario = Scenario::load(&args.scenario)?;
    let options = twill_rerun::Options {
        scale: match args.scale {
            LogScale::Panel => Some(Scale::Panel),
            LogScale::Yarn => Some(Scale::Yarn),
            LogScale::Fiber => Some(Scale::Fiber),
            LogScale::None => None,
        },
        color_by: match args.color_by {
            ColorArg::Yarn => twill_rerun::ColorBy::Yarn,
            ColorArg::Strain => twill_rerun::ColorBy::Strain,
        },
        every: args.every,
    };
    let stream = twill_rerun::Stream::start(
        twill_rerun::Target::Save {
            path: args.out.clone(),
        },
        &scenario.name,
        options,
    )?;
    let ticks = scenario.ticks();
    let bar = tick_bar(ticks, args.quiet, scenario.name.clone());
    let t0 = Instant::now();
    let mut offline = run_scenario(&scenario, Some(stream), |_| bar.inc(1))?;
    bar.finish_and_clear();
    let counters = offline
        .finish_rerun()
        .context("the Rerun stream went away")?;
    let elapsed = t0.elapsed().as_secs_f64();
    let (logged, dropped, errors) = (
        counters.get(&counters.logged),
        counters.get(&counters.dropped),
        counters.get(&counters.errors),
    );
    if dropped + errors > 0 {
        bail!(
            "{dropped} frames dropped and {errors} refused while recording {}",
            args.out.display()
        );
    }
    let size = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
    println!(
        "baked {}: {ticks} ticks ({:.1} simulated s) in {elapsed:.1} s ({:.1}× real time), {logged} frames, {:.1} MB → {}",
        scenario.name,
        offline.time_s(),
        offline.time_s() / elapsed.max(1e-9),
        size as f64 / 1e6,
        args.out.display()
    );
    if let Some(path) = &args.glb {
        write_last(&offline, args.glb_scale.into(), path)?;
    }
    Ok(())
}

fn write_last(offline: &Offline, scale: Scale, path: &Path) -> Result<()> {
    let g = geometry(offline, scale);
    export::write(&g, path)?;
    println!(
        "wrote {}: {} triangles, {} line strips, {} vertices",
        path.display(),
        g.triangles.indices.len() / 3,
        g.lines.strip_count(),
        g.vertex_count()
    );
    Ok(())
}

/// A progress bar over `ticks` ticks labelled `message` (hidden where
/// `quiet`).
pub fn tick_bar(ticks: u64, quiet: bool, message: String) -> indicatif::ProgressBar {
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(ticks)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:40}] {pos}/{len} ticks, {elapsed} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message(message);
    bar
}
