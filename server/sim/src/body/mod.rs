//! Bodies: closed triangle meshes (a try-on front end's avatar, a table, a
//! mannequin) that fabrics rest on, as colliders (`Shape::Mesh`). A body is
//! built once per mesh: the repaired mesh, parry3d's BVH over it for exact
//! queries, and a signed-distance grid the solver samples
//! (docs/model.md, "Bodies").

pub mod field;
pub mod mannequin;
pub mod mesh;
pub mod pose;
pub mod skin;

use std::fmt;

use glam::Vec3;
use parry3d::shape::{TriMesh, TriMeshFlags};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

pub use field::DistanceField;
pub use mesh::{BodyError, BodyMesh, BodyResult, MAX_BODY_TRIANGLES, Repairs};
pub use pose::{PoseMotion, PosedTick, check_pose};
pub use skin::{Joint, Skin};

/// The distance grid's default sample spacing, m: a quarter of a body's
/// thinnest limbs' radius (~2 cm wrists) keeps trilinear error under
/// 0.1 mm there (`h²/8r`).
pub const DEFAULT_CELL_M: f32 = 4e-3;

/// A body: its mesh, a BVH for exact queries and its distance grid.
#[derive(Clone)]
pub struct Body {
    pub name: String,
    mesh: BodyMesh,
    exact: TriMesh,
    field: DistanceField,
    /// The cell asked for (the field's may be coarser, to fit its budget).
    wanted_cell: f32,
    /// Whether the grid is coarser than asked: then points near the
    /// surface are projected exactly instead of read from the grid.
    coarse: bool,
    /// The mesh's bounds (row culling asks for them every substep).
    bounds: (Vec3, Vec3),
}

impl Body {
    /// Builds a body from a repaired mesh with grid cells of `cell_m` (or
    /// coarser, where the mesh is too large for the sample budget).
    pub fn new(name: impl Into<String>, mesh: BodyMesh, cell_m: f32) -> BodyResult<Body> {
        if !(cell_m.is_finite() && (1e-4..=1.0).contains(&cell_m)) {
            return Err(BodyError::Field(format!(
                "cell {cell_m} m must be 0.1 mm..=1 m"
            )));
        }
        let vertices = mesh
            .positions
            .iter()
            .map(|p| parry3d::math::Vector::from_array(p.to_array()))
            .collect();
        let exact = TriMesh::with_flags(vertices, mesh.triangles.clone(), TriMeshFlags::ORIENTED)
            .map_err(|e| BodyError::Field(e.to_string()))?;
        let cell = field::cell_for(&mesh, cell_m);
        let field = DistanceField::build(&mesh, &exact, cell)?;
        let bounds = mesh.bounds();
        Ok(Body {
            name: name.into(),
            mesh,
            exact,
            field,
            wanted_cell: cell_m,
            coarse: cell > cell_m,
            bounds,
        })
    }

    /// The grid cell it was asked to build with, m.
    pub fn wanted_cell(&self) -> f32 {
        self.wanted_cell
    }

    pub fn mesh(&self) -> &BodyMesh {
        &self.mesh
    }

    pub fn field(&self) -> &DistanceField {
        &self.field
    }

    /// Signed distance from `p` (body frame) to the surface, negative
    /// inside, and the outward unit normal there, exact to within the
    /// grid's interpolation up to `reach` outside: from the grid where it
    /// holds (within the band, a non-zero gradient), exact elsewhere. Past
    /// `reach` and the band, a lower bound on the distance.
    #[inline]
    pub fn distance(&self, p: Vec3, reach: f32) -> (f32, Vec3) {
        let f = &self.field;
        match f.sample(p) {
            Some((d, g)) => {
                let len = g.length();
                if d > f.band - f.cell && reach < f.band - f.cell {
                    // Past the band outside: the distance is at least this,
                    // and no contact reaches so far (clearances are ~mm).
                    (d, if len > 1e-3 { g / len } else { Vec3::Y })
                } else if d < -(f.band - f.cell)
                    || len < 1e-3
                    || (self.coarse && d.abs() < 2.0 * f.cell)
                {
                    field::signed_distance(&self.exact, p)
                } else {
                    (d, g / len)
                }
            }
            None if reach >= f.band => field::signed_distance(&self.exact, p),
            None => {
                // Outside the grid: at least the band (the grid pads the
                // mesh by more), pointing away from the grid's centre.
                let centre = f.origin + f.dims.as_vec3() * f.cell * 0.5;
                let away = (p - centre).normalize_or(Vec3::Y);
                (f.band, away)
            }
        }
    }

    /// The exact signed distance (parry3d), for checks.
    pub fn exact_distance(&self, p: Vec3) -> (f32, Vec3) {
        field::signed_distance(&self.exact, p)
    }

    /// The mesh's axis-aligned bounds in the body frame.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.bounds
    }

    /// Bytes held: grid samples, mesh and the BVH's share (estimated at a
    /// node per triangle).
    pub fn bytes(&self) -> usize {
        self.field.bytes() + self.mesh.positions.len() * 12 + self.mesh.triangles.len() * (12 + 64)
    }
}

impl PartialEq for Body {
    /// The grid and BVH follow from these.
    fn eq(&self, other: &Body) -> bool {
        self.name == other.name && self.wanted_cell == other.wanted_cell && self.mesh == other.mesh
    }
}

/// A body's positions are finite (checked), so equality is reflexive. Being
/// `Eq` also lets `Arc<Body> == Arc<Body>` answer by pointer first, without
/// comparing meshes: the Rerun recorder compares each collider with the
/// one it last logged, every frame.
impl Eq for Body {}

impl fmt::Debug for Body {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Body")
            .field("name", &self.name)
            .field("vertices", &self.mesh.positions.len())
            .field("triangles", &self.mesh.triangles.len())
            .field("cell_m", &self.field.cell)
            .finish()
    }
}

/// What a body saves as: the grid and BVH are rebuilt on load (the build
/// is deterministic, so a restored body answers bit for bit alike).
#[derive(Serialize, Deserialize)]
struct Saved<M> {
    name: String,
    cell_m: f32,
    mesh: M,
}

impl Serialize for Body {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        Saved {
            name: self.name.clone(),
            cell_m: self.wanted_cell,
            mesh: &self.mesh,
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for Body {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Body, D::Error> {
        let saved = Saved::<BodyMesh>::deserialize(d)?;
        // A saved mesh was repaired already; check it again all the same.
        let (mesh, _) = BodyMesh::new(saved.mesh.positions, saved.mesh.triangles)
            .map_err(serde::de::Error::custom)?;
        Body::new(saved.name, mesh, saved.cell_m).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests;
