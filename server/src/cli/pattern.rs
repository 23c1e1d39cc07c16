//! `twill pattern`: a sewing-pattern file (GarmentCode JSON) read as the
//! server will read it: its panels' areas, perimeters and placements, and
//! each stitch's two edge lengths; or the field it is refused for.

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

fn summary(p: &Pattern) -> Summary {
    let u = p.units_in_meter;
    let panels = p
        .panels
        .iter()
        .map(|panel| {
            let o = panel.outline(u);
            let area = o.signed_area();
            PanelRow {
                name: panel.name.clone(),
                edges: panel.edges.len(),
                area_m2: area.abs(),
                perimeter_m: o.perimeter(),
                counter_clockwise: area > 0.0,
                first_vertex_m: panel.to_world(panel.vertices[0].map(|c| c / u), u),
            }
        })
        .collect();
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
    Summary {
        units_in_meter: u,
        panels,
        stitches,
    }
}

pub fn run(args: PatternArgs) -> Result<()> {
    let text = std::fs::read_to_string(&args.file)
        .with_context(|| format!("reading {}", args.file.display()))?;
    let pattern = parse_pattern(&text).map_err(|e| anyhow!("{}: {e}", args.file.display()))?;
    let s = summary(&pattern);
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
            "panel {:<16} {:>2} edges  {:>7.4} m²  perimeter {:>6.3} m  {}  first vertex at ({:.3}, {:.3}, {:.3}) m",
            p.name,
            p.edges,
            p.area_m2,
            p.perimeter_m,
            if p.counter_clockwise { "ccw" } else { "cw " },
            p.first_vertex_m[0],
            p.first_vertex_m[1],
            p.first_vertex_m[2]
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
