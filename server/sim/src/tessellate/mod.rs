//! Tessellation by level of detail (docs/model.md, "Level of detail"): particles carry no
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

//!
//! The files: `view.rs` ([`FabricView`], what is read), `lod.rs` (patches
//! and scales), `runs.rs` (yarn runs between torn links),
//! `tessellation.rs` ([`Tessellation`] and its plan), `topology.rs` (the
//! buffers a plan fixes), `field.rs` (midpoints and normals per frame),
//! `fill.rs` (positions and normals per unit), `curve.rs` (a run's
//! sampled curve, tubes, ribbons and fibers).

mod curve;
mod field;
mod fill;
mod lod;
mod runs;
mod tessellation;
mod topology;
mod view;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::connectivity::Connectivity;
use crate::draft::{Draft, Rgb};
use crate::solver::Particles;

pub use lod::{Lod, Patch, choose, patch_vertices};
pub use runs::{Run, drawdown_texture, runs};
pub use tessellation::Tessellation;
pub use view::FabricView;

// The files' items, for one another (each file `use super::*`).
use curve::*;
use field::*;
use fill::*;
use runs::run_colour;
use tessellation::*;

/// The three scales of docs/model.md, "Level of detail", coarsest first.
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

/// Tessellate every patch at its scale (one frame, nothing kept).
pub fn tessellate(fabric: &FabricView, patches: &[Patch], options: &Options) -> Geometry {
    Tessellation::new(fabric, patches, options).into_geometry()
}

/// The whole fabric at one scale (exports, pictures).
pub fn tessellate_at(fabric: &FabricView, scale: Scale, options: &Options) -> Geometry {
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
