//! The glTF 2.0 binary (`.glb`) and Wavefront OBJ writers, for `twill
//! export` and for the bodies the server hands its viewers.
//!
//! glTF: one mesh with up to two primitives, triangles (POSITION, NORMAL,
//! COLOR_0 as normalised RGBA8, TEXCOORD_0, u32 indices) and lines (the
//! fiber strips as segment pairs, mode LINES), and each placed body as a
//! named node of its own mesh. OBJ: `v x y z r g b` with vertex colours,
//! `vt`, `vn`, `f a/a/a …`, and `l` per strip.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fmt::Write as _;

use anyhow::{Context, Result, bail};
use glam::Vec3;
use gltf_json as json;
use json::validation::Checked::Valid;
use json::validation::USize64;
use twill_sim::body::{BodyMesh, Skin};
use twill_sim::tessellate::{Geometry, LineStrips, TriangleMesh};

/// A mesh exported as its own named node, placed (a scenario's bodies).
pub struct Placed {
    pub name: String,
    pub geometry: Geometry,
    pub translation: Vec3,
    pub rotation: glam::Quat,
}

/// A body's mesh as triangle geometry: vertex normals, a skin tone.
pub fn body_geometry(mesh: &BodyMesh) -> Geometry {
    let n = mesh.positions.len();
    Geometry {
        triangles: TriangleMesh {
            positions: mesh.positions.iter().map(|p| p.to_array()).collect(),
            normals: mesh.vertex_normals().iter().map(|v| v.to_array()).collect(),
            colors: vec![[205, 190, 175, 255]; n],
            uvs: vec![[0.0, 0.0]; n],
            indices: mesh.triangles.iter().flatten().copied().collect(),
        },
        lines: Default::default(),
    }
}

/// The one buffer, holding `bin` (the GLB's binary chunk).
fn push_buffer(root: &mut json::Root, bin: &Bin) {
    root.push(json::Buffer {
        name: None,
        byte_length: USize64::from(bin.bytes.len()),
        extensions: Default::default(),
        extras: Default::default(),
        uri: None,
    });
}

/// A mesh of `primitives`.
fn push_mesh(
    root: &mut json::Root,
    primitives: Vec<json::mesh::Primitive>,
) -> json::Index<json::Mesh> {
    root.push(json::Mesh {
        name: None,
        extensions: Default::default(),
        extras: Default::default(),
        primitives,
        weights: None,
    })
}

/// A body's mesh as GLB bytes.
pub fn body_glb(mesh: &BodyMesh) -> Result<Vec<u8>> {
    glb(&body_geometry(mesh))
}

/// A skinned body as GLB bytes: its bound mesh with JOINTS_0 and
/// WEIGHTS_0, a node per joint (rest transforms, the hierarchy), and the
/// skin with its inverse bind matrices, as glTF 2.0 lays a skin out.
pub fn skinned_body_glb(mesh: &BodyMesh, skin: &Skin) -> Result<Vec<u8>> {
    use json::accessor::{ComponentType as C, Type as T};
    use json::buffer::Target;
    if skin.bind.len() != mesh.positions.len() {
        bail!(
            "a skin of {} vertices for a mesh of {}",
            skin.bind.len(),
            mesh.positions.len()
        );
    }
    let bound = BodyMesh {
        positions: skin.bind.clone(),
        triangles: mesh.triangles.clone(),
    };
    let geometry = body_geometry(&bound);
    let mut root = json::Root::default();
    let mut bin = Bin { bytes: Vec::new() };
    let mut primitive = triangle_primitive(&mut root, &mut bin, &geometry.triangles);
    // Weights under 1e-6 dropped (their joint set to 0), the rest summing to 1.
    let (joints, weights): (Vec<[u16; 4]>, Vec<[f32; 4]>) = (skin.weights.iter())
        .map(|set| {
            let kept = set.map(|(j, w)| if w < 1e-6 { (0, 0.0) } else { (j, w) });
            let sum: f32 = kept.iter().map(|k| k.1).sum();
            (kept.map(|k| k.0 as u16), kept.map(|k| k.1 / sum))
        })
        .unzip();
    let n = joints.len();
    let v = bin.push(&mut root, &joints, Target::ArrayBuffer);
    let a = accessor(&mut root, v, n, C::U16, T::Vec4, false, None);
    primitive
        .attributes
        .insert(Valid(json::mesh::Semantic::Joints(0)), a);
    let v = bin.push(&mut root, &weights, Target::ArrayBuffer);
    let a = accessor(&mut root, v, n, C::F32, T::Vec4, false, None);
    primitive
        .attributes
        .insert(Valid(json::mesh::Semantic::Weights(0)), a);
    let matrices: Vec<[f32; 16]> = (skin.joints.iter())
        .map(|j| j.inverse_bind.to_cols_array())
        .collect();
    // Inverse bind matrices are not vertex data: a view with no target.
    let v = bin.push(&mut root, &matrices, Target::ArrayBuffer);
    root.buffer_views[v.value()].target = None;
    let ibm = accessor(&mut root, v, matrices.len(), C::F32, T::Mat4, false, None);
    push_buffer(&mut root, &bin);
    let mesh_index = push_mesh(&mut root, vec![primitive]);
    // Node 0 is the body; joint k is node 1 + k.
    let node = |k: usize| json::Index::<json::Node>::new(1 + k as u32);
    let body = root.push(json::Node {
        mesh: Some(mesh_index),
        name: Some("body".into()),
        skin: Some(json::Index::new(0)),
        ..Default::default()
    });
    for (k, j) in skin.joints.iter().enumerate() {
        let children: Vec<_> = (skin.joints.iter().enumerate())
            .filter(|(_, c)| c.parent == Some(k as u32))
            .map(|(c, _)| node(c))
            .collect();
        root.push(json::Node {
            name: Some(j.name.clone()),
            translation: Some(j.translation.to_array()),
            rotation: Some(json::scene::UnitQuaternion(j.rotation.to_array())),
            scale: Some(j.scale.to_array()),
            children: (!children.is_empty()).then_some(children),
            ..Default::default()
        });
    }
    root.push(json::Skin {
        extensions: Default::default(),
        extras: Default::default(),
        inverse_bind_matrices: Some(ibm),
        joints: (0..skin.joints.len()).map(node).collect(),
        name: Some("body".into()),
        skeleton: None,
    });
    let roots = (skin.joints.iter().enumerate())
        .filter(|(_, j)| j.parent.is_none())
        .map(|(k, _)| node(k));
    let scene = root.push(json::Scene {
        name: None,
        extensions: Default::default(),
        extras: Default::default(),
        nodes: std::iter::once(body).chain(roots).collect(),
    });
    root.scene = Some(scene);
    root.asset.generator = Some(format!("twill {}", env!("CARGO_PKG_VERSION")));
    container(&root, bin.bytes)
}

/// Appends typed data to the binary chunk, 4-byte aligned, and records views.
struct Bin {
    bytes: Vec<u8>,
}

impl Bin {
    fn push<T: bytemuck::NoUninit>(
        &mut self,
        root: &mut json::Root,
        data: &[T],
        target: json::buffer::Target,
    ) -> json::Index<json::buffer::View> {
        let offset = self.bytes.len();
        self.bytes.extend_from_slice(bytemuck::cast_slice(data));
        while !self.bytes.len().is_multiple_of(4) {
            self.bytes.push(0);
        }
        root.push(json::buffer::View {
            name: None,
            buffer: json::Index::new(0),
            byte_length: USize64::from(std::mem::size_of_val(data)),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            extensions: Default::default(),
            extras: Default::default(),
            target: Some(Valid(target)),
        })
    }
}

fn accessor(
    root: &mut json::Root,
    view: json::Index<json::buffer::View>,
    count: usize,
    component: json::accessor::ComponentType,
    type_: json::accessor::Type,
    normalized: bool,
    bounds: Option<([f32; 3], [f32; 3])>,
) -> json::Index<json::Accessor> {
    root.push(json::Accessor {
        name: None,
        buffer_view: Some(view),
        byte_offset: Some(USize64(0)),
        count: USize64::from(count),
        component_type: Valid(json::accessor::GenericComponentType(component)),
        extensions: Default::default(),
        extras: Default::default(),
        type_: Valid(type_),
        min: bounds.map(|(lo, _)| json::Value::from(lo.to_vec())),
        max: bounds.map(|(_, hi)| json::Value::from(hi.to_vec())),
        normalized,
        sparse: None,
    })
}

type Attributes =
    BTreeMap<json::validation::Checked<json::mesh::Semantic>, json::Index<json::Accessor>>;

fn primitive(
    attributes: Attributes,
    indices: json::Index<json::Accessor>,
    mode: json::mesh::Mode,
) -> json::mesh::Primitive {
    json::mesh::Primitive {
        attributes,
        extensions: Default::default(),
        extras: Default::default(),
        indices: Some(indices),
        material: None,
        mode: Valid(mode),
        targets: None,
    }
}

fn bounds(points: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let lo = points
        .iter()
        .fold(Vec3::splat(f32::INFINITY), |a, p| a.min(Vec3::from(*p)));
    let hi = points
        .iter()
        .fold(Vec3::splat(f32::NEG_INFINITY), |a, p| a.max(Vec3::from(*p)));
    (lo.to_array(), hi.to_array())
}

/// The geometry as a glTF 2.0 binary: one mesh of a triangle primitive
/// (positions, normals, colours, UVs) and a line primitive (fibers as
/// segment pairs), whichever are not empty.
pub fn glb(geometry: &Geometry) -> Result<Vec<u8>> {
    glb_with(geometry, &[])
}

/// [`glb`], with each of `placed` as a further named node of its own mesh.
pub fn glb_with(geometry: &Geometry, placed: &[Placed]) -> Result<Vec<u8>> {
    glb_with_attributes(geometry, &[], placed)
}

/// [`glb_with`], the triangles carrying `attributes` too: one float per
/// vertex each, as glTF application-specific attributes (`_NAME`).
pub fn glb_with_attributes(
    geometry: &Geometry,
    attributes: &[(&str, &[f32])],
    placed: &[Placed],
) -> Result<Vec<u8>> {
    use json::accessor::{ComponentType as C, Type as T};
    let mut root = json::Root::default();
    let mut bin = Bin { bytes: Vec::new() };
    let mut primitives = Vec::new();
    if !geometry.triangles.indices.is_empty() {
        let mut primitive = triangle_primitive(&mut root, &mut bin, &geometry.triangles);
        for (name, values) in attributes {
            if values.len() != geometry.triangles.positions.len() {
                bail!(
                    "attribute {name}: {} values for {} vertices",
                    values.len(),
                    geometry.triangles.positions.len()
                );
            }
            let v = bin.push(&mut root, values, json::buffer::Target::ArrayBuffer);
            let a = accessor(&mut root, v, values.len(), C::F32, T::Scalar, false, None);
            primitive
                .attributes
                .insert(Valid(json::mesh::Semantic::Extras(name.to_string())), a);
        }
        primitives.push(primitive);
    }
    if !geometry.lines.positions.is_empty() {
        primitives.push(line_primitive(&mut root, &mut bin, &geometry.lines));
    }
    if primitives.is_empty() {
        bail!("nothing to export: the geometry is empty");
    }
    let others: Vec<_> = placed
        .iter()
        .map(|p| triangle_primitive(&mut root, &mut bin, &p.geometry.triangles))
        .collect();
    push_buffer(&mut root, &bin);
    let mesh = push_mesh(&mut root, primitives);
    let mut nodes = vec![root.push(json::Node {
        mesh: Some(mesh),
        name: Some("fabrics".into()),
        ..Default::default()
    })];
    for (p, primitive) in placed.iter().zip(others) {
        let mesh = push_mesh(&mut root, vec![primitive]);
        nodes.push(root.push(json::Node {
            mesh: Some(mesh),
            name: Some(p.name.clone()),
            translation: Some(p.translation.to_array()),
            rotation: Some(json::scene::UnitQuaternion(p.rotation.to_array())),
            ..Default::default()
        }));
    }
    let scene = root.push(json::Scene {
        name: None,
        extensions: Default::default(),
        extras: Default::default(),
        nodes,
    });
    root.scene = Some(scene);
    root.asset.generator = Some(format!("twill {}", env!("CARGO_PKG_VERSION")));
    container(&root, bin.bytes)
}

/// The triangle mesh's attributes and indices, pushed into `bin`.
fn triangle_primitive(
    root: &mut json::Root,
    bin: &mut Bin,
    tri: &TriangleMesh,
) -> json::mesh::Primitive {
    use json::accessor::{ComponentType as C, Type as T};
    use json::buffer::Target;
    let mut attributes = BTreeMap::new();
    let v = bin.push(root, &tri.positions, Target::ArrayBuffer);
    attributes.insert(
        Valid(json::mesh::Semantic::Positions),
        accessor(
            root,
            v,
            tri.positions.len(),
            C::F32,
            T::Vec3,
            false,
            Some(bounds(&tri.positions)),
        ),
    );
    let v = bin.push(root, &tri.normals, Target::ArrayBuffer);
    attributes.insert(
        Valid(json::mesh::Semantic::Normals),
        accessor(root, v, tri.normals.len(), C::F32, T::Vec3, false, None),
    );
    let v = bin.push(root, &tri.colors, Target::ArrayBuffer);
    attributes.insert(
        Valid(json::mesh::Semantic::Colors(0)),
        accessor(root, v, tri.colors.len(), C::U8, T::Vec4, true, None),
    );
    let v = bin.push(root, &tri.uvs, Target::ArrayBuffer);
    attributes.insert(
        Valid(json::mesh::Semantic::TexCoords(0)),
        accessor(root, v, tri.uvs.len(), C::F32, T::Vec2, false, None),
    );
    let v = bin.push(root, &tri.indices, Target::ElementArrayBuffer);
    let indices = accessor(root, v, tri.indices.len(), C::U32, T::Scalar, false, None);
    primitive(attributes, indices, json::mesh::Mode::Triangles)
}

/// The line strips as segment pairs (so one primitive holds them all),
/// pushed into `bin`.
fn line_primitive(
    root: &mut json::Root,
    bin: &mut Bin,
    lines: &LineStrips,
) -> json::mesh::Primitive {
    use json::accessor::{ComponentType as C, Type as T};
    use json::buffer::Target;
    let mut segments: Vec<u32> = Vec::new();
    for w in lines.strip_offsets.windows(2) {
        for i in w[0]..w[1].saturating_sub(1) {
            segments.extend([i, i + 1]);
        }
    }
    let mut attributes = BTreeMap::new();
    let v = bin.push(root, &lines.positions, Target::ArrayBuffer);
    attributes.insert(
        Valid(json::mesh::Semantic::Positions),
        accessor(
            root,
            v,
            lines.positions.len(),
            C::F32,
            T::Vec3,
            false,
            Some(bounds(&lines.positions)),
        ),
    );
    let v = bin.push(root, &lines.colors, Target::ArrayBuffer);
    attributes.insert(
        Valid(json::mesh::Semantic::Colors(0)),
        accessor(root, v, lines.colors.len(), C::U8, T::Vec4, true, None),
    );
    let v = bin.push(root, &segments, Target::ElementArrayBuffer);
    let indices = accessor(root, v, segments.len(), C::U32, T::Scalar, false, None);
    primitive(attributes, indices, json::mesh::Mode::Lines)
}

/// The GLB container: header, JSON chunk, binary chunk.
fn container(root: &json::Root, bin: Vec<u8>) -> Result<Vec<u8>> {
    let json_string = json::serialize::to_string(root).context("serialising glTF JSON")?;
    let length = 12 + 8 + json_string.len().next_multiple_of(4) + 8 + bin.len();
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: u32::try_from(length).context("a .glb is limited to 4 GiB")?,
        },
        json: Cow::Owned(json_string.into_bytes()),
        bin: Some(Cow::Owned(bin)),
    };
    glb.to_vec().context("writing the GLB container")
}

/// The geometry as Wavefront OBJ text (vertex colours as the common
/// `v x y z r g b` extension).
pub fn obj(geometry: &Geometry) -> String {
    let mut out = String::from("# twill export\n");
    let tri = &geometry.triangles;
    let colour = |c: [u8; 4]| c.map(|x| x as f32 / 255.0);
    for (p, c) in tri.positions.iter().zip(&tri.colors) {
        let c = colour(*c);
        let _ = writeln!(
            out,
            "v {} {} {} {} {} {}",
            p[0], p[1], p[2], c[0], c[1], c[2]
        );
    }
    for uv in &tri.uvs {
        let _ = writeln!(out, "vt {} {}", uv[0], uv[1]);
    }
    for n in &tri.normals {
        let _ = writeln!(out, "vn {} {} {}", n[0], n[1], n[2]);
    }
    for f in tri.indices.chunks(3) {
        let [a, b, c] = [f[0] + 1, f[1] + 1, f[2] + 1];
        let _ = writeln!(out, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}");
    }
    let base = tri.positions.len() as u32;
    let lines = &geometry.lines;
    for (p, c) in lines.positions.iter().zip(&lines.colors) {
        let c = colour(*c);
        let _ = writeln!(
            out,
            "v {} {} {} {} {} {}",
            p[0], p[1], p[2], c[0], c[1], c[2]
        );
    }
    for w in lines.strip_offsets.windows(2) {
        out.push('l');
        for i in w[0]..w[1] {
            let _ = write!(out, " {}", base + i + 1);
        }
        out.push('\n');
    }
    out
}
