//! Geometry frames (`twill.v1.GeometryFrame`): a fabric tessellated by level
//! of detail from one client's camera, quantized and compressed as the proto
//! documents. The topology (indices, colours, strips) goes only with the
//! first frame of each topology; later frames carry positions and normals.

use std::hash::{DefaultHasher, Hash, Hasher};

use axum::body::Bytes;
use glam::Vec3;
use prost::Message;
use twill_proto::codec::{self, Grid};
use twill_proto::v1 as pb;
use twill_sim::tessellate::{self, FabricView, Options, Patch, Scale, YarnStyle};

use crate::api::{GeometrySub, vec3_to_proto};

/// The patches and options one client gets for a fabric now.
pub fn plan(fabric: &FabricView, eye: Option<Vec3>, sub: &GeometrySub) -> (Vec<Patch>, Options) {
    // Without a camera every patch is far away: panel quads.
    let eye_or_far = eye.unwrap_or(Vec3::splat(1e9));
    let options = Options {
        yarn_style: if sub.ribbons {
            YarnStyle::Ribbon { eye: eye_or_far }
        } else {
            YarnStyle::Tube
        },
        ..Options::default()
    };
    let patches = tessellate::choose(fabric, eye_or_far, &sub.lod, &options);
    (patches, options)
}

/// The topology id of a plan: the patches' scales and the fabric's
/// topology version (tears, draft edits).
pub fn topology_id(patches: &[Patch], ribbons: bool, fabric_topology: u64) -> u64 {
    let mut h = DefaultHasher::new();
    fabric_topology.hash(&mut h);
    ribbons.hash(&mut h);
    for p in patches {
        (
            p.region.s0,
            p.region.s1,
            p.region.t0,
            p.region.t1,
            p.scale as u8,
        )
            .hash(&mut h);
    }
    // 0 never names a topology.
    h.finish().max(1)
}

fn zlib(bytes: &[u8], level: u8) -> Vec<u8> {
    miniz_oxide::deflate::compress_to_vec_zlib(bytes, level)
}

/// A geometry frame: its positions and normals encoded at once; the
/// frame with its topology (indices, colours, strips) built only if some
/// client needs it, and then once.
pub struct Encoded {
    frame: pb::GeometryFrame,
    pub without_topology: Bytes,
    patches: Vec<Patch>,
    level: u8,
    with_topology: std::cell::OnceCell<Bytes>,
}

fn body(f: pb::GeometryFrame) -> Bytes {
    Bytes::from(
        pb::ServerMessage {
            body: Some(pb::server_message::Body::Geometry(f)),
        }
        .encode_to_vec(),
    )
}

/// Encode the positions and normals of `g`, the tessellation of `patches`.
pub fn encode(
    fabric_id: u32,
    tick: u64,
    g: &tessellate::Geometry,
    patches: &[Patch],
    topology_id: u64,
    level: u8,
) -> Encoded {
    let (tri, lines) = (&g.triangles, &g.lines);
    let points: Vec<[f32; 3]> = tri
        .positions
        .iter()
        .chain(lines.positions.iter())
        .copied()
        .collect();
    let grid = Grid::around(&points, 0.01);
    // Tessellated positions are finite when the particles are (the session
    // skips non-finite states before this).
    let q = grid
        .quantize(&points)
        .unwrap_or_else(|| vec![0; 3 * points.len()]);
    let values: Vec<i32> = q.iter().map(|&v| v as i32).collect();
    let positions = codec::encode_values(&values, points.len(), 1, 1, level);
    let normals: Vec<u8> = tri
        .normals
        .iter()
        .flat_map(|n| n.map(|c| (c.clamp(-1.0, 1.0) * 127.0).round() as i8 as u8))
        .collect();
    let v3 = |a: [f32; 3]| Some(vec3_to_proto(a.into()));
    let frame = pb::GeometryFrame {
        fabric_id,
        tick,
        topology_id,
        topology: None,
        grid_min: v3(grid.min),
        grid_max: v3(grid.max),
        vertex_count: points.len() as u32,
        positions,
        normals: zlib(&normals, level),
    };
    Encoded {
        without_topology: body(frame.clone()),
        frame,
        patches: patches.to_vec(),
        level,
        with_topology: std::cell::OnceCell::new(),
    }
}

impl Encoded {
    /// The frame with its topology, taken from `g`: any tessellation of
    /// the same plan (the topology does not change with the frame).
    pub fn with_topology(&self, g: &tessellate::Geometry) -> Bytes {
        self.with_topology
            .get_or_init(|| {
                let (tri, lines, level) = (&g.triangles, &g.lines, self.level);
                let indices: Vec<u8> = tri.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
                let colors: Vec<u8> = tri
                    .colors
                    .iter()
                    .chain(lines.colors.iter())
                    .flatten()
                    .copied()
                    .collect();
                let scale = |s: Scale| match s {
                    Scale::Panel => pb::Scale::Panel,
                    Scale::Yarn => pb::Scale::Yarn,
                    Scale::Fiber => pb::Scale::Fiber,
                } as i32;
                let mut strip_offsets = lines.strip_offsets.clone();
                if strip_offsets.last() != Some(&(lines.positions.len() as u32)) {
                    strip_offsets.push(lines.positions.len() as u32);
                }
                let topology = pb::Topology {
                    indices: zlib(&indices, level),
                    colors: zlib(&colors, level),
                    strip_offsets,
                    patches: self
                        .patches
                        .iter()
                        .map(|p| pb::PatchScale {
                            s0: p.region.s0 as u32,
                            s1: p.region.s1 as u32,
                            t0: p.region.t0 as u32,
                            t1: p.region.t1 as u32,
                            scale: scale(p.scale),
                        })
                        .collect(),
                    triangle_vertices: tri.positions.len() as u32,
                    line_vertices: lines.positions.len() as u32,
                    index_count: tri.indices.len() as u32,
                };
                body(pb::GeometryFrame {
                    topology: Some(topology),
                    ..self.frame.clone()
                })
            })
            .clone()
    }
}
