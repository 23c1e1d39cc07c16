//! Tessellation by level of detail (DESIGN.md §2): particles carry no
//! geometry; for display each patch of weave points becomes panel quads
//! (macro), yarn tubes (meso) or twisted fibers (micro), by its distance to
//! the eye.
//!
//! Output is plain buffers a renderer uploads as they are:
//! - [`TriangleMesh`]: `positions`, `normals`, `colors` (sRGB RGBA8) and
//!   `uvs` per vertex, `indices` (u32, counter-clockwise seen from the
//!   normal side) three per triangle;
//! - [`LineStrips`]: `positions` and `colors` per vertex, and
//!   `strip_offsets`, the first vertex of each strip followed by the total
//!   (so strip `i` is `offsets[i]..offsets[i+1]`).
//!
//! Nothing spans a torn link: a panel cell is emitted only while its four
//! stretch links hold, and a yarn is cut into runs at its torn links.
//!
//! [`tessellate`] builds one frame; a [`Tessellation`] keeps the buffers
//! and rewrites only positions and normals while the plan (patches and
//! scales, connectivity, draft) stays the same, which is what a stream of
//! frames needs.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::connectivity::Connectivity;
use crate::draft::{Draft, Rgb};
use crate::solver::Particles;

/// What tessellation reads: the current particles and what they are woven of.
#[derive(Clone, Copy)]
pub struct Fabric<'a> {
    pub particles: &'a Particles,
    pub connectivity: &'a Connectivity,
    pub draft: &'a Draft,
    /// Rest distance between neighbouring warp yarns / weft yarns, m.
    pub spacing_m: (f32, f32),
    pub yarn_diameter_m: f32,
}

impl<'a> Fabric<'a> {
    /// `particles` (read from `solver`) with what `solver`'s fabric is woven
    /// of: its connectivity, draft, yarn spacing and diameter.
    pub fn of<S: crate::solver::Solver + ?Sized>(solver: &'a S, particles: &'a Particles) -> Self {
        let spec = solver.spec();
        Fabric {
            particles,
            connectivity: solver.connectivity(),
            draft: &spec.draft,
            spacing_m: (spec.warp_spacing_m, spec.weft_spacing_m),
            yarn_diameter_m: spec.yarn_diameter_m,
        }
    }
}

/// The three scales of DESIGN.md §2, coarsest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Scale {
    /// A smooth mesh through the pair midpoints.
    Panel,
    /// A tube (or ribbon) per yarn through its particles.
    Yarn,
    /// A ply of twisted fibers per yarn.
    Fiber,
}

/// Twist direction of fibers in a yarn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Twist {
    S,
    Z,
}

/// How yarns are drawn at the meso scale.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum YarnStyle {
    /// Elliptical tubes: real geometry, `tube_sides` vertices per sample.
    Tube,
    /// Flat ribbons a yarn diameter wide turned to face `eye`: two vertices
    /// per sample, for viewers that need fewer vertices.
    Ribbon { eye: Vec3 },
}

/// How each scale is built. Defaults in [`Default`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Options {
    /// Tubes or camera-facing ribbons. Default tubes.
    pub yarn_style: YarnStyle,
    /// Curve samples per link along a yarn (Catmull–Rom). Default 4.
    pub yarn_samples_per_link: usize,
    /// Vertices around a yarn tube. Default 6.
    pub tube_sides: usize,
    /// Tube cross-section height / width (1 = round, < 1 flattened across
    /// the fabric as real yarns are). Default 0.6.
    pub tube_flatness: f32,
    /// Fibers per yarn. Default 8.
    pub fibers: usize,
    /// Curve samples per link along a fiber. Default 8.
    pub fiber_samples_per_link: usize,
    /// Turns of twist per metre of yarn. Default 400 (4 per cm, a typical
    /// medium-twist yarn).
    pub twist_per_m: f32,
    pub twist: Twist,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            yarn_style: YarnStyle::Tube,
            yarn_samples_per_link: 4,
            tube_sides: 6,
            tube_flatness: 0.6,
            fibers: 8,
            fiber_samples_per_link: 8,
            twist_per_m: 400.0,
            twist: Twist::Z,
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleMesh {
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub colors: Vec<[u8; 4]>,
    pub uvs: Vec<[f32; 2]>,
    pub indices: Vec<u32>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct LineStrips {
    pub positions: Vec<[f32; 3]>,
    pub colors: Vec<[u8; 4]>,
    pub strip_offsets: Vec<u32>,
}

impl Default for LineStrips {
    fn default() -> Self {
        LineStrips {
            positions: Vec::new(),
            colors: Vec::new(),
            strip_offsets: vec![0],
        }
    }
}

impl LineStrips {
    pub fn strip_count(&self) -> usize {
        self.strip_offsets.len() - 1
    }
}

/// Triangles and line strips of one frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Geometry {
    pub triangles: TriangleMesh,
    pub lines: LineStrips,
}

impl Geometry {
    pub fn vertex_count(&self) -> usize {
        self.triangles.positions.len() + self.lines.positions.len()
    }
}

/// A rectangle of weave points `s0..s1` × `t0..t1` (a patch).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Region {
    pub s0: usize,
    pub s1: usize,
    pub t0: usize,
    pub t1: usize,
}

impl Region {
    pub fn whole(p: &Particles) -> Region {
        Region {
            s0: 0,
            s1: p.m,
            t0: 0,
            t1: p.n,
        }
    }
}

fn rgba(c: Rgb) -> [u8; 4] {
    [c.0[0], c.0[1], c.0[2], 255]
}

impl Fabric<'_> {
    fn m(&self) -> usize {
        self.particles.m
    }

    fn n(&self) -> usize {
        self.particles.n
    }

    /// Weft particle `(s,t)` (the particle itself in the single model).
    fn weft(&self, s: usize, t: usize) -> Vec3 {
        self.particles.weft[t * self.m() + s]
    }

    fn warp(&self, s: usize, t: usize) -> Vec3 {
        let p = self.particles;
        if p.warp.is_empty() {
            p.weft[t * p.m + s]
        } else {
            p.warp[t * p.m + s]
        }
    }

    /// The fabric normal at `(s,t)` from its intact neighbours' midpoints.
    fn normal(&self, s: usize, t: usize) -> Vec3 {
        let (m, n, c) = (self.m(), self.n(), self.connectivity);
        let p = |s, t| self.particles.point(s, t);
        let here = p(s, t);
        let mut ts = Vec3::ZERO;
        if s + 1 < m && c.weft(s, t) {
            ts += p(s + 1, t) - here;
        }
        if s > 0 && c.weft(s - 1, t) {
            ts += here - p(s - 1, t);
        }
        let mut tt = Vec3::ZERO;
        if t + 1 < n && c.warp(s, t) {
            tt += p(s, t + 1) - here;
        }
        if t > 0 && c.warp(s, t - 1) {
            tt += here - p(s, t - 1);
        }
        ts.cross(tt).try_normalize().unwrap_or(Vec3::Z)
    }
}

/// The drawdown as an RGBA8 texture, one texel per weave point of an
/// `m`×`n` fabric (row-major, `t` rows), coloured by the yarn on top: what a
/// renderer samples with the panel mesh's UVs instead of vertex colours.
pub fn drawdown_texture(draft: &Draft, m: usize, n: usize) -> Vec<u8> {
    let mut texels = Vec::with_capacity(4 * m * n);
    for t in 0..n {
        for s in 0..m {
            let c = if draft.get(s as i64, t as i64) {
                draft.warp_colour(s)
            } else {
                draft.weft_colour(t)
            };
            texels.extend(rgba(c));
        }
    }
    texels
}

/// A yarn's particles over one unbroken run: along a weft yarn `t` (fixed
/// `t`, varying `s`) or a warp yarn `s`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Run {
    pub weft: bool,
    /// Yarn index (`t` for weft, `s` for warp).
    pub yarn: usize,
    /// First and last particle index along the yarn, inclusive.
    pub first: usize,
    pub last: usize,
}

/// The unbroken runs of every yarn whose links start inside `region` (a run
/// may end one particle past the region, so neighbouring patches join).
pub fn runs(fabric: &Fabric, region: Region) -> Vec<Run> {
    let (m, n, c) = (fabric.m(), fabric.n(), fabric.connectivity);
    let mut out = Vec::new();
    let mut collect = |weft: bool,
                       yarn: usize,
                       lo: usize,
                       hi: usize,
                       len: usize,
                       connected: &dyn Fn(usize) -> bool| {
        let mut start = None;
        for i in lo..hi.min(len - 1) {
            if connected(i) {
                start.get_or_insert(i);
            } else if let Some(first) = start.take() {
                out.push(Run {
                    weft,
                    yarn,
                    first,
                    last: i,
                });
            }
        }
        if let Some(first) = start {
            out.push(Run {
                weft,
                yarn,
                first,
                last: hi.min(len - 1),
            });
        }
    };
    for t in region.t0..region.t1 {
        collect(true, t, region.s0, region.s1, m, &|s| c.weft(s, t));
    }
    for s in region.s0..region.s1 {
        collect(false, s, region.t0, region.t1, n, &|t| c.warp(s, t));
    }
    out
}

/// Level-of-detail settings (DESIGN.md §2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Lod {
    /// Patch side in weave points. Default 16.
    pub patch: usize,
    /// Below this `d = distance / mean spacing` a patch shows fibers. Default 40.
    pub d_micro: f32,
    /// Below this it shows yarns, above it panel quads. Default 400.
    pub d_meso: f32,
    /// Most vertices a frame may have; the farthest patches are coarsened
    /// first until it fits. `None`: no limit.
    pub vertex_budget: Option<usize>,
}

impl Default for Lod {
    fn default() -> Self {
        Lod {
            patch: 16,
            d_micro: 40.0,
            d_meso: 400.0,
            vertex_budget: None,
        }
    }
}

/// One patch and the scale chosen for it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Patch {
    pub region: Region,
    pub scale: Scale,
    /// `d` of its nearest particle.
    pub distance: f32,
}

/// Vertices a patch produces at a scale (exact for untorn patches, an upper
/// bound otherwise), for the budget.
pub fn patch_vertices(
    region: Region,
    m: usize,
    n: usize,
    scale: Scale,
    options: &Options,
) -> usize {
    let (w, h) = (region.s1 - region.s0, region.t1 - region.t0);
    // Links starting in the patch along each direction.
    let weft_links = (region.s1.min(m - 1) - region.s0) * h;
    let warp_links = (region.t1.min(n - 1) - region.t0) * w;
    let runs = h + w;
    match scale {
        Scale::Panel => ((region.s1 + 1).min(m) - region.s0) * ((region.t1 + 1).min(n) - region.t0),
        Scale::Yarn => {
            let ring = match options.yarn_style {
                YarnStyle::Tube => options.tube_sides,
                YarnStyle::Ribbon { .. } => 2,
            };
            ((weft_links + warp_links) * options.yarn_samples_per_link + runs) * ring
        }
        Scale::Fiber => {
            ((weft_links + warp_links) * options.fiber_samples_per_link + runs) * options.fibers
        }
    }
}

/// Choose a scale per patch from the eye position: `d = |p − eye| / l`
/// with `l` the mean rest spacing, `p` the patch's nearest particle.
pub fn choose(fabric: &Fabric, eye: Vec3, lod: &Lod, options: &Options) -> Vec<Patch> {
    let (m, n) = (fabric.m(), fabric.n());
    let size = lod.patch.max(1);
    let l = 0.5 * (fabric.spacing_m.0 + fabric.spacing_m.1);
    let mut patches = Vec::new();
    for t0 in (0..n).step_by(size) {
        for s0 in (0..m).step_by(size) {
            let region = Region {
                s0,
                s1: (s0 + size).min(m),
                t0,
                t1: (t0 + size).min(n),
            };
            let mut nearest = f32::INFINITY;
            for t in region.t0..region.t1 {
                for s in region.s0..region.s1 {
                    nearest = nearest.min(fabric.particles.point(s, t).distance(eye));
                }
            }
            let distance = nearest / l;
            let scale = if distance < lod.d_micro {
                Scale::Fiber
            } else if distance < lod.d_meso {
                Scale::Yarn
            } else {
                Scale::Panel
            };
            patches.push(Patch {
                region,
                scale,
                distance,
            });
        }
    }
    if let Some(budget) = lod.vertex_budget {
        let cost = |p: &Patch| patch_vertices(p.region, m, n, p.scale, options);
        let mut total: usize = patches.iter().map(cost).sum();
        // Coarsen the farthest refined patch, one step at a time.
        let mut order: Vec<usize> = (0..patches.len()).collect();
        order.sort_by(|&a, &b| {
            patches[b]
                .distance
                .total_cmp(&patches[a].distance)
                .then(a.cmp(&b))
        });
        'coarsen: while total > budget {
            for &i in &order {
                let coarser = match patches[i].scale {
                    Scale::Fiber => Scale::Yarn,
                    Scale::Yarn => Scale::Panel,
                    Scale::Panel => continue,
                };
                total -= cost(&patches[i]);
                patches[i].scale = coarser;
                total += cost(&patches[i]);
                continue 'coarsen;
            }
            break; // everything is panel quads already
        }
    }
    patches
}

/// Tessellate every patch at its scale (one frame, nothing kept).
pub fn tessellate(fabric: &Fabric, patches: &[Patch], options: &Options) -> Geometry {
    Tessellation::new(fabric, patches, options).into_geometry()
}

/// The whole fabric at one scale (exports, pictures).
pub fn tessellate_at(fabric: &Fabric, scale: Scale, options: &Options) -> Geometry {
    let region = Region::whole(fabric.particles);
    tessellate(
        fabric,
        &[Patch {
            region,
            scale,
            distance: 0.0,
        }],
        options,
    )
}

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
    geometry: Geometry,
    plan: Plan,
    /// Work units over `geometry.triangles`, in vertex order.
    triangle_units: Vec<Unit>,
    /// Work units over `geometry.lines`, in vertex order.
    line_units: Vec<Unit>,
    field: Field,
}

/// What decides the topology.
#[derive(Clone, PartialEq)]
struct Plan {
    m: usize,
    n: usize,
    patches: Vec<(Region, Scale)>,
    ribbons: bool,
    yarn_samples_per_link: usize,
    tube_sides: usize,
    fibers: usize,
    fiber_samples_per_link: usize,
    connectivity: Connectivity,
    draft: Draft,
}

impl Plan {
    fn of(fabric: &Fabric, patches: &[Patch], options: &Options) -> Plan {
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

    fn matches(&self, fabric: &Fabric, patches: &[Patch], options: &Options) -> bool {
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
    fn ring(&self) -> usize {
        if self.ribbons { 2 } else { self.tube_sides }
    }
}

/// One piece of a frame, refilled independently of the others.
#[derive(Clone, Copy, Debug)]
struct Unit {
    kind: UnitKind,
    /// Its first vertex in its buffer.
    first_vertex: u32,
    vertices: usize,
    indices: usize,
}

#[derive(Clone, Copy, Debug)]
enum UnitKind {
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

/// Per-frame fields every unit reads, kept to reuse their allocations.
#[derive(Default)]
struct Field {
    /// Pair midpoints, row-major.
    mids: Vec<Vec3>,
    /// Per cell: the face vectors of its two triangles (zero where torn).
    faces: Vec<[Vec3; 2]>,
    /// Per weave point: the area-weighted normal of the intact cells around it.
    normals: Vec<Vec3>,
    /// Per particle: the length of its yarn's intact links before it
    /// (weft yarns along `s`, warp yarns along `t`); only with fibers.
    weft_arc: Vec<f32>,
    warp_arc: Vec<f32>,
}

impl Field {
    /// Midpoints, cell faces and per-point normals.
    fn normal_field(&mut self, fabric: &Fabric) {
        use rayon::prelude::*;
        let (m, n) = (fabric.m(), fabric.n());
        let (c, p) = (fabric.connectivity, fabric.particles);
        self.mids.resize(m * n, Vec3::ZERO);
        self.mids
            .par_chunks_mut(m)
            .enumerate()
            .for_each(|(t, row)| {
                for (s, out) in row.iter_mut().enumerate() {
                    *out = p.point(s, t);
                }
            });
        let mids = &self.mids;
        let cells = (m - 1) * (n - 1);
        self.faces.resize(cells, [Vec3::ZERO; 2]);
        if m > 1 {
            self.faces
                .par_chunks_mut(m - 1)
                .enumerate()
                .for_each(|(t, row)| {
                    for (s, out) in row.iter_mut().enumerate() {
                        *out = if c.cell_intact(s, t) {
                            let [a, b, cc, d] = [
                                mids[t * m + s],
                                mids[t * m + s + 1],
                                mids[(t + 1) * m + s + 1],
                                mids[(t + 1) * m + s],
                            ];
                            [(b - a).cross(cc - a), (cc - a).cross(d - a)]
                        } else {
                            [Vec3::ZERO; 2]
                        };
                    }
                });
        }
        let faces = &self.faces;
        self.normals.resize(m * n, Vec3::ZERO);
        self.normals
            .par_chunks_mut(m)
            .enumerate()
            .for_each(|(t, row)| {
                let face = |cs: usize, ct: usize| faces[ct * (m - 1) + cs];
                for (s, out) in row.iter_mut().enumerate() {
                    let mut sum = Vec3::ZERO;
                    // The point is corner a of cell (s,t): both triangles; b of
                    // (s−1,t): the first; c of (s−1,t−1): both; d of (s,t−1): the second.
                    if s + 1 < m && t + 1 < n {
                        let f = face(s, t);
                        sum += f[0] + f[1];
                    }
                    if s > 0 && t + 1 < n {
                        sum += face(s - 1, t)[0];
                    }
                    if s > 0 && t > 0 {
                        let f = face(s - 1, t - 1);
                        sum += f[0] + f[1];
                    }
                    if s + 1 < m && t > 0 {
                        sum += face(s, t - 1)[1];
                    }
                    *out = sum.try_normalize().unwrap_or_else(|| fabric.normal(s, t));
                }
            });
    }

    /// The fields a plan reads: midpoints and normals unless it is all
    /// ribbons, arc lengths only with fibers.
    fn compute(&mut self, fabric: &Fabric, normals: bool, arcs: bool) {
        use rayon::prelude::*;
        let (m, n) = (fabric.m(), fabric.n());
        let c = fabric.connectivity;
        if normals {
            self.normal_field(fabric);
        }
        if !arcs {
            return;
        }
        self.weft_arc.resize(m * n, 0.0);
        self.weft_arc
            .par_chunks_mut(m)
            .enumerate()
            .for_each(|(t, row)| {
                let mut length = 0.0;
                for (s, out) in row.iter_mut().enumerate() {
                    *out = length;
                    if c.weft(s, t) {
                        length += fabric.weft(s, t).distance(fabric.weft(s + 1, t));
                    }
                }
            });
        // Warp yarns run down columns: one pass per column, written by row
        // afterwards (columns in parallel would write strided).
        let columns: Vec<Vec<f32>> = (0..m)
            .into_par_iter()
            .map(|s| {
                let mut length = 0.0;
                (0..n)
                    .map(|t| {
                        let here = length;
                        if c.warp(s, t) {
                            length += fabric.warp(s, t).distance(fabric.warp(s, t + 1));
                        }
                        here
                    })
                    .collect()
            })
            .collect();
        self.warp_arc.resize(m * n, 0.0);
        for (s, column) in columns.iter().enumerate() {
            for (t, &a) in column.iter().enumerate() {
                self.warp_arc[t * m + s] = a;
            }
        }
    }
}

/// Split `slice` into consecutive pieces of the given lengths.
fn split_lengths<T>(mut rest: &mut [T], lengths: impl Iterator<Item = usize>) -> Vec<&mut [T]> {
    let mut out = Vec::new();
    for len in lengths {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(len);
        out.push(head);
        rest = tail;
    }
    out
}

/// Uniform Catmull–Rom weights at `u = k / per_link`: the position's and
/// the derivative's, for the control points `p0..p3`.
fn catmull_rom_weights(per_link: usize) -> Vec<([f32; 4], [f32; 4])> {
    (0..per_link)
        .map(|k| {
            let u = k as f32 / per_link as f32;
            let (u2, u3) = (u * u, u * u * u);
            (
                [
                    0.5 * (-u + 2.0 * u2 - u3),
                    0.5 * (2.0 - 5.0 * u2 + 3.0 * u3),
                    0.5 * (u + 4.0 * u2 - 3.0 * u3),
                    0.5 * (u3 - u2),
                ],
                [
                    0.5 * (-1.0 + 4.0 * u - 3.0 * u2),
                    0.5 * (-10.0 * u + 9.0 * u2),
                    0.5 * (1.0 + 8.0 * u - 9.0 * u2),
                    0.5 * (3.0 * u2 - 2.0 * u),
                ],
            )
        })
        .collect()
}

/// What every unit reads in one frame.
struct Frame<'a> {
    fabric: &'a Fabric<'a>,
    field: &'a Field,
    options: &'a Options,
    plan: &'a Plan,
    yarn_weights: Vec<([f32; 4], [f32; 4])>,
    fiber_weights: Vec<([f32; 4], [f32; 4])>,
    /// Tube ring offsets and normals in (up, side) coordinates.
    ring: Vec<(f32, f32, f32, f32)>,
}

impl<'a> Frame<'a> {
    fn new(fabric: &'a Fabric<'a>, field: &'a Field, options: &'a Options, plan: &'a Plan) -> Self {
        let sides = plan.tube_sides;
        let width = 0.5 * fabric.yarn_diameter_m;
        let height = width * options.tube_flatness;
        let ring = (0..sides)
            .map(|j| {
                let (sin, cos) = (std::f32::consts::TAU * j as f32 / sides as f32).sin_cos();
                // The normal of an ellipse x = a·cos, y = b·sin is ∝ (cos/a, sin/b).
                let (nu, ns) = (cos / height.max(1e-12), sin / width.max(1e-12));
                let len = (nu * nu + ns * ns).sqrt();
                (height * cos, width * sin, nu / len, ns / len)
            })
            .collect();
        Frame {
            fabric,
            field,
            options,
            plan,
            yarn_weights: catmull_rom_weights(plan.yarn_samples_per_link),
            fiber_weights: catmull_rom_weights(plan.fiber_samples_per_link),
            ring,
        }
    }

    /// Particle `i` along a run's yarn.
    fn at(&self, run: &Run, i: usize) -> Vec3 {
        if run.weft {
            self.fabric.weft(i, run.yarn)
        } else {
            self.fabric.warp(run.yarn, i)
        }
    }

    /// Does the link from particle `i` to `i + 1` of the run's yarn hold?
    fn linked(&self, run: &Run, i: usize) -> bool {
        if run.weft {
            self.fabric.connectivity.weft(i, run.yarn)
        } else {
            self.fabric.connectivity.warp(run.yarn, i)
        }
    }

    fn normal_at(&self, run: &Run, i: usize) -> Vec3 {
        let m = self.fabric.m();
        if run.weft {
            self.field.normals[run.yarn * m + i]
        } else {
            self.field.normals[i * m + run.yarn]
        }
    }

    /// Positions (and normals) of one triangle unit.
    #[inline(always)]
    fn fill_triangles(
        &self,
        curve: &mut Curve,
        unit: &Unit,
        positions: &mut [[f32; 3]],
        normals: &mut [[f32; 3]],
    ) {
        let m = self.fabric.m();
        match unit.kind {
            UnitKind::PanelRow { s0, s1, t, .. } => {
                let row = t * m;
                for (i, s) in (s0..s1).enumerate() {
                    positions[i] = self.field.mids[row + s].to_array();
                    normals[i] = self.field.normals[row + s].to_array();
                }
            }
            UnitKind::Yarn(run) => {
                let width = 0.5 * self.fabric.yarn_diameter_m;
                let ribbon = matches!(self.options.yarn_style, YarnStyle::Ribbon { .. });
                curve.sample(self, &run, &self.yarn_weights, !ribbon);
                match self.options.yarn_style {
                    YarnStyle::Tube => {
                        curve.frames();
                        let ring = &self.ring;
                        let sides = ring.len();
                        for (k, l) in curve.order() {
                            let (p, up, side) =
                                (curve.p.get(l), curve.up.get(l), curve.side.get(l));
                            let at = k * sides;
                            for (j, &(ou, os, nu, ns)) in ring.iter().enumerate() {
                                positions[at + j] = (p + up * ou + side * os).to_array();
                                normals[at + j] = (up * nu + side * ns).to_array();
                            }
                        }
                    }
                    YarnStyle::Ribbon { eye } => {
                        curve.ribbons(eye);
                        // `up` holds the direction across, `side` the face normal.
                        for (k, l) in curve.order() {
                            let (p, across, face) =
                                (curve.p.get(l), curve.up.get(l), curve.side.get(l));
                            positions[2 * k] = (p - across * width).to_array();
                            positions[2 * k + 1] = (p + across * width).to_array();
                            normals[2 * k] = face.to_array();
                            normals[2 * k + 1] = face.to_array();
                        }
                    }
                }
            }
            UnitKind::Fibers { .. } => unreachable!("fibers are line units"),
        }
    }

    /// Positions of one line unit: its fibers wound around the yarn's
    /// centreline at 0.3 of its diameter with `twist_per_m` turns per metre
    /// of yarn (S or Z), the twist continuous across patch borders (arc
    /// length counts from the yarn's first particle).
    #[inline(always)]
    fn fill_lines(&self, curve: &mut Curve, unit: &Unit, positions: &mut [[f32; 3]]) {
        let UnitKind::Fibers {
            run,
            samples: count_along,
        } = unit.kind
        else {
            unreachable!("only fibers are line units");
        };
        let m = self.fabric.m();
        let radius = 0.3 * self.fabric.yarn_diameter_m;
        let turn = match self.options.twist {
            Twist::Z => 1.0,
            Twist::S => -1.0,
        } * std::f32::consts::TAU
            * self.options.twist_per_m;
        let count = self.plan.fibers;
        // Each fiber's phase as a rotation, so a sample needs one sin_cos.
        let phases: Vec<(f32, f32)> = (0..count)
            .map(|f| (std::f32::consts::TAU * f as f32 / count as f32).sin_cos())
            .collect();
        let mut length = if run.weft {
            self.field.weft_arc[run.yarn * m + run.first]
        } else {
            self.field.warp_arc[run.first * m + run.yarn]
        };
        curve.sample(self, &run, &self.fiber_weights, true);
        curve.frames();
        let mut previous: Option<Vec3> = None;
        // In order along the yarn: the arc length accumulates.
        for (k, l) in curve.order() {
            let p = curve.p.get(l);
            if let Some(before) = previous {
                length += p.distance(before);
            }
            previous = Some(p);
            let (up, side) = (curve.up.get(l), curve.side.get(l));
            let (sin, cos) = (turn * length).sin_cos();
            for (f, &(ps, pc)) in phases.iter().enumerate() {
                // cos and sin of (phase + twist angle).
                let (c, s) = (pc * cos - ps * sin, ps * cos + pc * sin);
                positions[f * count_along + k] = (p + (up * c + side * s) * radius).to_array();
            }
        }
    }
}

avx2_dispatch! {
    /// [`Frame::fill_triangles`], vectorized 16 or 8 lanes wide where the CPU can.
    fn fill_triangles => fill_triangles_in(frame: &Frame, curve: &mut Curve, unit: &Unit, positions: &mut [[f32; 3]], normals: &mut [[f32; 3]])
}

avx2_dispatch! {
    fn fill_lines => fill_lines_in(frame: &Frame, curve: &mut Curve, unit: &Unit, positions: &mut [[f32; 3]])
}

#[inline(always)]
fn fill_triangles_in(
    frame: &Frame,
    curve: &mut Curve,
    unit: &Unit,
    positions: &mut [[f32; 3]],
    normals: &mut [[f32; 3]],
) {
    frame.fill_triangles(curve, unit, positions, normals)
}

#[inline(always)]
fn fill_lines_in(frame: &Frame, curve: &mut Curve, unit: &Unit, positions: &mut [[f32; 3]]) {
    frame.fill_lines(curve, unit, positions)
}

/// A point on a yarn's centreline.
#[derive(Clone, Copy)]
struct Sample {
    p: Vec3,
    /// The curve's derivative (not normalized).
    d: Vec3,
    /// The link the sample lies on, the tangent where `d` vanishes.
    chord: Vec3,
    /// The fabric normal there (not normalized).
    normal: Vec3,
}

impl Sample {
    fn tangent(&self) -> Vec3 {
        self.d
            .try_normalize()
            .unwrap_or_else(|| self.chord.normalize_or(Vec3::X))
    }
}

/// Three coordinate arrays.
#[derive(Default)]
struct Soa {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
}

impl Soa {
    fn resize(&mut self, len: usize) {
        for c in [&mut self.x, &mut self.y, &mut self.z] {
            c.resize(len, 0.0);
        }
    }

    #[inline(always)]
    fn get(&self, l: usize) -> Vec3 {
        Vec3::new(self.x[l], self.y[l], self.z[l])
    }

    #[inline(always)]
    fn set(&mut self, l: usize, v: Vec3) {
        (self.x[l], self.y[l], self.z[l]) = (v.x, v.y, v.z);
    }
}

/// Each element of `(x, y, z)` over its length, as glam's `try_normalize`
/// computes it, with `ok[l]` whether that succeeded (a finite, non-zero
/// reciprocal length). Returns whether all did.
#[inline(always)]
fn normalize_all(x: &mut [f32], y: &mut [f32], z: &mut [f32], ok: &mut [bool]) -> bool {
    let n = x.len();
    let (y, z, ok) = (&mut y[..n], &mut z[..n], &mut ok[..n]);
    let mut all = true;
    for l in 0..n {
        let r = 1.0 / (x[l] * x[l] + y[l] * y[l] + z[l] * z[l]).sqrt();
        x[l] *= r;
        y[l] *= r;
        z[l] *= r;
        ok[l] = r.is_finite() && r > 0.0;
        all &= ok[l];
    }
    all
}

/// Sample indices `k` along a [`Curve`] in order, with their lanes.
struct Order {
    links: usize,
    per_link: usize,
    i: usize,
    j: usize,
}

impl Iterator for Order {
    type Item = (usize, usize);

    #[inline(always)]
    fn next(&mut self) -> Option<(usize, usize)> {
        let (i, j) = (self.i, self.j);
        if i > self.links {
            return None;
        }
        if i == self.links {
            // The final sample.
            self.i += 1;
            let end = self.links * self.per_link;
            return Some((end, end));
        }
        self.j += 1;
        if self.j == self.per_link {
            (self.i, self.j) = (i + 1, 0);
        }
        Some((i * self.per_link + j, j * self.links + i))
    }
}

/// One run's curve, sampled as a structure of arrays so that every step is
/// a loop over plain `f32` slices that the compiler vectorizes: the curve
/// is a 4-tap filter over the run's particles (uniform Catmull–Rom at a
/// fixed `u` per sub-sample), the normalizations run in vector lanes.
/// Kept per thread and reused from run to run.
///
/// Layout: sample `k = i·per_link + j` (link `i`, sub-sample `j`) lives at
/// lane `j·links + i`; the run's last particle, the final sample, at lane
/// `per_link·links`.
#[derive(Default)]
struct Curve {
    links: usize,
    per_link: usize,
    /// The run's particles with one control point before and one after:
    /// the yarn's neighbours where it continues past the run (so runs split
    /// at patch borders meet smoothly), mirrored end points where it does not.
    q: Soa,
    /// Fabric normals at the run's particles.
    n: Soa,
    p: Soa,
    /// The curve's derivative.
    d: Soa,
    normal: Soa,
    /// The unit tangent.
    t: Soa,
    /// The frame across the yarn (tubes, fibers), or across and face (ribbons).
    up: Soa,
    side: Soa,
    ok: Vec<bool>,
    ok2: Vec<bool>,
}

impl Curve {
    /// Every sample in order along the yarn as (k, lane).
    #[inline(always)]
    fn order(&self) -> Order {
        Order {
            links: self.links,
            per_link: self.per_link,
            i: 0,
            j: 0,
        }
    }

    /// The sample at a lane, for the scalar fallbacks.
    fn sample_at(&self, l: usize) -> Sample {
        let i = if l == self.links * self.per_link {
            self.links - 1
        } else {
            l % self.links
        };
        Sample {
            p: self.p.get(l),
            d: self.d.get(l),
            chord: self.q.get(i + 2) - self.q.get(i + 1),
            normal: self.normal.get(l),
        }
    }

    /// Positions, derivatives and interpolated normals of every sample.
    #[inline(always)]
    /// Without `normals` (ribbons) the fabric normals are neither read
    /// nor interpolated.
    fn sample(
        &mut self,
        frame: &Frame,
        run: &Run,
        weights: &[([f32; 4], [f32; 4])],
        normals: bool,
    ) {
        let links = run.last - run.first;
        let per_link = weights.len();
        (self.links, self.per_link) = (links, per_link);
        let len = if run.weft {
            frame.fabric.m()
        } else {
            frame.fabric.n()
        };
        self.q.resize(links + 3);
        self.n.resize(links + 1);
        for (i, particle) in (run.first..=run.last).enumerate() {
            self.q.set(i + 1, frame.at(run, particle));
        }
        if normals {
            for (i, particle) in (run.first..=run.last).enumerate() {
                self.n.set(i, frame.normal_at(run, particle));
            }
        }
        let (first, last) = (run.first, run.last);
        let before = if first > 0 && frame.linked(run, first - 1) {
            frame.at(run, first - 1)
        } else {
            2.0 * self.q.get(1) - self.q.get(2)
        };
        let after = if last + 1 < len && frame.linked(run, last) {
            frame.at(run, last + 1)
        } else {
            2.0 * self.q.get(links + 1) - self.q.get(links)
        };
        self.q.set(0, before);
        self.q.set(links + 2, after);
        let lanes = links * per_link + 1;
        for soa in [&mut self.p, &mut self.d, &mut self.normal] {
            soa.resize(lanes);
        }
        self.ok.resize(lanes, false);
        self.ok2.resize(lanes, false);
        for (j, &(w, dw)) in weights.iter().enumerate() {
            let u = j as f32 / per_link as f32;
            let lanes = j * links..(j + 1) * links;
            for (q, n, p, d, normal) in [
                (
                    &self.q.x,
                    &self.n.x,
                    &mut self.p.x,
                    &mut self.d.x,
                    &mut self.normal.x,
                ),
                (
                    &self.q.y,
                    &self.n.y,
                    &mut self.p.y,
                    &mut self.d.y,
                    &mut self.normal.y,
                ),
                (
                    &self.q.z,
                    &self.n.z,
                    &mut self.p.z,
                    &mut self.d.z,
                    &mut self.normal.z,
                ),
            ] {
                let (p, d, normal) = (
                    &mut p[lanes.clone()],
                    &mut d[lanes.clone()],
                    &mut normal[lanes.clone()],
                );
                let (q0, q1, q2, q3) = (
                    &q[0..links],
                    &q[1..links + 1],
                    &q[2..links + 2],
                    &q[3..links + 3],
                );
                let (n1, n2) = (&n[0..links], &n[1..links + 1]);
                for i in 0..links {
                    p[i] = w[0] * q0[i] + w[1] * q1[i] + w[2] * q2[i] + w[3] * q3[i];
                    d[i] = dw[0] * q0[i] + dw[1] * q1[i] + dw[2] * q2[i] + dw[3] * q3[i];
                }
                if normals {
                    for i in 0..links {
                        normal[i] = n1[i] + (n2[i] - n1[i]) * u;
                    }
                }
            }
        }
        // The final sample: the last particle, its tangent along the last link.
        let end = links * per_link;
        self.p.set(end, self.q.get(links + 1));
        self.d.set(end, self.q.get(links + 2) - self.q.get(links));
        self.normal.set(end, self.n.get(links));
    }

    /// `t` the unit tangent, where `d` can be normalized (`ok`).
    #[inline(always)]
    fn tangents(&mut self) -> bool {
        let lanes = self.d.x.len();
        for soa in [&mut self.t, &mut self.up, &mut self.side] {
            soa.resize(lanes);
        }
        self.t.x.copy_from_slice(&self.d.x);
        self.t.y.copy_from_slice(&self.d.y);
        self.t.z.copy_from_slice(&self.d.z);
        normalize_all(&mut self.t.x, &mut self.t.y, &mut self.t.z, &mut self.ok)
    }

    /// `side = t × up`, glam's cross product lane by lane.
    #[inline(always)]
    fn cross_t_up_into_side(&mut self) {
        let lanes = self.t.x.len();
        let (tx, ty, tz) = (&self.t.x[..lanes], &self.t.y[..lanes], &self.t.z[..lanes]);
        let (ux, uy, uz) = (
            &self.up.x[..lanes],
            &self.up.y[..lanes],
            &self.up.z[..lanes],
        );
        let (sx, sy, sz) = (
            &mut self.side.x[..lanes],
            &mut self.side.y[..lanes],
            &mut self.side.z[..lanes],
        );
        for l in 0..lanes {
            sx[l] = ty[l] * uz[l] - uy[l] * tz[l];
            sy[l] = tz[l] * ux[l] - uz[l] * tx[l];
            sz[l] = tx[l] * uy[l] - ux[l] * ty[l];
        }
    }

    /// Per sample the unit tangent `t` and the [`frame`] across it in `up`
    /// and `side`; samples the vector path cannot normalize take the scalar
    /// one with its fallbacks.
    #[inline(always)]
    fn frames(&mut self) {
        let tangents = self.tangents();
        let lanes = self.t.x.len();
        {
            let (tx, ty, tz) = (&self.t.x[..lanes], &self.t.y[..lanes], &self.t.z[..lanes]);
            let (nx, ny, nz) = (
                &self.normal.x[..lanes],
                &self.normal.y[..lanes],
                &self.normal.z[..lanes],
            );
            let (ux, uy, uz) = (
                &mut self.up.x[..lanes],
                &mut self.up.y[..lanes],
                &mut self.up.z[..lanes],
            );
            for l in 0..lanes {
                // The normal made perpendicular to the tangent.
                let along = nx[l] * tx[l] + ny[l] * ty[l] + nz[l] * tz[l];
                ux[l] = nx[l] - tx[l] * along;
                uy[l] = ny[l] - ty[l] * along;
                uz[l] = nz[l] - tz[l] * along;
            }
        }
        let ups = normalize_all(
            &mut self.up.x,
            &mut self.up.y,
            &mut self.up.z,
            &mut self.ok2,
        );
        self.cross_t_up_into_side();
        if tangents && ups {
            return;
        }
        for l in 0..lanes {
            if !(self.ok[l] && self.ok2[l]) {
                let q = self.sample_at(l);
                let t = q.tangent();
                let (up, side) = frame(t, q.normal);
                self.t.set(l, t);
                self.up.set(l, up);
                self.side.set(l, side);
            }
        }
    }

    /// Per sample a ribbon's direction across in `up` (across the yarn and
    /// the view ray to `eye`, so its face turns to the eye) and its unit
    /// face normal in `side`.
    #[inline(always)]
    fn ribbons(&mut self, eye: Vec3) {
        let tangents = self.tangents();
        let lanes = self.t.x.len();
        {
            // t × (eye − p), glam's cross product.
            let (tx, ty, tz) = (&self.t.x[..lanes], &self.t.y[..lanes], &self.t.z[..lanes]);
            let (px, py, pz) = (&self.p.x[..lanes], &self.p.y[..lanes], &self.p.z[..lanes]);
            let (ax, ay, az) = (
                &mut self.up.x[..lanes],
                &mut self.up.y[..lanes],
                &mut self.up.z[..lanes],
            );
            for l in 0..lanes {
                let (ex, ey, ez) = (eye.x - px[l], eye.y - py[l], eye.z - pz[l]);
                ax[l] = ty[l] * ez - ey * tz[l];
                ay[l] = tz[l] * ex - ez * tx[l];
                az[l] = tx[l] * ey - ex * ty[l];
            }
        }
        let acrosses = normalize_all(
            &mut self.up.x,
            &mut self.up.y,
            &mut self.up.z,
            &mut self.ok2,
        );
        {
            // face = across × t; unit, since across is perpendicular to the unit t.
            let (tx, ty, tz) = (&self.t.x[..lanes], &self.t.y[..lanes], &self.t.z[..lanes]);
            let (ax, ay, az) = (
                &self.up.x[..lanes],
                &self.up.y[..lanes],
                &self.up.z[..lanes],
            );
            let (fx, fy, fz) = (
                &mut self.side.x[..lanes],
                &mut self.side.y[..lanes],
                &mut self.side.z[..lanes],
            );
            for l in 0..lanes {
                fx[l] = ay[l] * tz[l] - ty[l] * az[l];
                fy[l] = az[l] * tx[l] - tz[l] * ax[l];
                fz[l] = ax[l] * ty[l] - tx[l] * ay[l];
            }
        }
        if tangents && acrosses {
            return;
        }
        for l in 0..lanes {
            if !(self.ok[l] && self.ok2[l]) {
                let q = self.sample_at(l);
                let t = q.tangent();
                // Seen along the yarn, any direction across will do.
                let across = t
                    .cross(eye - q.p)
                    .try_normalize()
                    .unwrap_or_else(|| t.any_orthonormal_vector());
                self.up.set(l, across);
                self.side.set(l, across.cross(t));
            }
        }
    }
}

/// An orthonormal frame across the unit `tangent`: `up` along the fabric
/// normal (any length) made perpendicular to it, `side` across.
fn frame(tangent: Vec3, normal: Vec3) -> (Vec3, Vec3) {
    let up = (normal - tangent * normal.dot(tangent))
        .try_normalize()
        .unwrap_or_else(|| tangent.any_orthonormal_vector());
    (up, tangent.cross(up))
}

fn run_colour(fabric: &Fabric, run: &Run) -> [u8; 4] {
    rgba(if run.weft {
        fabric.draft.weft_colour(run.yarn)
    } else {
        fabric.draft.warp_colour(run.yarn)
    })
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
    pub fn new(fabric: &Fabric, patches: &[Patch], options: &Options) -> Tessellation {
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
    pub fn update(&mut self, fabric: &Fabric, patches: &[Patch], options: &Options) -> bool {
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
    pub fn rebuild(&mut self, fabric: &Fabric, patches: &[Patch], options: &Options) {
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

    /// Units, their sizes, and every buffer but positions and normals.
    fn build_topology(&mut self, fabric: &Fabric) {
        use rayon::prelude::*;
        let plan = &self.plan;
        let (m, n) = (plan.m, plan.n);
        let c = fabric.connectivity;
        let ring = plan.ring();
        let quads = if plan.ribbons { 1 } else { ring };
        let mut triangle_units = Vec::new();
        let mut line_units = Vec::new();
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
                        triangle_units.push(unit(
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
                        triangle_units.push(unit(
                            UnitKind::Yarn(run),
                            samples * ring,
                            6 * quads * (samples - 1),
                        ));
                    }
                }
                Scale::Fiber => {
                    for run in runs(fabric, region) {
                        let samples = (run.last - run.first) * plan.fiber_samples_per_link + 1;
                        line_units.push(unit(
                            UnitKind::Fibers { run, samples },
                            plan.fibers * samples,
                            0,
                        ));
                    }
                }
            }
        }
        let mut total = 0u32;
        for u in triangle_units.iter_mut() {
            u.first_vertex = total;
            total += u.vertices as u32;
        }
        let mut lines_total = 0u32;
        let mut strip_offsets = vec![0u32];
        for u in line_units.iter_mut() {
            u.first_vertex = lines_total;
            let UnitKind::Fibers { samples, .. } = u.kind else {
                unreachable!()
            };
            for _ in 0..plan.fibers {
                lines_total += samples as u32;
                strip_offsets.push(lines_total);
            }
        }
        let (vertices, indices) = (
            total as usize,
            triangle_units.iter().map(|u| u.indices).sum::<usize>(),
        );
        let tri = &mut self.geometry.triangles;
        tri.positions.clear();
        tri.positions.resize(vertices, [0.0; 3]);
        tri.normals.clear();
        tri.normals.resize(vertices, [0.0; 3]);
        tri.colors.clear();
        tri.colors.resize(vertices, [0; 4]);
        tri.uvs.clear();
        tri.uvs.resize(vertices, [0.0; 2]);
        tri.indices.clear();
        tri.indices.resize(indices, 0);
        let draft = fabric.draft;
        let per_link = plan.yarn_samples_per_link;
        let colors = split_lengths(&mut tri.colors, triangle_units.iter().map(|u| u.vertices));
        let uvs = split_lengths(&mut tri.uvs, triangle_units.iter().map(|u| u.vertices));
        let index_slices =
            split_lengths(&mut tri.indices, triangle_units.iter().map(|u| u.indices));
        triangle_units
            .par_iter()
            .zip(colors)
            .zip(uvs)
            .zip(index_slices)
            .for_each(|(((u, colors), uvs), indices)| {
                let base = u.first_vertex;
                match u.kind {
                    UnitKind::PanelRow {
                        s0,
                        s1,
                        t,
                        cells_s1,
                        has_cells,
                    } => {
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
                            let w = (s1 - s0) as u32;
                            let mut k = 0;
                            for s in s0..cells_s1 {
                                if c.cell_intact(s, t) {
                                    // Counter-clockwise seen from the face
                                    // (+z of the fabric frame): (a,b,c), (a,c,d).
                                    let a = base + (s - s0) as u32;
                                    let (b, cc, d) = (a + 1, a + w + 1, a + w);
                                    indices[k..k + 6].copy_from_slice(&[a, b, cc, a, cc, d]);
                                    k += 6;
                                }
                            }
                        }
                    }
                    UnitKind::Yarn(run) => {
                        let colour = run_colour(fabric, &run);
                        colors.fill(colour);
                        let along = if run.weft {
                            (m - 1) as f32
                        } else {
                            (n - 1) as f32
                        };
                        let ring = ring as u32;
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
                        // A ribbon is an open strip (one quad per sample step); a tube closes.
                        let samples = (u.vertices / ring as usize) as u32;
                        let mut at = 0;
                        for k in 0..samples - 1 {
                            for j in 0..quads as u32 {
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
                    UnitKind::Fibers { .. } => unreachable!("fibers are line units"),
                }
            });
        let lines = &mut self.geometry.lines;
        lines.positions.clear();
        lines.positions.resize(lines_total as usize, [0.0; 3]);
        lines.colors.clear();
        lines.colors.reserve(lines_total as usize);
        for u in &line_units {
            let UnitKind::Fibers { run, .. } = u.kind else {
                unreachable!()
            };
            lines
                .colors
                .extend(std::iter::repeat_n(run_colour(fabric, &run), u.vertices));
        }
        lines.strip_offsets = strip_offsets;
        self.triangle_units = triangle_units;
        self.line_units = line_units;
    }

    /// Positions and normals of every unit, in parallel.
    fn refresh(&mut self, fabric: &Fabric, options: &Options) {
        use rayon::prelude::*;
        let normals = self.plan.patches.iter().any(|&(_, scale)| {
            scale == Scale::Panel || scale == Scale::Fiber || !self.plan.ribbons
        });
        self.field
            .compute(fabric, normals, !self.line_units.is_empty());
        let frame = Frame::new(fabric, &self.field, options, &self.plan);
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
