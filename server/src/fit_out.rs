//! A garment as its weave points (pair midpoints), one vertex each, with
//! its fit map (`twill_sim::FitMap`) per vertex: the mesh `twill drape`
//! writes, its attributes `_STRAIN_WARP`, `_STRAIN_WEFT`, `_STRAIN_BIAS`,
//! `_PRESSURE` (Pa) and `_GAP` (m).

use glam::Vec3;
use twill_sim::tessellate::{Geometry, TriangleMesh};
use twill_sim::{FitMap, Solver};

/// The fit attributes' glTF names (without the `_` glTF adds), in the order
/// [`fit_mesh`] answers their values.
pub const FIT_ATTRIBUTES: [&str; 5] = [
    "STRAIN_WARP",
    "STRAIN_WEFT",
    "STRAIN_BIAS",
    "PRESSURE",
    "GAP",
];

/// The present weave points of `solver` as a triangle mesh over its intact
/// cells, and `fit`'s five planes on the same vertices.
pub fn fit_mesh(solver: &dyn Solver, fit: &FitMap) -> (Geometry, [Vec<f32>; 5]) {
    let p = solver.particles();
    let (m, n) = (p.m, p.n);
    let absent = solver.absent_points();
    let conn = solver.connectivity();
    let mut vertex = vec![u32::MAX; m * n];
    let mut tri = TriangleMesh {
        positions: Vec::new(),
        normals: Vec::new(),
        colors: Vec::new(),
        uvs: Vec::new(),
        indices: Vec::new(),
    };
    let mut planes: [Vec<f32>; 5] = Default::default();
    for t in 0..n {
        for s in 0..m {
            let i = t * m + s;
            if absent.get(i).copied().unwrap_or(false) {
                continue;
            }
            vertex[i] = tri.positions.len() as u32;
            tri.positions.push(p.point(s, t).to_array());
            tri.colors.push([200, 200, 200, 255]);
            tri.uvs
                .push([s as f32 / (m - 1) as f32, t as f32 / (n - 1) as f32]);
            let values = [
                fit.strain_warp[i],
                fit.strain_weft[i],
                fit.strain_bias[i],
                fit.pressure_pa[i],
                fit.gap_m[i],
            ];
            for (plane, v) in planes.iter_mut().zip(values) {
                plane.push(v);
            }
        }
    }
    let mut normals = vec![Vec3::ZERO; tri.positions.len()];
    for t in 0..n.saturating_sub(1) {
        for s in 0..m.saturating_sub(1) {
            if !conn.cell_intact(s, t) {
                continue;
            }
            let i = t * m + s;
            let q = [i, i + 1, i + m, i + m + 1].map(|j| vertex[j]);
            if q.contains(&u32::MAX) {
                continue;
            }
            for [a, b, c] in [[q[0], q[1], q[3]], [q[0], q[3], q[2]]] {
                let at = |k: u32| Vec3::from_array(tri.positions[k as usize]);
                let face = (at(b) - at(a)).cross(at(c) - at(a));
                for k in [a, b, c] {
                    normals[k as usize] += face;
                }
                tri.indices.extend([a, b, c]);
            }
        }
    }
    tri.normals = (normals.iter())
        .map(|v| v.try_normalize().unwrap_or(Vec3::Z).to_array())
        .collect();
    (
        Geometry {
            triangles: tri,
            lines: Default::default(),
        },
        planes,
    )
}
