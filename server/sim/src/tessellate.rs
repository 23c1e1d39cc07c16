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

/// A fabric ready to tessellate: its per-point smooth normals computed once
/// per frame (every scale and every patch reads the same field, so patches
/// side by side shade alike).
pub struct Prepared<'a> {
    pub fabric: Fabric<'a>,
    /// Per weave point (row-major): the area-weighted normal of the intact
    /// cells around it.
    pub normals: Vec<Vec3>,
}

impl<'a> Fabric<'a> {
    /// Compute the normal field: each intact cell's two triangle normals
    /// once (area-weighted), then per point the sum of those it touches.
    pub fn prepare(self) -> Prepared<'a> {
        use rayon::prelude::*;
        let (m, n) = (self.m(), self.n());
        let mids: Vec<Vec3> = (0..m * n)
            .into_par_iter()
            .map(|i| self.particles.point(i % m, i / m))
            .collect();
        // Per cell: the face vectors of its triangles (a,b,c) and (a,c,d),
        // zero where the cell is torn.
        let faces: Vec<[Vec3; 2]> = (0..(m - 1) * (n - 1))
            .into_par_iter()
            .map(|i| {
                let (s, t) = (i % (m - 1), i / (m - 1));
                if !self.connectivity.cell_intact(s, t) {
                    return [Vec3::ZERO; 2];
                }
                let [a, b, c, d] = [
                    mids[t * m + s],
                    mids[t * m + s + 1],
                    mids[(t + 1) * m + s + 1],
                    mids[(t + 1) * m + s],
                ];
                [(b - a).cross(c - a), (c - a).cross(d - a)]
            })
            .collect();
        let normals = (0..m * n)
            .into_par_iter()
            .map(|i| {
                let (s, t) = (i % m, i / m);
                let face = |cs: usize, ct: usize| faces[ct * (m - 1) + cs];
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
                sum.try_normalize().unwrap_or_else(|| self.normal(s, t))
            })
            .collect();
        Prepared {
            fabric: self,
            normals,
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

/// The two triangles of cell `(s,t)`, as weave points, counter-clockwise
/// seen from the face (+z of the fabric frame).
fn cell_triangles(s: usize, t: usize) -> [[(usize, usize); 3]; 2] {
    let (a, b, c, d) = ((s, t), (s + 1, t), (s + 1, t + 1), (s, t + 1));
    [[a, b, c], [a, c, d]]
}

/// Panel quads over `region`: a vertex per weave point of the region and of
/// the row and column past it (so border cells close, and patches side by
/// side meet at identical positions), two triangles per intact cell whose
/// lower corner is in the region, smooth normals, UVs over the whole fabric,
/// and the colour of the yarn on top (the drawdown).
pub fn panel(prepared: &Prepared, region: Region, out: &mut TriangleMesh) {
    let fabric = &prepared.fabric;
    let (m, n) = (fabric.m(), fabric.n());
    let (s1, t1) = ((region.s1 + 1).min(m), (region.t1 + 1).min(n));
    let w = s1 - region.s0;
    let base = out.positions.len() as u32;
    let index = |(s, t): (usize, usize)| base + ((t - region.t0) * w + (s - region.s0)) as u32;
    for t in region.t0..t1 {
        for s in region.s0..s1 {
            out.positions.push(fabric.particles.point(s, t).to_array());
            out.normals.push(prepared.normals[t * m + s].to_array());
            out.uvs
                .push([s as f32 / (m - 1) as f32, t as f32 / (n - 1) as f32]);
            let warp_on_top = fabric.draft.get(s as i64, t as i64);
            out.colors.push(rgba(if warp_on_top {
                fabric.draft.warp_colour(s)
            } else {
                fabric.draft.weft_colour(t)
            }));
        }
    }
    for t in region.t0..region.t1.min(n - 1) {
        for s in region.s0..region.s1.min(m - 1) {
            if fabric.connectivity.cell_intact(s, t) {
                for tri in cell_triangles(s, t) {
                    out.indices.extend(tri.map(index));
                }
            }
        }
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

/// Particle `i` along a run's yarn.
fn yarn_point(fabric: &Fabric, run: &Run, i: usize) -> Vec3 {
    if run.weft {
        fabric.weft(i, run.yarn)
    } else {
        fabric.warp(run.yarn, i)
    }
}

/// Does the link from particle `i` to `i + 1` of the run's yarn hold?
fn yarn_linked(fabric: &Fabric, run: &Run, i: usize) -> bool {
    if run.weft {
        fabric.connectivity.weft(i, run.yarn)
    } else {
        fabric.connectivity.warp(run.yarn, i)
    }
}

/// Samples along a run: uniform Catmull–Rom through its
/// particles, using the neighbours beyond the run's ends where the yarn
/// continues (so runs split at patch borders meet smoothly) and mirrored
/// end points where it does not. Returns (position, tangent, fabric normal).
fn sample_run(prepared: &Prepared, run: &Run, per_link: usize) -> Vec<(Vec3, Vec3, Vec3)> {
    let fabric = &prepared.fabric;
    let m = fabric.m();
    let len = if run.weft { fabric.m() } else { fabric.n() };
    let at = |i: usize| yarn_point(fabric, run, i);
    let before = |i: usize| {
        if i > 0 && yarn_linked(fabric, run, i - 1) {
            at(i - 1)
        } else {
            2.0 * at(i) - at(i + 1)
        }
    };
    let after = |i: usize| {
        if i + 2 < len && yarn_linked(fabric, run, i + 1) {
            at(i + 2)
        } else {
            2.0 * at(i + 1) - at(i)
        }
    };
    let normal_at = |i: usize| {
        if run.weft {
            prepared.normals[run.yarn * m + i]
        } else {
            prepared.normals[i * m + run.yarn]
        }
    };
    let mut out = Vec::with_capacity((run.last - run.first) * per_link + 1);
    for i in run.first..run.last {
        let (p0, p1, p2, p3) = (before(i), at(i), at(i + 1), after(i));
        let (n1, n2) = (normal_at(i), normal_at(i + 1));
        for k in 0..per_link {
            let u = k as f32 / per_link as f32;
            let (u2, u3) = (u * u, u * u * u);
            let p = 0.5
                * ((2.0 * p1)
                    + (p2 - p0) * u
                    + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * u2
                    + (3.0 * p1 - p0 - 3.0 * p2 + p3) * u3);
            let d = 0.5
                * ((p2 - p0)
                    + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * (2.0 * u)
                    + (3.0 * p1 - p0 - 3.0 * p2 + p3) * (3.0 * u2));
            out.push((
                p,
                d.normalize_or(p2 - p1),
                n1.lerp(n2, u).normalize_or(Vec3::Z),
            ));
        }
    }
    let last = run.last;
    let tangent = (after(last - 1) - at(last - 1)).normalize_or(Vec3::X);
    out.push((at(last), tangent, normal_at(last)));
    out
}

/// An orthonormal frame across the yarn: `up` along the fabric normal made
/// perpendicular to the tangent, `side` across.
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

/// Yarn tubes over `region`: an elliptical tube (half the yarn diameter
/// wide, `tube_flatness` times that high) along every run. Runs are built in
/// parallel and appended in order.
pub fn yarns(prepared: &Prepared, region: Region, options: &Options, out: &mut TriangleMesh) {
    use rayon::prelude::*;
    let fabric = &prepared.fabric;
    let sides = options.tube_sides.max(3);
    let per_link = options.yarn_samples_per_link.max(1);
    let width = 0.5 * fabric.yarn_diameter_m;
    let height = width * options.tube_flatness;
    let (m, n) = (fabric.m(), fabric.n());
    // Ring offsets and normals in (up, side) coordinates, once.
    let ring: Vec<(f32, f32, f32, f32)> = (0..sides)
        .map(|j| {
            let (sin, cos) = (std::f32::consts::TAU * j as f32 / sides as f32).sin_cos();
            // The normal of an ellipse x = a·cos, y = b·sin is ∝ (cos/a, sin/b).
            let (nu, ns) = (cos / height.max(1e-12), sin / width.max(1e-12));
            let len = (nu * nu + ns * ns).sqrt();
            (height * cos, width * sin, nu / len, ns / len)
        })
        .collect();
    let pieces: Vec<TriangleMesh> = runs(fabric, region)
        .par_iter()
        .map(|run| {
            let samples = sample_run(prepared, run, per_link);
            let mut piece = TriangleMesh::default();
            let colour = run_colour(fabric, run);
            let along = if run.weft {
                (m - 1) as f32
            } else {
                (n - 1) as f32
            };
            let ring_len = match options.yarn_style {
                YarnStyle::Tube => sides,
                YarnStyle::Ribbon { .. } => 2,
            };
            for (k, &(p, tangent, normal)) in samples.iter().enumerate() {
                let v = (run.first as f32 + k as f32 / per_link as f32) / along;
                match options.yarn_style {
                    YarnStyle::Tube => {
                        let (up, side) = frame(tangent, normal);
                        for (j, &(ou, os, nu, ns)) in ring.iter().enumerate() {
                            piece.positions.push((p + up * ou + side * os).to_array());
                            piece.normals.push((up * nu + side * ns).to_array());
                            piece.colors.push(colour);
                            piece.uvs.push([j as f32 / sides as f32, v]);
                        }
                    }
                    YarnStyle::Ribbon { eye } => {
                        // Across the yarn and across the view ray, so the
                        // ribbon's face turns to the eye.
                        let to_eye = (eye - p).normalize_or(normal);
                        let across = tangent
                            .cross(to_eye)
                            .try_normalize()
                            .unwrap_or_else(|| frame(tangent, normal).1);
                        let face = across.cross(tangent).normalize_or(normal);
                        for (j, sign) in [-1.0f32, 1.0].into_iter().enumerate() {
                            piece
                                .positions
                                .push((p + across * (sign * width)).to_array());
                            piece.normals.push(face.to_array());
                            piece.colors.push(colour);
                            piece.uvs.push([j as f32, v]);
                        }
                    }
                }
            }
            let ring_len = ring_len as u32;
            // A ribbon is an open strip (one quad per sample step); a tube closes.
            let quads = if ring_len == 2 { 1 } else { ring_len };
            for k in 0..samples.len() as u32 - 1 {
                for j in 0..quads {
                    let j1 = (j + 1) % ring_len;
                    let (a, b, c, d) = (
                        k * ring_len + j,
                        k * ring_len + j1,
                        (k + 1) * ring_len + j1,
                        (k + 1) * ring_len + j,
                    );
                    piece.indices.extend([a, d, c, a, c, b]);
                }
            }
            piece
        })
        .collect();
    for piece in pieces {
        let base = out.positions.len() as u32;
        out.positions.extend(piece.positions);
        out.normals.extend(piece.normals);
        out.colors.extend(piece.colors);
        out.uvs.extend(piece.uvs);
        out.indices
            .extend(piece.indices.into_iter().map(|i| i + base));
    }
}

/// Twisted fibers over `region`: `fibers` line strips per run, each wound
/// around the yarn's centreline at 0.3 of its diameter with `twist_per_m`
/// turns per metre of yarn (S or Z). Runs are built in parallel.
pub fn fibers(prepared: &Prepared, region: Region, options: &Options, out: &mut LineStrips) {
    use rayon::prelude::*;
    let fabric = &prepared.fabric;
    let radius = 0.3 * fabric.yarn_diameter_m;
    let sign = match options.twist {
        Twist::Z => 1.0,
        Twist::S => -1.0,
    };
    let count = options.fibers.max(1);
    let pieces: Vec<(Vec<[f32; 3]>, [u8; 4], usize)> = runs(fabric, region)
        .par_iter()
        .map(|run| {
            let samples = sample_run(prepared, run, options.fiber_samples_per_link.max(1));
            // Arc length from the yarn's first particle, so the twist is
            // continuous across patch borders.
            let start = (0..run.first)
                .filter(|&i| yarn_linked(fabric, run, i))
                .map(|i| yarn_point(fabric, run, i).distance(yarn_point(fabric, run, i + 1)))
                .sum::<f32>();
            let mut arc = Vec::with_capacity(samples.len());
            let mut length = start;
            for (k, s) in samples.iter().enumerate() {
                if k > 0 {
                    length += s.0.distance(samples[k - 1].0);
                }
                arc.push(length);
            }
            let frames: Vec<(Vec3, Vec3, Vec3)> = samples
                .iter()
                .map(|&(p, tangent, normal)| {
                    let (up, side) = frame(tangent, normal);
                    (p, up, side)
                })
                .collect();
            let mut positions = Vec::with_capacity(count * samples.len());
            for f in 0..count {
                let phase = std::f32::consts::TAU * f as f32 / count as f32;
                for (&(p, up, side), &a) in frames.iter().zip(&arc) {
                    let (sin, cos) =
                        (phase + sign * std::f32::consts::TAU * options.twist_per_m * a).sin_cos();
                    positions.push((p + (up * cos + side * sin) * radius).to_array());
                }
            }
            (positions, run_colour(fabric, run), samples.len())
        })
        .collect();
    for (positions, colour, per_strip) in pieces {
        for strip in positions.chunks(per_strip) {
            out.positions.extend_from_slice(strip);
            out.colors.extend(std::iter::repeat_n(colour, strip.len()));
            out.strip_offsets.push(out.positions.len() as u32);
        }
    }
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

/// Tessellate every patch at its scale.
pub fn tessellate(fabric: &Fabric, patches: &[Patch], options: &Options) -> Geometry {
    let prepared = fabric.prepare();
    let mut g = Geometry::default();
    for p in patches {
        match p.scale {
            Scale::Panel => panel(&prepared, p.region, &mut g.triangles),
            Scale::Yarn => yarns(&prepared, p.region, options, &mut g.triangles),
            Scale::Fiber => fibers(&prepared, p.region, options, &mut g.lines),
        }
    }
    g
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
