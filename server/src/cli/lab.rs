//! `twill lab`: the fabric lab's standard tests (`twill_sim::lab`) on every
//! preset, yarn direction and spacing asked for, as a table of measured
//! against target or as one JSON object per line.

use anyhow::{Context, Result, bail};
use clap::Args;
use twill_sim::lab::{self, Case, Direction, LabTest, MakeSolver, SPACINGS_M};
use twill_sim::{CpuSolver, Model, PRESET_NAMES, Solver, preset};

#[derive(Args, Debug)]
pub struct LabArgs {
    /// Presets to test, comma-separated (default: all).
    #[arg(long, value_delimiter = ',')]
    pub preset: Vec<String>,
    /// Tests to run: cantilever, tensile, bias, tear, drape (default: all).
    #[arg(long, value_delimiter = ',')]
    pub test: Vec<String>,
    /// Weave-point spacings, mm (default: 2.5,5,10).
    #[arg(long, value_delimiter = ',')]
    pub spacing_mm: Vec<f32>,
    /// Yarn directions: weft, warp (default: both).
    #[arg(long, value_delimiter = ',')]
    pub direction: Vec<String>,
    /// Particle model: pair or single.
    #[arg(long, default_value = "pair")]
    pub model: String,
    /// Solver method: capped (explicit springs, the default) or faithful
    /// (the material's real stiffness as constraints; CPU only).
    #[arg(long, default_value = "capped")]
    pub method: String,
    /// Backend: cpu, or gpu (any Vulkan adapter, software included).
    #[arg(long, default_value = "cpu")]
    pub backend: String,
    /// One JSON object per line (with each test's curve and settled shape)
    /// instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write an SVG per result into this folder: the measured curve with
    /// its target, and the strip's settled shape.
    #[arg(long)]
    pub plot: Option<std::path::PathBuf>,
}

pub fn run(args: LabArgs) -> Result<()> {
    let presets = if args.preset.is_empty() {
        PRESET_NAMES.iter().map(|n| n.to_string()).collect()
    } else {
        args.preset.clone()
    };
    let presets = presets
        .iter()
        .map(|n| preset(n).with_context(|| format!("no preset {n:?} (have {PRESET_NAMES:?})")))
        .collect::<Result<Vec<_>>>()?;
    let tests = if args.test.is_empty() {
        LabTest::ALL.to_vec()
    } else {
        args.test
            .iter()
            .map(|t| {
                LabTest::parse(t).with_context(|| {
                    format!("no test {t:?} (cantilever, tensile, bias, tear, drape)")
                })
            })
            .collect::<Result<_>>()?
    };
    let spacings: Vec<f32> = if args.spacing_mm.is_empty() {
        SPACINGS_M.to_vec()
    } else {
        // Through f64, so "5" is the f32 nearest 5 mm, as `SPACINGS_M` has it
        // (the drape moves by a few per cent with one ulp of spacing).
        args.spacing_mm
            .iter()
            .map(|&mm| (mm as f64 / 1000.0) as f32)
            .collect()
    };
    if let Some(bad) = spacings.iter().find(|s| !(1e-3..=0.05).contains(*s)) {
        bail!("--spacing-mm {} is outside 1..=50", bad * 1e3);
    }
    let directions = if args.direction.is_empty() {
        Direction::BOTH.to_vec()
    } else {
        args.direction
            .iter()
            .map(|d| {
                Direction::BOTH
                    .into_iter()
                    .find(|x| x.name() == d)
                    .with_context(|| format!("no direction {d:?} (weft, warp)"))
            })
            .collect::<Result<_>>()?
    };
    let model = match args.model.as_str() {
        "pair" => Model::Pair,
        "single" => Model::Single,
        m => bail!("no model {m:?} (pair, single)"),
    };
    let method = twill_sim::Method::parse(&args.method)
        .with_context(|| format!("no method {:?} (capped, faithful)", args.method))?;
    let make = solver_maker(&args.backend)?;
    if !args.json {
        println!(
            "{:<11} {:<17} {:<5} {:>7} {:>9} {:>9} {:>6}  note",
            "test", "preset", "dir", "spacing", "measured", "target", "ratio"
        );
    }
    for test in &tests {
        for p in &presets {
            // A test of the whole fabric runs once, whatever --direction says.
            let once = [directions[0]];
            let directions = if test.directional() {
                &directions[..]
            } else {
                &once[..]
            };
            for &direction in directions {
                for &spacing_m in &spacings {
                    let case = Case {
                        preset: p,
                        direction,
                        spacing_m,
                        model,
                        method,
                    };
                    let r = lab::run(*test, &case, &*make)?;
                    if let Some(dir) = &args.plot {
                        super::lab_plot::plot(dir, &r)?;
                    }
                    if args.json {
                        println!("{}", serde_json::to_string(&r)?);
                    } else {
                        print_row(&r);
                    }
                }
            }
        }
    }
    Ok(())
}

fn print_row(r: &lab::LabResult) {
    let num = |v: Option<f32>| {
        v.map_or("—".to_owned(), |v| match v.abs() {
            a if a != 0.0 && a < 0.01 => format!("{v:.2e} {}", r.unit),
            _ => format!("{v:.3} {}", r.unit),
        })
    };
    println!(
        "{:<11} {:<17} {:<5} {:>5.1}mm {:>9} {:>9} {:>6}  {}",
        r.test,
        r.preset,
        r.direction,
        r.spacing_mm,
        num(r.measured),
        num(r.target),
        r.ratio().map_or("—".to_owned(), |x| format!("{x:.3}")),
        r.note
    );
}

fn solver_maker(backend: &str) -> Result<Box<MakeSolver<'static>>> {
    Ok(match backend {
        "cpu" => Box::new(|spec, model, params| {
            Ok(Box::new(CpuSolver::new(spec, model, params)?) as Box<dyn Solver>)
        }),
        "gpu" => {
            let gpu = twill_sim::GpuContext::new(twill_sim::AdapterPolicy::AllowSoftware)?;
            Box::new(move |spec, model, params| {
                twill_sim::GpuSolver::new(gpu.clone(), spec, model, params)
                    .map(|s| Box::new(s) as Box<dyn Solver>)
            })
        }
        b => bail!("no backend {b:?} (cpu, gpu)"),
    })
}
