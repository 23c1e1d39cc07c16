//! `twill export`: the current state of a fabric at one scale as glTF binary
//! (`.glb`) or Wavefront OBJ, for try-on and rendering pipelines.
//!
//! glTF: one mesh with up to two primitives, triangles (POSITION, NORMAL,
//! COLOR_0 as normalised RGBA8, TEXCOORD_0, u32 indices) and lines (the
//! fiber strips as segment pairs, mode LINES). OBJ: `v x y z r g b` with
//! vertex colours, `vt`, `vn`, `f a/a/a …`, and `l` per strip.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use twill_sim::tessellate::{self, FabricView, Geometry, Options, Scale};
use twill_sim::{Scene, Solver};

use twill_server::demo;
pub use twill_server::gltf_out::{Placed, glb, glb_with, obj};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ScaleArg {
    Panel,
    Yarn,
    Fiber,
}

impl From<ScaleArg> for Scale {
    fn from(s: ScaleArg) -> Scale {
        match s {
            ScaleArg::Panel => Scale::Panel,
            ScaleArg::Yarn => Scale::Yarn,
            ScaleArg::Fiber => Scale::Fiber,
        }
    }
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// A scenario file (.toml or .json, see server/scenarios/), exported at
    /// its end, every fabric in one file; none: the demo fabric after 2
    /// simulated seconds.
    pub scenario: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "panel")]
    pub scale: ScaleArg,
    /// Output file: `.glb` or `.obj`.
    #[arg(long)]
    pub out: PathBuf,
    /// Weave points per side of the demo fabric.
    #[arg(long, default_value_t = 64)]
    pub size: usize,
}

pub fn run(args: ExportArgs) -> Result<()> {
    format_of(&args.out)?;
    let mut bodies = Vec::new();
    let geometry = match &args.scenario {
        Some(path) => {
            let scenario = twill_server::scenario::Scenario::load(path)?;
            let offline = crate::cli::bake::run_scenario(&scenario, None, |_| {})?;
            bodies = offline
                .bodies()
                .into_iter()
                .map(|(body, mesh, translation, rotation)| Placed {
                    name: body.name.clone(),
                    geometry: twill_server::gltf_out::body_geometry(&mesh),
                    translation,
                    rotation,
                })
                .collect();
            crate::cli::bake::geometry(&offline, args.scale.into())
        }
        None => {
            // The CPU backend: an export is a one-off, and bit-reproducible on it.
            let (mut solver, scene) =
                demo::demo_fabric(&twill_server::backend::Backend::cpu(), args.size)?;
            step(&mut *solver, &scene, 120);
            geometry_of(&*solver, args.scale.into())
        }
    };
    let bytes = match format_of(&args.out)? {
        Format::Glb => glb_with(&geometry, &bodies)?,
        Format::Obj if !bodies.is_empty() => {
            bail!("bodies are exported to .glb only (as their own nodes)")
        }
        Format::Obj => obj(&geometry).into_bytes(),
    };
    std::fs::write(&args.out, bytes).with_context(|| format!("writing {}", args.out.display()))?;
    println!(
        "wrote {}: {} triangles, {} line strips, {} vertices; {} bodies",
        args.out.display(),
        geometry.triangles.indices.len() / 3,
        geometry.lines.strip_count(),
        geometry.vertex_count(),
        bodies.len()
    );
    Ok(())
}

fn step(solver: &mut dyn Solver, scene: &Scene, ticks: usize) {
    for _ in 0..ticks {
        solver.tick(scene);
    }
}

/// The whole fabric tessellated at `scale`.
pub fn geometry_of(solver: &dyn Solver, scale: Scale) -> Geometry {
    let particles = solver.particles();
    let fabric = FabricView::of(solver, &particles);
    tessellate::tessellate_at(&fabric, scale, &Options::default())
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Format {
    Glb,
    Obj,
}

fn format_of(path: &Path) -> Result<Format> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("glb") => Ok(Format::Glb),
        Some("obj") => Ok(Format::Obj),
        _ => bail!(
            "unknown export format for {} (use .glb or .obj)",
            path.display()
        ),
    }
}

/// Write `.glb` or `.obj` by the file's extension.
pub fn write(geometry: &Geometry, path: &Path) -> Result<()> {
    let bytes = match format_of(path)? {
        Format::Glb => glb(geometry)?,
        Format::Obj => obj(geometry).into_bytes(),
    };
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}
