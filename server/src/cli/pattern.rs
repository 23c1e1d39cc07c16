//! `twill pattern`: a sewing-pattern file (GarmentCode JSON) read as the
//! server will read it: its panels' areas, perimeters and placements, the
//! weave lattice each is cut to (`Panel::fabric`), and each stitch's two
//! edge lengths; or the field it is refused for.

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow};
use clap::Args;
use serde::Serialize;
use twill_sim::pattern::{Pattern, parse_pattern};

#[derive(Args, Debug)]
pub struct PatternArgs {
    /// The pattern file (GarmentCode / sewing-pattern JSON).
    pub file: PathBuf,
    /// One JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Weave-point spacing of the panels' lattices, mm.
    #[arg(long, default_value_t = 5.0)]
    pub spacing_mm: f32,
    /// The fabric the lattices are cut from.
    #[arg(long, default_value = "cotton-plain")]
    pub preset: String,
    /// Also write the panels, flat and unsewn where the pattern places
    /// them, cut to their outlines, as `.glb` or `.obj` (panel scale).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Serialize)]
struct PanelRow {
    name: String,
    edges: usize,
    area_m2: f64,
    perimeter_m: f64,
    /// Counter-clockwise: the front side faces the viewer.
    counter_clockwise: bool,
    /// Where the panel's first vertex lands in the world, m.
    first_vertex_m: [f64; 3],
    /// Its lattice: warp by weft weave points over the outline's box.
    lattice: [usize; 2],
    /// The weave points inside the outline (or under half a spacing out).
    weave_points: usize,
}

#[derive(Serialize)]
struct StitchRow {
    a: String,
    b: String,
    right_wrong: bool,
    a_length_m: f64,
    b_length_m: f64,
}

#[derive(Serialize)]
struct Summary {
    units_in_meter: f64,
    panels: Vec<PanelRow>,
    stitches: Vec<StitchRow>,
}

fn summary(p: &Pattern, preset: &twill_sim::Preset, spacing_m: f32) -> Result<Summary> {
    let u = p.units_in_meter;
    let panels = p
        .panels
        .iter()
        .map(|panel| {
            let o = panel.outline(u);
            let area = o.signed_area();
            let spec = panel
                .fabric(u, preset, spacing_m)
                .map_err(|e| anyhow!("{}: {}", e.field, e.message))?;
            let present = twill_sim::clip::present_points(&spec).unwrap_or_default();
            Ok(PanelRow {
                name: panel.name.clone(),
                edges: panel.edges.len(),
                area_m2: area.abs(),
                perimeter_m: o.perimeter(),
                counter_clockwise: area > 0.0,
                first_vertex_m: panel.to_world(panel.vertices[0].map(|c| c / u), u),
                lattice: [spec.warp_count, spec.weft_count],
                weave_points: present.iter().filter(|p| **p).count(),
            })
        })
        .collect::<Result<_>>()?;
    let length = |r: &twill_sim::pattern::EdgeRef| {
        p.panel(&r.panel)
            .expect("checked")
            .outline(u)
            .edge_length(r.edge)
    };
    let stitches = p
        .stitches
        .iter()
        .map(|s| StitchRow {
            a: format!("{}[{}]", s.a.panel, s.a.edge),
            b: format!("{}[{}]", s.b.panel, s.b.edge),
            right_wrong: s.right_wrong,
            a_length_m: length(&s.a),
            b_length_m: length(&s.b),
        })
        .collect();
    Ok(Summary {
        units_in_meter: u,
        panels,
        stitches,
    })
}

pub fn run(args: PatternArgs) -> Result<()> {
    let text = std::fs::read_to_string(&args.file)
        .with_context(|| format!("reading {}", args.file.display()))?;
    let pattern = parse_pattern(&text).map_err(|e| anyhow!("{}: {e}", args.file.display()))?;
    let preset = twill_sim::preset(&args.preset)
        .ok_or_else(|| anyhow!("--preset: no preset {:?}", args.preset))?;
    let s = summary(&pattern, &preset, args.spacing_mm * 1e-3)?;
    if let Some(out) = &args.out {
        write_panels(&pattern, &preset, args.spacing_mm * 1e-3, out)?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
        return Ok(());
    }
    println!(
        "{} panels, {} stitches, {} units per metre",
        s.panels.len(),
        s.stitches.len(),
        s.units_in_meter
    );
    for p in &s.panels {
        println!(
            "panel {:<16} {:>2} edges  {:>7.4} m²  perimeter {:>6.3} m  {}  first vertex at ({:.3}, {:.3}, {:.3}) m  {}×{} lattice, {} weave points",
            p.name,
            p.edges,
            p.area_m2,
            p.perimeter_m,
            if p.counter_clockwise { "ccw" } else { "cw " },
            p.first_vertex_m[0],
            p.first_vertex_m[1],
            p.first_vertex_m[2],
            p.lattice[0],
            p.lattice[1],
            p.weave_points
        );
    }
    for st in &s.stitches {
        println!(
            "stitch {} ~ {}{}  {:.3} m / {:.3} m",
            st.a,
            st.b,
            if st.right_wrong { " (right_wrong)" } else { "" },
            st.a_length_m,
            st.b_length_m
        );
    }
    Ok(())
}

/// Every panel as its fabric at rest, tessellated at panel scale, in one
/// file at `out`.
fn write_panels(
    pattern: &Pattern,
    preset: &twill_sim::Preset,
    spacing_m: f32,
    out: &std::path::Path,
) -> Result<()> {
    let parts = (pattern.panels.iter())
        .map(|panel| {
            let spec = panel
                .fabric(pattern.units_in_meter, preset, spacing_m)
                .map_err(|e| anyhow!("{}: {}", e.field, e.message))?;
            let solver = twill_sim::CpuSolver::new(
                spec,
                twill_sim::Model::Pair,
                twill_sim::SimParams::default(),
            )?;
            Ok(super::export::geometry_of(
                &solver,
                twill_sim::tessellate::Scale::Panel,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    let geometry = super::bake::merged(parts);
    super::export::write(&geometry, out)?;
    eprintln!(
        "wrote {}: {} triangles, {} vertices",
        out.display(),
        geometry.triangles.indices.len() / 3,
        geometry.vertex_count()
    );
    Ok(())
}
