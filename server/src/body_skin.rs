//! glTF skins read from a body file: each vertex's JOINTS_0 and
//! WEIGHTS_0, the skin's joints (their hierarchy and rest transforms from
//! the nodes) and inverse bind matrices, into a [`Skin`] over the body's
//! repaired mesh. The body's mesh is the skin at rest (the joints' own
//! rotations): what a viewer of the file shows.

use std::collections::HashMap;

use glam::{Mat4, Vec3};
use twill_sim::body::{BodyError, BodyMesh, BodyResult, Joint, Repairs, Skin};

/// The skin weights of a body file's vertices, read primitive by
/// primitive in the order their positions were.
pub(crate) struct SkinnedSoup {
    /// The glTF skin's index (one skin moves a whole body).
    pub skin: usize,
    pub weights: Vec<[(u32, f32); 4]>,
}

/// Appends a skinned primitive's `count` vertices' joints and weights.
pub(crate) fn read_weights<'a, 's, F>(
    skinned: &mut Option<SkinnedSoup>,
    skin: &gltf::Skin,
    reader: &gltf::mesh::Reader<'a, 's, F>,
    count: usize,
    at: &str,
) -> BodyResult<()>
where
    F: Clone + Fn(gltf::Buffer<'a>) -> Option<&'s [u8]>,
{
    let bad = |m: String| BodyError::Format(format!("glTF: {at}: {m}"));
    let soup = skinned.get_or_insert_with(|| SkinnedSoup {
        skin: skin.index(),
        weights: Vec::new(),
    });
    if soup.skin != skin.index() {
        return Err(bad(format!(
            "skin {} where another mesh has skin {}: a skinned body is one skin",
            skin.index(),
            soup.skin
        )));
    }
    let joints: Vec<[u16; 4]> = reader
        .read_joints(0)
        .ok_or_else(|| bad("skinned, but no readable JOINTS_0".into()))?
        .into_u16()
        .collect();
    let weights: Vec<[f32; 4]> = reader
        .read_weights(0)
        .ok_or_else(|| bad("skinned, but no readable WEIGHTS_0".into()))?
        .into_f32()
        .collect();
    if joints.len() != count || weights.len() != count {
        return Err(bad(format!(
            "{} JOINTS_0 and {} WEIGHTS_0 for {count} vertices",
            joints.len(),
            weights.len()
        )));
    }
    let known = skin.joints().count();
    for (v, (j, w)) in joints.iter().zip(&weights).enumerate() {
        if let Some(k) = (0..4).find(|&k| w[k] != 0.0 && j[k] as usize >= known) {
            return Err(bad(format!(
                "vertex {v} names joint {} of a skin of {known}",
                j[k]
            )));
        }
        soup.weights
            .push(std::array::from_fn(|k| (j[k] as u32, w[k])));
    }
    Ok(())
}

/// The body of a skinned file: `bind` (the vertices as bound) posed at
/// the skin's rest, repaired, with the skin carried over to the repaired
/// mesh's vertices.
pub(crate) fn skinned_mesh(
    gltf: &gltf::Gltf,
    soup: SkinnedSoup,
    bind: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
) -> BodyResult<(BodyMesh, Repairs, Skin)> {
    let bad = |m: String| BodyError::Format(format!("glTF: skin {}: {m}", soup.skin));
    let skin = gltf
        .skins()
        .nth(soup.skin)
        .ok_or_else(|| bad("no such skin".into()))?;
    let joints = joints(gltf, &skin)?;
    let mut weights = soup.weights;
    let mut used = vec![false; bind.len()];
    triangles
        .iter()
        .flatten()
        .for_each(|&i| used[i as usize] = true);
    for (w, _) in weights.iter_mut().zip(&used).filter(|(_, u)| !**u) {
        // A vertex no triangle uses is dropped by the repair; its weights
        // (often all zero) do not matter.
        *w = [(0, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)];
    }
    let whole = Skin::new(joints.clone(), weights, bind)?;
    // Bound at rest (each joint's rest skinning matrix the identity, to
    // rounding), the positions are taken as written, so a body read back
    // from its own GLB is the same mesh to the bit.
    let at_rest = (whole.world(&[]).iter().zip(&whole.joints))
        .all(|(w, j)| (Mat4::from(*w) * j.inverse_bind).abs_diff_eq(Mat4::IDENTITY, 1e-5));
    let rest = if at_rest {
        whole.bind.clone()
    } else {
        whole.pose(&[])
    };
    let (mesh, repairs) = BodyMesh::new(rest.clone(), triangles)?;
    // The repair welds bit-identical positions, the first one kept: each
    // kept position's first vertex carries its skin over.
    let key = |p: Vec3| (p + Vec3::ZERO).to_array().map(f32::to_bits);
    let mut first: HashMap<[u32; 3], usize> = HashMap::with_capacity(rest.len());
    for (i, p) in rest.iter().enumerate().filter(|(i, _)| used[*i]) {
        first.entry(key(*p)).or_insert(i);
    }
    let from: Vec<usize> = (mesh.positions.iter()).map(|p| first[&key(*p)]).collect();
    let skin = Skin::new(
        joints,
        from.iter().map(|&i| whole.weights[i]).collect(),
        from.iter().map(|&i| whole.bind[i]).collect(),
    )?;
    Ok((mesh, repairs, skin))
}

/// A skin's joints: names, the parent of each (its nearest ancestor among
/// the joints), rest transforms relative to it, inverse bind matrices.
fn joints(gltf: &gltf::Gltf, skin: &gltf::Skin) -> BodyResult<Vec<Joint>> {
    let bad = |m: String| BodyError::Format(format!("glTF: skin {}: {m}", skin.index()));
    let nodes: Vec<gltf::Node> = gltf.nodes().collect();
    let mut parent = vec![None; nodes.len()];
    for n in &nodes {
        for c in n.children() {
            parent[c.index()] = Some(n.index());
        }
    }
    let local = |n: usize| Mat4::from_cols_array_2d(&nodes[n].transform().matrix());
    // World transforms, walking up (a glTF node has at most one parent;
    // the walk is bounded by the node count against a malformed cycle).
    let world = |mut n: usize| -> BodyResult<Mat4> {
        let mut m = local(n);
        for _ in 0..nodes.len() {
            match parent[n] {
                Some(p) => {
                    m = local(p) * m;
                    n = p;
                }
                None => return Ok(m),
            }
        }
        Err(bad("its nodes' parents form a cycle".into()))
    };
    let members: Vec<usize> = skin.joints().map(|n| n.index()).collect();
    let index_of: HashMap<usize, u32> = (members.iter().enumerate())
        .map(|(k, &n)| (n, k as u32))
        .collect();
    let blob = gltf.blob.as_deref();
    let ibms: Vec<Mat4> = match skin
        .reader(|b| match b.source() {
            gltf::buffer::Source::Bin => blob,
            gltf::buffer::Source::Uri(_) => None,
        })
        .read_inverse_bind_matrices()
    {
        Some(m) => m.map(|m| Mat4::from_cols_array_2d(&m)).collect(),
        None => vec![Mat4::IDENTITY; members.len()],
    };
    if ibms.len() != members.len() {
        return Err(bad(format!(
            "{} inverse bind matrices for {} joints",
            ibms.len(),
            members.len()
        )));
    }
    (members.iter().zip(ibms))
        .map(|(&n, inverse_bind)| {
            // The nearest ancestor that is a joint of this skin.
            let mut up = parent[n];
            let mut steps = 0;
            while let Some(p) = up.filter(|p| !index_of.contains_key(p)) {
                up = parent[p];
                steps += 1;
                if steps > nodes.len() {
                    return Err(bad("its nodes' parents form a cycle".into()));
                }
            }
            let joint_parent = up.map(|p| index_of[&p]);
            let own = match up {
                Some(p) => world(p)?.inverse() * world(n)?,
                None => world(n)?,
            };
            let (scale, rotation, translation) = own.to_scale_rotation_translation();
            Ok(Joint {
                name: nodes[n]
                    .name()
                    .map_or_else(|| format!("node {n}"), str::to_owned),
                parent: joint_parent,
                translation,
                rotation,
                scale,
                inverse_bind,
            })
        })
        .collect()
}
