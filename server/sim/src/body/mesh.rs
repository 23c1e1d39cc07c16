//! A body's triangle mesh as a collider needs it: finite, indexed in range,
//! closed (every edge shared by exactly two triangles) and wound outward.
//! Meshes as exported in the wild are often split at UV seams (the same
//! position under several indices), carry zero-area slivers or have a
//! winding flipped in places or throughout: those are repaired, and each
//! repair is reported. An open or non-manifold mesh is refused, naming how
//! many edges are wrong and where the first one is.

use std::collections::HashMap;

use glam::Vec3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::params::MAX_COORDINATE_M;

/// The most triangles a body may have (a scanned body is ~70k; this leaves
/// room for detailed ones and bounds the distance field's build).
pub const MAX_BODY_TRIANGLES: usize = 2_000_000;

/// A body mesh that cannot be a collider. Nothing was changed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BodyError {
    #[error("body mesh has no triangles")]
    Empty,
    #[error("body mesh has {0} triangles; at most {MAX_BODY_TRIANGLES}")]
    TooManyTriangles(usize),
    #[error("body vertex {index} is not finite or lies past ±{MAX_COORDINATE_M} m: {value:?}")]
    BadVertex { index: usize, value: [f32; 3] },
    #[error("body triangle {triangle} names vertex {index}; the mesh has {vertices} vertices")]
    IndexOutOfRange {
        triangle: usize,
        index: u32,
        vertices: usize,
    },
    #[error(
        "body mesh is not closed: {count} edges belong to one triangle only (first: vertices {a} {b} at {at:?}); a collider needs a watertight mesh"
    )]
    Open {
        count: usize,
        a: u32,
        b: u32,
        at: [f32; 3],
    },
    #[error(
        "body mesh is not a manifold: {count} edges belong to three or more triangles (first: vertices {a} {b} at {at:?})"
    )]
    NonManifold {
        count: usize,
        a: u32,
        b: u32,
        at: [f32; 3],
    },
    #[error("body mesh encloses no volume (flat or degenerate)")]
    NoVolume,
    #[error("body distance field: {0}")]
    Field(String),
    #[error("body file: {0}")]
    Format(String),
}

pub type BodyResult<T> = std::result::Result<T, BodyError>;

/// What [`BodyMesh::new`] changed to make a mesh usable.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Repairs {
    /// Vertices merged into another at the same position.
    pub merged_vertices: usize,
    /// Triangles dropped: zero area, or naming a vertex twice.
    pub dropped_degenerate: usize,
    /// Triangles dropped because another had the same three vertices.
    pub dropped_duplicate: usize,
    /// Triangles whose winding was turned to agree with their neighbours'
    /// (or, for a whole shell wound inward, to face outward).
    pub flipped: usize,
}

impl Repairs {
    /// One line per repair made, for a client's warnings.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.merged_vertices > 0 {
            out.push(format!(
                "merged {} vertices that shared a position with another",
                self.merged_vertices
            ));
        }
        if self.dropped_degenerate > 0 {
            out.push(format!(
                "dropped {} degenerate triangles",
                self.dropped_degenerate
            ));
        }
        if self.dropped_duplicate > 0 {
            out.push(format!(
                "dropped {} duplicate triangles",
                self.dropped_duplicate
            ));
        }
        if self.flipped > 0 {
            out.push(format!(
                "turned the winding of {} triangles to face outward",
                self.flipped
            ));
        }
        out
    }
}

/// A closed, outward-wound, indexed triangle mesh, metres, in the body's
/// own frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyMesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

impl BodyMesh {
    /// Checks and repairs `positions`/`triangles` (see the module's text).
    pub fn new(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> BodyResult<(BodyMesh, Repairs)> {
        if triangles.is_empty() {
            return Err(BodyError::Empty);
        }
        if triangles.len() > MAX_BODY_TRIANGLES {
            return Err(BodyError::TooManyTriangles(triangles.len()));
        }
        if let Some((index, p)) = positions
            .iter()
            .enumerate()
            .find(|(_, p)| !(p.is_finite() && p.abs().max_element() < MAX_COORDINATE_M))
        {
            return Err(BodyError::BadVertex {
                index,
                value: p.to_array(),
            });
        }
        for (triangle, tri) in triangles.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= positions.len()) {
                return Err(BodyError::IndexOutOfRange {
                    triangle,
                    index,
                    vertices: positions.len(),
                });
            }
        }
        let mut repairs = Repairs::default();
        let (positions, triangles) = weld(positions, triangles, &mut repairs);
        let triangles = drop_degenerate(&positions, triangles, &mut repairs);
        if triangles.is_empty() {
            return Err(BodyError::Empty);
        }
        let mut mesh = BodyMesh {
            positions,
            triangles,
        };
        let edges = mesh.edge_uses();
        mesh.check_closed(&edges)?;
        repairs.flipped = mesh.orient(&edges);
        if mesh.volume() <= 0.0 {
            return Err(BodyError::NoVolume);
        }
        Ok((mesh, repairs))
    }

    /// The box `lo..hi` as 8 vertices (vertex `i` takes `hi` on axis `b`
    /// where bit `b` of `i` is set) and 12 outward triangles.
    pub fn cuboid(lo: Vec3, hi: Vec3) -> BodyResult<BodyMesh> {
        let positions = (0..8)
            .map(|i| Vec3::select(glam::BVec3::new(i & 1 == 1, i & 2 == 2, i & 4 == 4), hi, lo))
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let triangles = (quads.iter())
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        BodyMesh::new(positions, triangles).map(|(mesh, _)| mesh)
    }

    /// The enclosed volume, m³ (positive when wound outward).
    pub fn volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.positions[i as usize].as_dvec3());
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// Area-weighted vertex normals, unit length (for shading).
    pub fn vertex_normals(&self) -> Vec<Vec3> {
        let mut normals = vec![Vec3::ZERO; self.positions.len()];
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.positions[i as usize]);
            let n = (b - a).cross(c - a);
            for &i in t {
                normals[i as usize] += n;
            }
        }
        normals
            .into_iter()
            .map(|n| n.normalize_or(Vec3::Y))
            .collect()
    }

    /// The axis-aligned bounds `(lo, hi)`.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        )
    }

    /// For every undirected edge (low index first), the triangles using it.
    fn edge_uses(&self) -> HashMap<(u32, u32), Vec<u32>> {
        let mut edges: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
        for (i, t) in self.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                edges
                    .entry((a.min(b), a.max(b)))
                    .or_default()
                    .push(i as u32);
            }
        }
        edges
    }

    fn check_closed(&self, edges: &HashMap<(u32, u32), Vec<u32>>) -> BodyResult<()> {
        let first = |want: &dyn Fn(usize) -> bool| {
            let mut bad: Vec<(u32, u32)> = edges
                .iter()
                .filter(|(_, uses)| want(uses.len()))
                .map(|(&e, _)| e)
                .collect();
            bad.sort_unstable();
            bad
        };
        let open = first(&|n| n == 1);
        if let Some(&(a, b)) = open.first() {
            return Err(BodyError::Open {
                count: open.len(),
                a,
                b,
                at: self.positions[a as usize].to_array(),
            });
        }
        let many = first(&|n| n > 2);
        if let Some(&(a, b)) = many.first() {
            return Err(BodyError::NonManifold {
                count: many.len(),
                a,
                b,
                at: self.positions[a as usize].to_array(),
            });
        }
        Ok(())
    }

    /// Makes neighbouring triangles agree (a shared edge runs opposite ways
    /// in the two), shell by shell breadth-first from its lowest triangle,
    /// then turns any shell enclosing negative volume outward. Returns the
    /// triangles flipped. (No crate here orients a triangle soup: parry
    /// only reports a bad orientation.)
    fn orient(&mut self, edges: &HashMap<(u32, u32), Vec<u32>>) -> usize {
        let n = self.triangles.len();
        let mut shell = vec![u32::MAX; n];
        let mut flipped = vec![false; n];
        let mut shells = 0u32;
        let mut queue = std::collections::VecDeque::new();
        for seed in 0..n {
            if shell[seed] != u32::MAX {
                continue;
            }
            shell[seed] = shells;
            queue.push_back(seed);
            while let Some(i) = queue.pop_front() {
                let t = self.triangles[i];
                for k in 0..3 {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    for &j in &edges[&(a.min(b), a.max(b))] {
                        let j = j as usize;
                        if j == i || shell[j] != u32::MAX {
                            continue;
                        }
                        // Agreeing neighbours run the shared edge b→a.
                        let u = self.triangles[j];
                        let same_way = (0..3).any(|m| u[m] == a && u[(m + 1) % 3] == b);
                        if same_way {
                            self.triangles[j].swap(1, 2);
                            flipped[j] = !flipped[j];
                        }
                        shell[j] = shells;
                        queue.push_back(j);
                    }
                }
            }
            shells += 1;
        }
        let mut volume = vec![0.0f64; shells as usize];
        for (i, t) in self.triangles.iter().enumerate() {
            let [a, b, c] = t.map(|v| self.positions[v as usize].as_dvec3());
            volume[shell[i] as usize] += a.dot(b.cross(c));
        }
        for (i, t) in self.triangles.iter_mut().enumerate() {
            if volume[shell[i] as usize] < 0.0 {
                t.swap(1, 2);
                flipped[i] = !flipped[i];
            }
        }
        flipped.iter().filter(|&&f| f).count()
    }
}

/// Merges vertices with bit-identical positions (first index wins) and
/// drops the unused ones.
fn weld(
    positions: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    repairs: &mut Repairs,
) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut first: HashMap<[u32; 3], u32> = HashMap::with_capacity(positions.len());
    let mut remap = vec![u32::MAX; positions.len()];
    let mut used = vec![false; positions.len()];
    for t in &triangles {
        for &i in t {
            used[i as usize] = true;
        }
    }
    let mut kept = Vec::with_capacity(positions.len());
    for (i, p) in positions.iter().enumerate() {
        if !used[i] {
            continue;
        }
        // +0.0 and -0.0 are one position.
        let key = (*p + Vec3::ZERO).to_array().map(f32::to_bits);
        let next = kept.len() as u32;
        let at = *first.entry(key).or_insert(next);
        if at == next {
            kept.push(*p);
        } else {
            repairs.merged_vertices += 1;
        }
        remap[i] = at;
    }
    let triangles = triangles
        .into_iter()
        .map(|t| t.map(|i| remap[i as usize]))
        .collect();
    (kept, triangles)
}

/// Drops triangles that name a vertex twice or have no area, and repeats
/// of a triangle already kept (same three vertices in any order).
fn drop_degenerate(
    positions: &[Vec3],
    triangles: Vec<[u32; 3]>,
    repairs: &mut Repairs,
) -> Vec<[u32; 3]> {
    let mut seen = std::collections::HashSet::with_capacity(triangles.len());
    triangles
        .into_iter()
        .filter(|t| {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || (b - a).cross(c - a) == Vec3::ZERO {
                repairs.dropped_degenerate += 1;
                return false;
            }
            let mut key = *t;
            key.sort_unstable();
            if !seen.insert(key) {
                repairs.dropped_duplicate += 1;
                return false;
            }
            true
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit cube as 12 triangles, wound outward, each face with its own
    /// four vertices (as an exporter with per-face normals writes it).
    pub(crate) fn split_cube() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for axis in 0..3 {
            for side in [-0.5f32, 0.5] {
                let n = Vec3::AXES[axis] * side.signum();
                let u = Vec3::AXES[(axis + 1) % 3];
                let v = n.cross(u);
                let base = positions.len() as u32;
                for (a, b) in [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)] {
                    positions.push(n * 0.5 + u * a + v * b);
                }
                triangles.push([base, base + 1, base + 2]);
                triangles.push([base, base + 2, base + 3]);
            }
        }
        (positions, triangles)
    }

    #[test]
    fn a_split_cube_is_welded_and_closed() {
        let (p, t) = split_cube();
        let (mesh, repairs) = BodyMesh::new(p, t).unwrap();
        assert_eq!(mesh.positions.len(), 8);
        assert_eq!(repairs.merged_vertices, 16);
        assert_eq!(repairs.flipped, 0);
        assert!((mesh.volume() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn flipped_triangles_and_an_inside_out_mesh_are_turned() {
        let (p, mut t) = split_cube();
        t[3].swap(1, 2);
        t[7].swap(0, 1);
        let (mesh, repairs) = BodyMesh::new(p.clone(), t).unwrap();
        assert_eq!(repairs.flipped, 2);
        assert!((mesh.volume() - 1.0).abs() < 1e-9);

        let (_, t) = split_cube();
        let inverted = t.into_iter().map(|[a, b, c]| [a, c, b]).collect();
        let (mesh, repairs) = BodyMesh::new(p, inverted).unwrap();
        assert_eq!(repairs.flipped, 12);
        assert!((mesh.volume() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn bad_meshes_are_refused_by_name() {
        let (p, t) = split_cube();
        let open = t[..11].to_vec();
        let err = BodyMesh::new(p.clone(), open).unwrap_err();
        assert!(matches!(err, BodyError::Open { count: 3, .. }), "{err}");
        assert!(err.to_string().contains("not closed"), "{err}");

        let mut nan = p.clone();
        nan[5].y = f32::NAN;
        let err = BodyMesh::new(nan, t.clone()).unwrap_err();
        assert!(
            matches!(err, BodyError::BadVertex { index: 5, .. }),
            "{err}"
        );

        let mut out = t.clone();
        out[4][2] = 99;
        let err = BodyMesh::new(p.clone(), out).unwrap_err();
        assert!(
            matches!(
                err,
                BodyError::IndexOutOfRange {
                    triangle: 4,
                    index: 99,
                    vertices: 24
                }
            ),
            "{err}"
        );

        // A fin: a third triangle on one edge of the cube.
        let mut fin_p = p.clone();
        fin_p.push(Vec3::new(0.5, 0.5, 2.0));
        let mut fin = t.clone();
        let (a, b) = (t[0][0], t[0][1]);
        fin.push([a, b, fin_p.len() as u32 - 1]);
        let err = BodyMesh::new(fin_p, fin).unwrap_err();
        assert!(
            matches!(err, BodyError::NonManifold { .. } | BodyError::Open { .. }),
            "{err}"
        );

        assert_eq!(BodyMesh::new(p, vec![]).unwrap_err(), BodyError::Empty);
    }

    #[test]
    fn degenerate_and_repeated_triangles_are_dropped() {
        let (p, mut t) = split_cube();
        t.push([0, 0, 1]);
        t.push(t[2]);
        let (_, repairs) = BodyMesh::new(p, t).unwrap();
        // [0,0,1] after welding; the repeat of triangle 2.
        assert_eq!(repairs.dropped_degenerate, 1);
        assert_eq!(repairs.dropped_duplicate, 1);
    }
}
