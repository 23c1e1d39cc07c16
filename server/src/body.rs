//! Body files: glTF 2.0 (GLB, or .gltf with its buffers inside the GLB's
//! binary chunk) and Wavefront OBJ, read into a [`BodyMesh`] in metres,
//! y up, as a try-on front end exports them. glTF nodes' transforms are
//! applied (a body is often a scaled or turned node); every triangle
//! primitive of every mesh in the default scene is taken; OBJ groups are
//! merged and polygons triangulated (tobj). The mesh is then repaired
//! and checked like any body (`twill_sim::body::mesh`).

use glam::{Mat4, Vec3};
use twill_sim::body::{BodyError, BodyMesh, BodyResult, MAX_BODY_TRIANGLES, Repairs, Skin};

use crate::body_skin::SkinnedSoup;

/// The largest body file read, bytes (a 70k-triangle GLB is ~1.3 MB; a
/// dense scan as OBJ text tens of MB).
pub const MAX_BODY_FILE_BYTES: usize = 64 << 20;

/// Which reader a body file went through.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyFormat {
    Gltf,
    Obj,
}

impl BodyFormat {
    pub fn name(self) -> &'static str {
        match self {
            BodyFormat::Gltf => "glTF",
            BodyFormat::Obj => "OBJ",
        }
    }
}

/// A body file's mesh, repaired, what was repaired, and its format: glTF
/// where the bytes start as glTF does (the GLB magic, or JSON), else OBJ.
pub fn read_body(bytes: &[u8]) -> BodyResult<(BodyMesh, Repairs, BodyFormat)> {
    read_skinned_body(bytes).map(|(mesh, repairs, format, _)| (mesh, repairs, format))
}

/// [`read_body`], and the body's skin where the file has one (a glTF
/// skin: the mesh is then the skin at its rest pose, `crate::body_skin`).
pub fn read_skinned_body(
    bytes: &[u8],
) -> BodyResult<(BodyMesh, Repairs, BodyFormat, Option<Skin>)> {
    if bytes.len() > MAX_BODY_FILE_BYTES {
        return Err(BodyError::Format(format!(
            "{} bytes; at most {MAX_BODY_FILE_BYTES}",
            bytes.len()
        )));
    }
    let trimmed = bytes.trim_ascii_start();
    if !(bytes.starts_with(b"glTF") || trimmed.starts_with(b"{")) {
        let (positions, triangles) = obj_triangles(bytes)?;
        let (mesh, repairs) = BodyMesh::new(positions, triangles)?;
        return Ok((mesh, repairs, BodyFormat::Obj, None));
    }
    let gltf =
        gltf::Gltf::from_slice(bytes).map_err(|e| BodyError::Format(format!("glTF: {e}")))?;
    let ((positions, triangles), skinned) = gltf_triangles(&gltf)?;
    let Some(skinned) = skinned else {
        let (mesh, repairs) = BodyMesh::new(positions, triangles)?;
        return Ok((mesh, repairs, BodyFormat::Gltf, None));
    };
    let (mesh, repairs, skin) =
        crate::body_skin::skinned_mesh(&gltf, skinned, positions, triangles)?;
    Ok((mesh, repairs, BodyFormat::Gltf, Some(skin)))
}

pub(crate) type Soup = (Vec<Vec3>, Vec<[u32; 3]>);

fn gltf_triangles(gltf: &gltf::Gltf) -> BodyResult<(Soup, Option<SkinnedSoup>)> {
    let bad = |m: String| BodyError::Format(format!("glTF: {m}"));
    let blob = gltf.blob.as_deref();
    let scene = gltf
        .default_scene()
        .or_else(|| gltf.scenes().next())
        .ok_or_else(|| bad("no scene".into()))?;
    let mut soup = (Vec::new(), Vec::new());
    let mut skinned: Option<SkinnedSoup> = None;
    let mut unskinned = None;
    let mut stack: Vec<(gltf::Node, Mat4)> = scene.nodes().map(|n| (n, Mat4::IDENTITY)).collect();
    while let Some((node, parent)) = stack.pop() {
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(mesh) = node.mesh() {
            for (k, prim) in mesh.primitives().enumerate() {
                let at = format!("mesh {} primitive {k}", mesh.index());
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    return Err(bad(format!(
                        "{at}: mode {:?}; a body needs triangles",
                        prim.mode()
                    )));
                }
                let reader = prim.reader(|buffer| match buffer.source() {
                    gltf::buffer::Source::Bin => blob,
                    gltf::buffer::Source::Uri(_) => None,
                });
                // A skinned mesh's node transform is ignored (glTF 2.0,
                // "Skins"): its joints place it.
                let place = if node.skin().is_some() {
                    Mat4::IDENTITY
                } else {
                    world
                };
                let positions: Vec<Vec3> = reader
                    .read_positions()
                    .ok_or_else(|| {
                        bad(format!(
                            "{at}: no readable POSITION (buffers must be inside the GLB)"
                        ))
                    })?
                    .map(|p| place.transform_point3(Vec3::from_array(p)))
                    .collect();
                match node.skin() {
                    Some(skin) => crate::body_skin::read_weights(
                        &mut skinned,
                        &skin,
                        &reader,
                        positions.len(),
                        &at,
                    )?,
                    None => unskinned = Some(at.clone()),
                }
                if let (Some(s), Some(plain)) = (&skinned, &unskinned) {
                    return Err(bad(format!(
                        "{plain} has no skin while skin {} moves the rest: a skinned body is one skin",
                        s.skin
                    )));
                }
                let base = soup.0.len() as u32;
                let indices: Vec<u32> = match reader.read_indices() {
                    Some(ix) => ix.into_u32().collect(),
                    None => (0..positions.len() as u32).collect(),
                };
                if !indices.len().is_multiple_of(3) {
                    return Err(bad(format!(
                        "{at}: {} indices, not whole triangles",
                        indices.len()
                    )));
                }
                if let Some(&i) = indices.iter().find(|&&i| i as usize >= positions.len()) {
                    return Err(bad(format!(
                        "{at}: index {i} past its {} vertices",
                        positions.len()
                    )));
                }
                // A mirroring transform turns the winding; the mesh's
                // orientation repair turns it back outward either way.
                soup.1.extend(
                    indices
                        .chunks_exact(3)
                        .map(|t| [base + t[0], base + t[1], base + t[2]]),
                );
                soup.0.extend(positions);
                if soup.1.len() > MAX_BODY_TRIANGLES {
                    return Err(BodyError::TooManyTriangles(soup.1.len()));
                }
            }
        }
        stack.extend(node.children().map(|c| (c, world)));
    }
    if soup.1.is_empty() {
        return Err(bad("the scene has no triangle mesh".into()));
    }
    Ok((soup, skinned))
}

fn obj_triangles(bytes: &[u8]) -> BodyResult<Soup> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ..Default::default()
    };
    // Materials do not matter to a collider: none are loaded.
    let (models, _) = tobj::load_obj_buf(&mut std::io::Cursor::new(bytes), &options, |_| {
        Ok(Default::default())
    })
    .map_err(|e| BodyError::Format(format!("OBJ: {e}")))?;
    let mut soup: Soup = (Vec::new(), Vec::new());
    for model in &models {
        let m = &model.mesh;
        let base = soup.0.len() as u32;
        soup.0.extend(
            m.positions
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0], p[1], p[2])),
        );
        soup.1.extend(
            m.indices
                .chunks_exact(3)
                .map(|t| [base + t[0], base + t[1], base + t[2]]),
        );
        if soup.1.len() > MAX_BODY_TRIANGLES {
            return Err(BodyError::TooManyTriangles(soup.1.len()));
        }
    }
    if soup.1.is_empty() {
        return Err(BodyError::Format("OBJ: no faces".into()));
    }
    Ok(soup)
}

#[cfg(test)]
mod tests {
    use super::*;

    const CUBE_OBJ: &str = "o cube\nv -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n\
        f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

    #[test]
    fn an_obj_cube_of_quads_reads_closed() {
        let (mesh, _, format) = read_body(CUBE_OBJ.as_bytes()).unwrap();
        assert_eq!(format, BodyFormat::Obj);
        assert_eq!((mesh.positions.len(), mesh.triangles.len()), (8, 12));
        assert!((mesh.volume() - 8.0).abs() < 1e-9);
    }

    #[test]
    fn bad_body_files_are_refused_by_name() {
        let err = |bytes: &[u8]| read_body(bytes).unwrap_err().to_string();
        assert!(err(b"glTF\x02\x00\x00\x00garbage").starts_with("body file: glTF"));
        assert!(err(b"{\"asset\": {\"version\": \"2.0\"}}").contains("no scene"));
        assert!(err(b"v 0 0 0\nv 1 0 0\nf 1 2 9\n").starts_with("body file: OBJ"));
        let open = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\n";
        assert!(
            err(open.as_bytes()).contains("not closed"),
            "{}",
            err(open.as_bytes())
        );
        let nan = CUBE_OBJ.replace("v 1 1 1", "v 1 nan 1");
        assert!(
            err(nan.as_bytes()).contains("vertex 6"),
            "{}",
            err(nan.as_bytes())
        );
        assert!(err(b"").contains("no faces"));
    }
}
