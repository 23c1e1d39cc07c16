//! `twill bench`: solver throughput in a stepping loop like the server's — a
//! fabric hanging from two corners in gusty wind, strain limiting on — for
//! each model, size and thread count, with the pair/single ratio measured in
//! the same run (these machines are shared and noisy, so only ratios within
//! one run are comparable).

use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use glam::Vec3;
use serde::Serialize;
use twill_sim::{
    CpuSolver, Edge, FabricSpec, Model, Placement, Scene, SimParams, Solver, Wind, preset,
};

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Fabric sizes (weave points per side), comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = vec![64, 128, 256, 512])]
    pub sizes: Vec<usize>,
    /// Models to run: pair, single.
    #[arg(long, value_delimiter = ',', default_values = ["pair", "single"])]
    pub models: Vec<String>,
    /// Thread counts to run; default: 1 and all cores.
    #[arg(long, value_delimiter = ',')]
    pub threads: Option<Vec<usize>>,
    /// Backend: cpu, or gpu (any Vulkan adapter, software included; each GPU
    /// row comes with an all-core CPU row of the same fabric, run alongside,
    /// and their ratio).
    #[arg(long, default_value = "cpu")]
    pub backend: String,
    /// Seconds of stepping per measurement (after a warm-up).
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// One JSON object per line instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Measure tessellation instead: time per frame of the bench fabric at
    /// each scale, and vertices per second.
    #[arg(long)]
    pub tessellation: bool,
    /// Measure the Rerun stream instead: per frame of the bench fabric, the
    /// copy on the session thread, and logging to an .rrd (particles only;
    /// particles and the panel mesh), in ms and bytes, against one tick.
    #[arg(long)]
    pub rerun: bool,
    /// Solver method: capped (the default), or faithful, which prints each
    /// fabric on the faithful solver beside the capped one (same fabric,
    /// same run), in ticks per second: the two take different substeps.
    #[arg(long, default_value = "capped")]
    pub method: String,
    /// Measure contact instead: a square draped on the mannequin (read
    /// from its GLB), ticks/s beside the same fabric with no body, and the
    /// body's upload-to-first-tick time.
    #[arg(long)]
    pub contact: bool,
    /// With --contact: simulated seconds the square settles on the body
    /// before it is measured (the last half second with self-contact on,
    /// in the self-contact rows); 0.5 catches it still falling.
    #[arg(long, default_value_t = 3.0)]
    pub settle: f64,
}

#[derive(Serialize)]
struct Row {
    model: &'static str,
    /// `capped` or `faithful`.
    method: &'static str,
    ticks_per_s: f64,
    backend: &'static str,
    size: usize,
    threads: usize,
    substeps_per_s: f64,
    particle_updates_per_s: f64,
    tick_ms: f64,
    /// Pair substeps/s over single substeps/s at the same size and thread
    /// count, measured in the same run; present once both models ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pair_single_ratio: Option<f64>,
    /// GPU time per substep from timestamp queries (GPU rows, where the
    /// adapter has them), ms.
    #[serde(skip_serializing_if = "Option::is_none")]
    gpu_ms_per_substep: Option<f64>,
    /// GPU substeps/s over the all-core CPU row's, same fabric, same run.
    #[serde(skip_serializing_if = "Option::is_none")]
    gpu_cpu_ratio: Option<f64>,
}

/// The benchmark fabric: a cotton curtain at 4 mm per weave point, hung by
/// its top edge, in a 2 m/s gusty wind. Tearing is off so every run steps
/// the same whole fabric (a tear changes the work per tick).
pub fn bench_solver(model: Model, size: usize) -> Result<CpuSolver> {
    bench_solver_with(model, size, SimParams::default())
}

fn bench_solver_with(model: Model, size: usize, params: SimParams) -> Result<CpuSolver> {
    let mut solver = CpuSolver::new(bench_spec(size)?, model, params)?;
    solver.pin_edge(Edge::First)?;
    Ok(solver)
}

fn bench_spec(size: usize) -> Result<FabricSpec> {
    let cotton = preset("cotton-plain").context("cotton preset")?;
    let mut spec = FabricSpec::panel(&cotton, size, size, 4e-3)
        .with_placement(Placement::hanging(Vec3::new(0.0, 2.0, 0.0)));
    spec.material.weft.tear_strain = f32::INFINITY;
    spec.material.warp.tear_strain = f32::INFINITY;
    Ok(spec)
}

/// Warm up, then tick for `seconds` (at least 3 ticks), calling `after`
/// after each timed tick: ticks and seconds.
fn time_ticks<S: Solver + ?Sized>(
    solver: &mut S,
    seconds: f64,
    mut after: impl FnMut(&S),
) -> (u64, f64) {
    let scene = bench_scene();
    for _ in 0..5 {
        solver.tick(&scene);
    }
    let budget = Duration::from_secs_f64(seconds);
    let start = Instant::now();
    let mut ticks = 0u64;
    while ticks < 3 || start.elapsed() < budget {
        solver.tick(&scene);
        after(solver);
        ticks += 1;
    }
    (ticks, start.elapsed().as_secs_f64())
}

pub fn bench_scene() -> Scene {
    Scene {
        wind: Wind {
            velocity: Vec3::new(0.0, 0.0, 2.0),
            gust_amplitude: 0.5,
            gust_frequency_hz: 0.5,
            turbulence: 0.2,
            turbulence_scale_m: 0.3,
        },
        colliders: Vec::new(),
        motions: Vec::new(),
        poses: Vec::new(),
    }
}

fn measure(model: Model, size: usize, threads: usize, seconds: f64) -> Result<Row> {
    measure_with(model, size, threads, seconds, SimParams::default())
}

fn measure_with(
    model: Model,
    size: usize,
    threads: usize,
    seconds: f64,
    params: SimParams,
) -> Result<Row> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let mut solver = bench_solver_with(model, size, params)?;
    let particles = model.species() * size * size;
    let substeps = solver.params().substeps as f64;
    pool.install(|| {
        let (ticks, elapsed) = time_ticks(&mut solver, seconds, |_| {});
        if std::env::var_os("TWILL_BENCH_DEBUG").is_some() {
            eprintln!(
                "{} {size}: {} torn links, {ticks} ticks",
                model.name(),
                solver.connectivity().broken().len()
            );
        }
        let substeps_per_s = ticks as f64 * substeps / elapsed;
        Ok(Row {
            model: model.name(),
            method: params.method.name(),
            ticks_per_s: ticks as f64 / elapsed,
            backend: "cpu",
            size,
            threads,
            substeps_per_s,
            particle_updates_per_s: substeps_per_s * particles as f64,
            tick_ms: 1e3 * elapsed / ticks as f64,
            pair_single_ratio: None,
            gpu_ms_per_substep: None,
            gpu_cpu_ratio: None,
        })
    })
}

#[cfg(feature = "gpu")]
fn measure_gpu(
    gpu: &std::sync::Arc<twill_sim::GpuContext>,
    model: Model,
    size: usize,
    seconds: f64,
) -> Result<Row> {
    let mut solver =
        twill_sim::GpuSolver::new(gpu.clone(), bench_spec(size)?, model, SimParams::default())?;
    solver.pin_edge(Edge::First)?;
    let substeps = solver.params().substeps as f64;
    // The GPU time of each timed tick, read through the concrete type.
    let mut gpu_ms = Vec::new();
    let (ticks, elapsed) = time_ticks(&mut solver, seconds, |s| gpu_ms.extend(s.last_gpu_ms()));
    let substeps_per_s = ticks as f64 * substeps / elapsed;
    Ok(Row {
        model: model.name(),
        method: "capped",
        ticks_per_s: ticks as f64 / elapsed,
        backend: "gpu",
        size,
        threads: rayon::current_num_threads(),
        substeps_per_s,
        particle_updates_per_s: substeps_per_s * (model.species() * size * size) as f64,
        tick_ms: 1e3 * elapsed / ticks as f64,
        pair_single_ratio: None,
        gpu_ms_per_substep: (!gpu_ms.is_empty())
            .then(|| gpu_ms.iter().sum::<f64>() / gpu_ms.len() as f64 / substeps),
        gpu_cpu_ratio: None,
    })
}

/// `--backend gpu`: each size and model on the GPU, with an all-core CPU
/// row of the same fabric alongside.
#[cfg(feature = "gpu")]
fn run_gpu(args: &BenchArgs, models: &[Model]) -> Result<()> {
    let gpu = twill_sim::GpuContext::new(twill_sim::AdapterPolicy::AllowSoftware)?;
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    if !args.json {
        println!(
            "twill bench: gpu backend on {}{}, against the cpu backend on {all} cores; cotton curtain hung by its top edge in 2 m/s gusty wind, no tearing, 60 Hz × 8 substeps",
            gpu.adapter_name(),
            if gpu.has_timestamps() {
                ", GPU time from timestamp queries"
            } else {
                ""
            }
        );
        println!(
            "{:>6} {:>6} {:>7} {:>14} {:>16} {:>9} {:>13} {:>9}",
            "model",
            "size",
            "backend",
            "substeps/s",
            "particle upd/s",
            "tick ms",
            "gpu ms/substep",
            "gpu/cpu"
        );
    }
    for &size in &args.sizes {
        for &model in models {
            let mut row = measure_gpu(&gpu, model, size, args.seconds)?;
            let cpu = measure(model, size, all, args.seconds)?;
            row.gpu_cpu_ratio = Some(row.substeps_per_s / cpu.substeps_per_s);
            for r in [&row, &cpu] {
                if args.json {
                    println!("{}", serde_json::to_string(r)?);
                } else {
                    println!(
                        "{:>6} {:>5}² {:>7} {:>14.0} {:>15.1}M {:>9.2} {:>13} {:>9}",
                        r.model,
                        r.size,
                        r.backend,
                        r.substeps_per_s,
                        r.particle_updates_per_s / 1e6,
                        r.tick_ms,
                        r.gpu_ms_per_substep
                            .map_or("-".into(), |ms| format!("{ms:.3}")),
                        r.gpu_cpu_ratio.map_or("-".into(), |x| format!("{x:.3}")),
                    );
                }
            }
        }
    }
    Ok(())
}

/// One tessellation measurement.
#[derive(Serialize)]
struct TessRow {
    /// "panel", "yarn" (tubes), "ribbon" (camera-facing yarns) or "fiber".
    scale: &'static str,
    size: usize,
    /// A frame whose plan (LOD, tears) is unchanged: positions and normals
    /// refreshed in place in a kept `Tessellation`, ms.
    ms_per_frame: f64,
    /// A frame that also rebuilds the topology (an LOD switch, a tear) in
    /// a kept `Tessellation`, reusing its buffers, ms.
    ms_with_topology: f64,
    /// The first frame: a new `Tessellation`, its memory freshly allocated, ms.
    ms_first: f64,
    /// Copying the particles out of the solver, which streaming pays
    /// anyway and which is not in the two figures above, ms.
    particles_ms: f64,
    vertices: usize,
    /// Vertices per second at `ms_per_frame`.
    vertices_per_s: f64,
    /// Fraction of a 60 Hz tick (16.7 ms) `ms_per_frame` takes.
    tick_fraction: f64,
}

/// Mean seconds per call of `f`, over at least `seconds` and 3 calls.
fn per_call(seconds: f64, mut f: impl FnMut()) -> f64 {
    let start = Instant::now();
    let mut calls = 0u32;
    while calls < 3 || start.elapsed().as_secs_f64() < seconds {
        f();
        calls += 1;
    }
    start.elapsed().as_secs_f64() / calls as f64
}

fn run_tessellation(args: &BenchArgs) -> Result<()> {
    use twill_sim::tessellate::{
        self, FabricView, Options, Patch, Region, Scale, Tessellation, YarnStyle,
    };
    if !args.json {
        println!(
            "twill bench --tessellation: the bench curtain after 30 ticks, whole fabric at one scale, {} thread(s)",
            rayon::current_num_threads()
        );
        println!(
            "{:>6} {:>6} {:>10} {:>13} {:>10} {:>12} {:>10} {:>12} {:>10}",
            "scale",
            "size",
            "ms/frame",
            "+topology ms",
            "first ms",
            "particles ms",
            "vertices",
            "vertices/s",
            "of a tick"
        );
    }
    for &size in &args.sizes {
        let mut solver = bench_solver(Model::Pair, size)?;
        let scene = bench_scene();
        for _ in 0..30 {
            solver.tick(&scene);
        }
        let particles_s = per_call(args.seconds / 4.0, || {
            std::hint::black_box(solver.particles());
        });
        let particles = solver.particles();
        let fabric = FabricView::of(&solver, &particles);
        // Ribbons face an eye a metre in front of the curtain.
        let eye = particles.point(size / 2, size / 2) + glam::Vec3::new(0.0, 0.0, 1.0);
        for (name, scale, yarn_style) in [
            ("panel", Scale::Panel, YarnStyle::Tube),
            ("yarn", Scale::Yarn, YarnStyle::Tube),
            ("ribbon", Scale::Yarn, YarnStyle::Ribbon { eye }),
            ("fiber", Scale::Fiber, YarnStyle::Tube),
        ] {
            let options = Options {
                yarn_style,
                ..Options::default()
            };
            let patches = [Patch {
                region: Region::whole(&particles),
                scale,
                distance: 0.0,
            }];
            let first = per_call(args.seconds / 3.0, || {
                std::hint::black_box(tessellate::tessellate(&fabric, &patches, &options));
            });
            let mut kept = Tessellation::new(&fabric, &patches, &options);
            let with_topology = per_call(args.seconds / 3.0, || {
                kept.rebuild(&fabric, &patches, &options);
            });
            let refresh = per_call(args.seconds / 3.0, || {
                let rebuilt = kept.update(&fabric, &patches, &options);
                debug_assert!(!rebuilt);
            });
            let vertices = kept.geometry().vertex_count();
            let ms = 1e3 * refresh;
            let row = TessRow {
                scale: name,
                size,
                ms_per_frame: ms,
                ms_with_topology: 1e3 * with_topology,
                ms_first: 1e3 * first,
                particles_ms: 1e3 * particles_s,
                vertices,
                vertices_per_s: vertices as f64 / refresh,
                tick_fraction: ms / (1e3 / 60.0),
            };
            if args.json {
                println!("{}", serde_json::to_string(&row)?);
            } else {
                println!(
                    "{:>6} {:>5}² {:>10.2} {:>13.2} {:>10.2} {:>12.2} {:>10} {:>11.1}M {:>10.2}",
                    row.scale,
                    row.size,
                    row.ms_per_frame,
                    row.ms_with_topology,
                    row.ms_first,
                    row.particles_ms,
                    row.vertices,
                    row.vertices_per_s / 1e6,
                    row.tick_fraction
                );
            }
        }
    }
    Ok(())
}

/// One Rerun stream measurement.
#[derive(Serialize)]
struct RerunRow {
    /// "particles" or "particles+mesh".
    logged: &'static str,
    size: usize,
    /// Building the frame (owned copies) on the session thread, ms.
    copy_ms: f64,
    /// Logging it and flushing to the file on the stream's thread, ms.
    log_ms: f64,
    bytes_per_frame: f64,
    /// The bench fabric's tick (8 substeps) measured in the same run, ms.
    tick_ms: f64,
    /// copy_ms / tick_ms: what the tick itself pays.
    session_share: f64,
    /// log_ms / tick_ms: the stream thread's work per tick of stepping.
    stream_ratio: f64,
}

fn run_rerun(args: &BenchArgs) -> Result<()> {
    use twill_sim::tessellate::Scale;
    let dir = std::env::temp_dir().join(format!("twill-bench-rerun-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    if !args.json {
        println!(
            "twill bench --rerun: the bench curtain, one frame per tick logged to an .rrd file (no viewer), {} thread(s)",
            rayon::current_num_threads()
        );
        println!(
            "{:>15} {:>6} {:>9} {:>9} {:>12} {:>9} {:>10} {:>10}",
            "logged",
            "size",
            "copy ms",
            "log ms",
            "bytes/frame",
            "tick ms",
            "copy/tick",
            "log/tick"
        );
    }
    for &size in &args.sizes {
        let mut solver = bench_solver(Model::Pair, size)?;
        let scene = bench_scene();
        for _ in 0..30 {
            solver.tick(&scene);
        }
        for (logged, scale) in [("particles", None), ("particles+mesh", Some(Scale::Panel))] {
            let path = dir.join(format!("{size}-{logged}.rrd"));
            let rec = twill_rerun::rerun::RecordingStreamBuilder::new("twill-bench").save(&path)?;
            let mut recorder = twill_rerun::Recorder::new(
                rec,
                twill_rerun::Options {
                    scale,
                    ..Default::default()
                },
            );
            let (mut copy, mut log, mut tick) = (Duration::ZERO, Duration::ZERO, Duration::ZERO);
            let mut frames = 0u32;
            let start = Instant::now();
            while frames < 3 || start.elapsed().as_secs_f64() < args.seconds {
                let t0 = Instant::now();
                let report = solver.tick(&scene);
                let t1 = Instant::now();
                let fabric = twill_rerun::FabricRecord::of(
                    1,
                    "bench",
                    &solver,
                    0,
                    report.kinetic_energy_j as f32,
                    report.max_strain,
                );
                let frame = twill_rerun::TickRecord {
                    tick: report.tick,
                    time_s: report.time_s,
                    wind: scene.wind,
                    colliders: Vec::new(),
                    fabrics: vec![fabric],
                    tick_ms: 0.0,
                    substeps: solver.params().substeps,
                };
                let t2 = Instant::now();
                recorder.log(&frame)?;
                recorder.stream().flush_blocking()?;
                let t3 = Instant::now();
                tick += t1 - t0;
                copy += t2 - t1;
                log += t3 - t2;
                frames += 1;
            }
            drop(recorder);
            let bytes = std::fs::metadata(&path)?.len() as f64;
            let per = |d: Duration| 1e3 * d.as_secs_f64() / frames as f64;
            let row = RerunRow {
                logged,
                size,
                copy_ms: per(copy),
                log_ms: per(log),
                bytes_per_frame: bytes / frames as f64,
                tick_ms: per(tick),
                session_share: copy.as_secs_f64() / tick.as_secs_f64(),
                stream_ratio: log.as_secs_f64() / tick.as_secs_f64(),
            };
            std::fs::remove_file(&path).ok();
            if args.json {
                println!("{}", serde_json::to_string(&row)?);
            } else {
                println!(
                    "{:>15} {:>5}² {:>9.2} {:>9.2} {:>12.0} {:>9.2} {:>10.3} {:>10.2}",
                    row.logged,
                    row.size,
                    row.copy_ms,
                    row.log_ms,
                    row.bytes_per_frame,
                    row.tick_ms,
                    row.session_share,
                    row.stream_ratio
                );
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
    Ok(())
}

pub fn run(args: BenchArgs) -> Result<()> {
    if args.tessellation {
        return run_tessellation(&args);
    }
    if args.rerun {
        return run_rerun(&args);
    }
    let faithful = match args.method.as_str() {
        "capped" => false,
        "faithful" => true,
        m => bail!("no method {m:?} (capped, faithful)"),
    };
    let models: Vec<Model> = args
        .models
        .iter()
        .map(|m| match m.as_str() {
            "pair" => Ok(Model::Pair),
            "single" => Ok(Model::Single),
            other => bail!("unknown model {other:?} (pair, single)"),
        })
        .collect::<Result<_>>()?;
    match args.backend.as_str() {
        "cpu" => {}
        #[cfg(feature = "gpu")]
        "gpu" => return run_gpu(&args, &models),
        other => bail!(
            "backend {other:?}: expected cpu or gpu{}",
            if cfg!(feature = "gpu") {
                ""
            } else {
                " (this build has no GPU backend)"
            }
        ),
    }
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut threads = args
        .threads
        .clone()
        .unwrap_or_else(|| if all > 1 { vec![1, all] } else { vec![1] });
    threads.dedup();
    if args.contact {
        return super::bench_contact::run(&args, &threads);
    }
    if faithful {
        return run_faithful(&args, &models, &threads);
    }
    if !args.json {
        println!(
            "twill bench: cpu backend, {all} cores, cotton curtain hung by its top edge in 2 m/s gusty wind, no tearing, 60 Hz × 8 substeps"
        );
        println!(
            "{:>6} {:>6} {:>7} {:>14} {:>16} {:>9}",
            "model", "size", "threads", "substeps/s", "particle upd/s", "tick ms"
        );
    }
    for &size in &args.sizes {
        for &t in &threads {
            let mut rows = models
                .iter()
                .map(|&model| measure(model, size, t, args.seconds))
                .collect::<Result<Vec<Row>>>()?;
            let rate = |name: &str| {
                rows.iter()
                    .find(|r| r.model == name)
                    .map(|r| r.substeps_per_s)
            };
            let ratio = rate("pair")
                .zip(rate("single"))
                .map(|(pair, single)| pair / single);
            for row in &mut rows {
                row.pair_single_ratio = ratio;
                if args.json {
                    println!("{}", serde_json::to_string(&row)?);
                } else {
                    println!(
                        "{:>6} {:>5}² {:>7} {:>14.0} {:>15.1}M {:>9.2}",
                        row.model,
                        row.size,
                        row.threads,
                        row.substeps_per_s,
                        row.particle_updates_per_s / 1e6,
                        row.tick_ms
                    );
                }
            }
            if let (Some(ratio), false) = (ratio, args.json) {
                println!(
                    "{:>6} {:>5}² {:>7} {:>14.3}   (pair/single substeps/s, same run)",
                    "ratio", size, t, ratio
                );
            }
        }
    }
    Ok(())
}

/// `--method faithful`: each fabric on the faithful solver (its own
/// substeps), the capped one beside it, in ticks per second.
fn run_faithful(args: &BenchArgs, models: &[Model], threads: &[usize]) -> Result<()> {
    let f = SimParams::faithful();
    if !args.json {
        println!(
            "twill bench --method faithful: cpu backend, cotton curtain hung by its top edge in 2 m/s gusty wind, no tearing; faithful 60 Hz × {} substeps × {} iterations against capped 60 Hz × {} substeps",
            f.substeps,
            f.iterations,
            SimParams::default().substeps
        );
        println!(
            "{:>6} {:>6} {:>7} {:>9} {:>8} {:>9} {:>17}",
            "model", "size", "threads", "method", "ticks/s", "tick ms", "faithful/capped"
        );
    }
    for &size in &args.sizes {
        for &t in threads {
            for &model in models {
                let capped = measure(model, size, t, args.seconds)?;
                let fast = measure_with(model, size, t, args.seconds, f)?;
                let ratio = fast.ticks_per_s / capped.ticks_per_s;
                for (row, r) in [(&fast, Some(ratio)), (&capped, None)] {
                    if args.json {
                        let mut v = serde_json::to_value(row)?;
                        if let Some(r) = r {
                            v["faithful_capped_ratio"] = r.into();
                        }
                        println!("{v}");
                    } else {
                        println!(
                            "{:>6} {:>5}² {:>7} {:>9} {:>8.1} {:>9.2} {:>17}",
                            row.model,
                            row.size,
                            row.threads,
                            row.method,
                            row.ticks_per_s,
                            row.tick_ms,
                            r.map_or("-".into(), |r| format!("{r:.3}"))
                        );
                    }
                }
            }
        }
    }
    Ok(())
}
