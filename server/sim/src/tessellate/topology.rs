//! The topology a plan fixes: the work units and their sizes, then every
//! buffer but positions and normals (indices, colours, UVs, strip
//! offsets), built once per plan.

use rayon::prelude::*;

use super::*;

/// Units of a plan, in vertex order, with their first vertices placed.
struct Units {
    triangles: Vec<Unit>,
    lines: Vec<Unit>,
    /// Triangle vertices in all.
    triangle_vertices: usize,
    /// Line-strip vertices in all.
    line_vertices: usize,
    /// The first vertex of each fiber strip, then the total.
    strip_offsets: Vec<u32>,
}

impl Tessellation {
    /// Units, their sizes, and every buffer but positions and normals.
    pub(super) fn build_topology(&mut self, fabric: &FabricView) {
        let units = plan_units(&self.plan, fabric);
        let indices = units.triangles.iter().map(|u| u.indices).sum::<usize>();
        let tri = &mut self.geometry.triangles;
        resize_cleared(&mut tri.positions, units.triangle_vertices, [0.0; 3]);
        resize_cleared(&mut tri.normals, units.triangle_vertices, [0.0; 3]);
        resize_cleared(&mut tri.colors, units.triangle_vertices, [0; 4]);
        resize_cleared(&mut tri.uvs, units.triangle_vertices, [0.0; 2]);
        resize_cleared(&mut tri.indices, indices, 0);
        let plan = &self.plan;
        let sizes = || units.triangles.iter().map(|u| u.vertices);
        let colors = split_lengths(&mut tri.colors, sizes());
        let uvs = split_lengths(&mut tri.uvs, sizes());
        let index_slices =
            split_lengths(&mut tri.indices, units.triangles.iter().map(|u| u.indices));
        units
            .triangles
            .par_iter()
            .zip(colors)
            .zip(uvs)
            .zip(index_slices)
            .for_each(|(((u, colors), uvs), indices)| match u.kind {
                UnitKind::PanelRow { .. } => panel_row(plan, fabric, u, colors, uvs, indices),
                UnitKind::Yarn(run) => yarn(plan, fabric, u, &run, colors, uvs, indices),
                UnitKind::Fibers { .. } => unreachable!("fibers are line units"),
            });
        let lines = &mut self.geometry.lines;
        resize_cleared(&mut lines.positions, units.line_vertices, [0.0; 3]);
        lines.colors.clear();
        lines.colors.reserve(units.line_vertices);
        for u in &units.lines {
            let UnitKind::Fibers { run, .. } = u.kind else {
                unreachable!()
            };
            lines
                .colors
                .extend(std::iter::repeat_n(run_colour(fabric, &run), u.vertices));
        }
        lines.strip_offsets = units.strip_offsets;
        self.triangle_units = units.triangles;
        self.line_units = units.lines;
    }
}

/// `v` emptied, then `len` copies of `value` (its memory kept).
fn resize_cleared<T: Clone>(v: &mut Vec<T>, len: usize, value: T) {
    v.clear();
    v.resize(len, value);
}

/// The plan's units: a panel row per vertex row of a panel patch, a yarn
/// unit per run of a yarn patch, a fibers unit per run of a fiber patch;
/// each with its vertex and index counts and its first vertex.
fn plan_units(plan: &Plan, fabric: &FabricView) -> Units {
    let (m, n) = (plan.m, plan.n);
    let c = fabric.connectivity;
    let ring = plan.ring();
    let quads = if plan.ribbons { 1 } else { ring };
    let mut triangles = Vec::new();
    let mut lines = Vec::new();
    let unit = |kind, vertices, indices| Unit {
        kind,
        first_vertex: 0,
        vertices,
        indices,
    };
    for &(region, scale) in &plan.patches {
        match scale {
            Scale::Panel => {
                let (s1, t1) = ((region.s1 + 1).min(m), (region.t1 + 1).min(n));
                let cells_s1 = region.s1.min(m - 1);
                for t in region.t0..t1 {
                    let has_cells = t < region.t1.min(n - 1) && t + 1 < t1;
                    let cells = if has_cells {
                        (region.s0..cells_s1)
                            .filter(|&s| c.cell_intact(s, t))
                            .count()
                    } else {
                        0
                    };
                    triangles.push(unit(
                        UnitKind::PanelRow {
                            s0: region.s0,
                            s1,
                            t,
                            cells_s1,
                            has_cells,
                        },
                        s1 - region.s0,
                        6 * cells,
                    ));
                }
            }
            Scale::Yarn => {
                for run in runs(fabric, region) {
                    let samples = (run.last - run.first) * plan.yarn_samples_per_link + 1;
                    triangles.push(unit(
                        UnitKind::Yarn(run),
                        samples * ring,
                        6 * quads * (samples - 1),
                    ));
                }
            }
            Scale::Fiber => {
                for run in runs(fabric, region) {
                    let samples = (run.last - run.first) * plan.fiber_samples_per_link + 1;
                    lines.push(unit(
                        UnitKind::Fibers { run, samples },
                        plan.fibers * samples,
                        0,
                    ));
                }
            }
        }
    }
    let mut total = 0u32;
    for u in triangles.iter_mut() {
        u.first_vertex = total;
        total += u.vertices as u32;
    }
    let mut lines_total = 0u32;
    let mut strip_offsets = vec![0u32];
    for u in lines.iter_mut() {
        u.first_vertex = lines_total;
        let UnitKind::Fibers { samples, .. } = u.kind else {
            unreachable!()
        };
        for _ in 0..plan.fibers {
            lines_total += samples as u32;
            strip_offsets.push(lines_total);
        }
    }
    Units {
        triangles,
        lines,
        triangle_vertices: total as usize,
        line_vertices: lines_total as usize,
        strip_offsets,
    }
}

/// A panel row's UVs over the whole fabric, the colour of the yarn on top
/// (the drawdown), and two triangles per intact cell.
fn panel_row(
    plan: &Plan,
    fabric: &FabricView,
    u: &Unit,
    colors: &mut [[u8; 4]],
    uvs: &mut [[f32; 2]],
    indices: &mut [u32],
) {
    let UnitKind::PanelRow {
        s0,
        s1,
        t,
        cells_s1,
        has_cells,
    } = u.kind
    else {
        unreachable!("a panel row")
    };
    let (m, n) = (plan.m, plan.n);
    let draft = fabric.draft;
    for (i, s) in (s0..s1).enumerate() {
        uvs[i] = [
            s as f32 / (m - 1).max(1) as f32,
            t as f32 / (n - 1).max(1) as f32,
        ];
        colors[i] = rgba(if draft.get(s as i64, t as i64) {
            draft.warp_colour(s)
        } else {
            draft.weft_colour(t)
        });
    }
    if has_cells {
        let base = u.first_vertex;
        let w = (s1 - s0) as u32;
        let mut k = 0;
        for s in s0..cells_s1 {
            if fabric.connectivity.cell_intact(s, t) {
                // Counter-clockwise seen from the face (+z of the fabric
                // frame): (a,b,c), (a,c,d).
                let a = base + (s - s0) as u32;
                let (b, cc, d) = (a + 1, a + w + 1, a + w);
                indices[k..k + 6].copy_from_slice(&[a, b, cc, a, cc, d]);
                k += 6;
            }
        }
    }
}

/// A yarn unit's colour, UVs (around and along), and its quads: a ribbon
/// is an open strip (one quad per sample step), a tube closes.
fn yarn(
    plan: &Plan,
    fabric: &FabricView,
    u: &Unit,
    run: &Run,
    colors: &mut [[u8; 4]],
    uvs: &mut [[f32; 2]],
    indices: &mut [u32],
) {
    let (m, n) = (plan.m, plan.n);
    let ring = plan.ring() as u32;
    let quads = if plan.ribbons { 1 } else { ring };
    let per_link = plan.yarn_samples_per_link;
    colors.fill(run_colour(fabric, run));
    let along = if run.weft {
        (m - 1) as f32
    } else {
        (n - 1) as f32
    };
    for (k, uv) in uvs.chunks_mut(ring as usize).enumerate() {
        let v = (run.first as f32 + k as f32 / per_link as f32) / along;
        for (j, uv) in uv.iter_mut().enumerate() {
            *uv = if plan.ribbons {
                [j as f32, v]
            } else {
                [j as f32 / ring as f32, v]
            };
        }
    }
    let base = u.first_vertex;
    let samples = (u.vertices / ring as usize) as u32;
    let mut at = 0;
    for k in 0..samples - 1 {
        for j in 0..quads {
            let j1 = (j + 1) % ring;
            let (a, b, cc, d) = (
                base + k * ring + j,
                base + k * ring + j1,
                base + (k + 1) * ring + j1,
                base + (k + 1) * ring + j,
            );
            indices[at..at + 6].copy_from_slice(&[a, d, cc, a, cc, b]);
            at += 6;
        }
    }
}
