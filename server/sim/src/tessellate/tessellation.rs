//! [`Tessellation`]: the buffers kept from frame to frame, and the plan that decides when they are rebuilt.

use super::*;

/// A tessellation kept from frame to frame. Its topology (which vertices
/// exist, indices, colours, UVs, strip offsets) is built once per plan;
/// each later frame of the same plan only rewrites positions and normals,
/// in place and in parallel, which is what a renderer re-uploads too.
///
/// The plan is the patches with their scales, the topology-shaping options
/// (style, samples, sides, fibers), the connectivity and the draft;
/// [`Tessellation::update`] compares them with the cached ones and rebuilds
/// only when one differs. The output of either path is identical to a fresh
/// [`tessellate`] of the same frame.
pub struct Tessellation {
    pub(super) geometry: Geometry,
    pub(super) plan: Plan,
    /// Work units over `geometry.triangles`, in vertex order.
    pub(super) triangle_units: Vec<Unit>,
    /// Work units over `geometry.lines`, in vertex order.
    pub(super) line_units: Vec<Unit>,
    pub(super) field: Field,
}

/// What decides the topology.
#[derive(Clone, PartialEq)]
pub(super) struct Plan {
    pub(super) m: usize,
    pub(super) n: usize,
    pub(super) patches: Vec<(Region, Scale)>,
    pub(super) ribbons: bool,
    pub(super) yarn_samples_per_link: usize,
    pub(super) tube_sides: usize,
    pub(super) fibers: usize,
    pub(super) fiber_samples_per_link: usize,
    pub(super) connectivity: Connectivity,
    pub(super) draft: Draft,
}

impl Plan {
    pub(super) fn of(fabric: &FabricView, patches: &[Patch], options: &Options) -> Plan {
        Plan {
            m: fabric.m(),
            n: fabric.n(),
            patches: patches.iter().map(|p| (p.region, p.scale)).collect(),
            ribbons: matches!(options.yarn_style, YarnStyle::Ribbon { .. }),
            yarn_samples_per_link: options.yarn_samples_per_link.max(1),
            tube_sides: options.tube_sides.max(3),
            fibers: options.fibers.max(1),
            fiber_samples_per_link: options.fiber_samples_per_link.max(1),
            connectivity: fabric.connectivity.clone(),
            draft: fabric.draft.clone(),
        }
    }

    pub(super) fn matches(
        &self,
        fabric: &FabricView,
        patches: &[Patch],
        options: &Options,
    ) -> bool {
        self.m == fabric.m()
            && self.n == fabric.n()
            && self.patches.len() == patches.len()
            && self
                .patches
                .iter()
                .zip(patches)
                .all(|(&(r, s), p)| r == p.region && s == p.scale)
            && self.ribbons == matches!(options.yarn_style, YarnStyle::Ribbon { .. })
            && self.yarn_samples_per_link == options.yarn_samples_per_link.max(1)
            && self.tube_sides == options.tube_sides.max(3)
            && self.fibers == options.fibers.max(1)
            && self.fiber_samples_per_link == options.fiber_samples_per_link.max(1)
            && self.connectivity == *fabric.connectivity
            && self.draft == *fabric.draft
    }

    /// Vertices per curve sample of a yarn.
    pub(super) fn ring(&self) -> usize {
        if self.ribbons { 2 } else { self.tube_sides }
    }
}

/// One piece of a frame, refilled independently of the others.
#[derive(Clone, Copy, Debug)]
pub(super) struct Unit {
    pub(super) kind: UnitKind,
    /// Its first vertex in its buffer.
    pub(super) first_vertex: u32,
    pub(super) vertices: usize,
    pub(super) indices: usize,
}

#[derive(Clone, Copy, Debug)]
pub(super) enum UnitKind {
    /// Vertex row `t` of a panel patch, columns `s0..s1` (the region's and
    /// one past it); its cells are those of row `t` from `s0` to
    /// `cells_s1`, the next row's vertices following this row's.
    PanelRow {
        s0: usize,
        s1: usize,
        t: usize,
        cells_s1: usize,
        has_cells: bool,
    },
    /// A tube or ribbon along a run.
    Yarn(Run),
    /// The fibers of a run: `fibers` strips of `samples` vertices.
    Fibers { run: Run, samples: usize },
}

impl Tessellation {
    /// Build the topology of `patches` and fill the first frame.
    ///
    /// Per patch, by scale:
    /// - **panel**: a vertex per weave point of the region and of the row
    ///   and column past it (so border cells close, and patches side by
    ///   side meet at identical positions), two triangles per intact cell
    ///   whose lower corner is in the region, smooth normals, UVs over the
    ///   whole fabric, and the colour of the yarn on top (the drawdown);
    /// - **yarn**: an elliptical tube (half the yarn diameter wide,
    ///   `tube_flatness` times that high), or a ribbon, along every run;
    /// - **fiber**: `fibers` line strips per run.
    pub fn new(fabric: &FabricView, patches: &[Patch], options: &Options) -> Tessellation {
        let mut t = Tessellation {
            geometry: Geometry::default(),
            plan: Plan::of(fabric, patches, options),
            triangle_units: Vec::new(),
            line_units: Vec::new(),
            field: Field::default(),
        };
        t.build_topology(fabric);
        t.refresh(fabric, options);
        t
    }

    /// The next frame: positions and normals refreshed in place when the
    /// plan is unchanged, else everything rebuilt. Returns whether the
    /// topology was rebuilt (a renderer then re-uploads indices, colours
    /// and UVs too).
    pub fn update(&mut self, fabric: &FabricView, patches: &[Patch], options: &Options) -> bool {
        if self.plan.matches(fabric, patches, options) {
            self.refresh(fabric, options);
            false
        } else {
            self.rebuild(fabric, patches, options);
            true
        }
    }

    /// Rebuild the topology for `patches` whatever the cached plan, reusing
    /// the buffers' memory: what a tear or an LOD switch costs.
    pub fn rebuild(&mut self, fabric: &FabricView, patches: &[Patch], options: &Options) {
        self.plan = Plan::of(fabric, patches, options);
        self.build_topology(fabric);
        self.refresh(fabric, options);
    }

    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    pub fn into_geometry(self) -> Geometry {
        self.geometry
    }

    /// Positions and normals of every unit, in parallel.
    pub(super) fn refresh(&mut self, fabric: &FabricView, options: &Options) {
        use rayon::prelude::*;
        let normals = self.plan.patches.iter().any(|&(_, scale)| {
            scale == Scale::Panel || scale == Scale::Fiber || !self.plan.ribbons
        });
        self.field
            .compute(fabric, normals, !self.line_units.is_empty());
        let frame = UnitInputs::new(fabric, &self.field, options, &self.plan);
        let tri = &mut self.geometry.triangles;
        let units = &self.triangle_units;
        let positions = split_lengths(&mut tri.positions, units.iter().map(|u| u.vertices));
        let normals = split_lengths(&mut tri.normals, units.iter().map(|u| u.vertices));
        units
            .par_iter()
            .zip(positions)
            .zip(normals)
            .for_each_init(Curve::default, |curve, ((u, p), nrm)| {
                fill_triangles(&frame, curve, u, p, nrm)
            });
        let units = &self.line_units;
        let positions = split_lengths(
            &mut self.geometry.lines.positions,
            units.iter().map(|u| u.vertices),
        );
        units
            .par_iter()
            .zip(positions)
            .for_each_init(Curve::default, |curve, (u, p)| {
                fill_lines(&frame, curve, u, p)
            });
    }
}
