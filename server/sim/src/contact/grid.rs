//! A uniform grid over triangles (or segments), each filed under every
//! cell its box (grown by the reach) overlaps, so a point finds every
//! triangle within the reach in its own cell, and a segment every segment
//! in the cells its box overlaps. Hand-written: parry3d's BVH answers one
//! query at a time against a fixed mesh, while a fabric's cells move every
//! tick and a tick asks tens of thousands of points at once; a sorted
//! cell list is rebuilt in one sort and read without locks.

use std::collections::HashMap;

use glam::{IVec3, Vec3};

/// Most cells one triangle is filed under (a triangle far larger than the
/// cell, e.g. one stretched by a blow-up, is filed nowhere past it).
const MAX_CELLS_PER_TRIANGLE: i64 = 512;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleGrid {
    /// Cell edge, m.
    pub cell: f32,
    /// How far around a triangle it is found, m.
    pub reach: f32,
    /// Triangle indices, grouped by cell.
    entries: Vec<u32>,
    /// Each occupied cell's run of `entries`.
    cells: HashMap<IVec3, (u32, u32)>,
}

impl TriangleGrid {
    /// A grid over `triangles` of `points`, finding each within `reach`.
    pub fn new(points: &[Vec3], triangles: &[[u32; 3]], reach: f32) -> TriangleGrid {
        let boxes = triangles.iter().map(|t| {
            let [a, b, c] = t.map(|i| points[i as usize]);
            (a.min(b).min(c), a.max(b).max(c))
        });
        Self::of_boxes(boxes, mean_edge(points, triangles), reach)
    }

    /// A grid over segments `edges` of `points`, finding each within `reach`.
    pub fn of_edges(points: &[Vec3], edges: &[[u32; 2]], reach: f32) -> TriangleGrid {
        let boxes = edges.iter().map(|e| {
            let [a, b] = e.map(|i| points[i as usize]);
            (a.min(b), a.max(b))
        });
        let mut sum = 0.0f64;
        for e in edges.iter().take(64) {
            sum += (points[e[0] as usize] - points[e[1] as usize]).length() as f64;
        }
        let mean = (sum / edges.len().clamp(1, 64) as f64) as f32;
        Self::of_boxes(boxes, mean, reach)
    }

    /// Each box, grown by `reach`, filed under every cell it overlaps, in
    /// cells about `size` (or twice the reach) wide.
    fn of_boxes(boxes: impl Iterator<Item = (Vec3, Vec3)>, size: f32, reach: f32) -> TriangleGrid {
        let cell = (size.max(2.0 * reach)).max(1e-4);
        let mut filed: Vec<(IVec3, u32)> = Vec::new();
        for (k, (lo, hi)) in boxes.enumerate() {
            let (lo, hi) = (lo - Vec3::splat(reach), hi + Vec3::splat(reach));
            if !(lo.is_finite() && hi.is_finite()) {
                continue;
            }
            let (l, h) = (key(lo, cell), key(hi, cell));
            let count = (h - l + IVec3::ONE).as_i64vec3();
            if count.x * count.y * count.z > MAX_CELLS_PER_TRIANGLE {
                continue;
            }
            for z in l.z..=h.z {
                for y in l.y..=h.y {
                    for x in l.x..=h.x {
                        filed.push((IVec3::new(x, y, z), k as u32));
                    }
                }
            }
        }
        filed.sort_unstable_by_key(|&(c, k)| (c.x, c.y, c.z, k));
        let mut cells = HashMap::new();
        let mut start = 0;
        for i in 1..=filed.len() {
            if i == filed.len() || filed[i].0 != filed[start].0 {
                cells.insert(filed[start].0, (start as u32, i as u32));
                start = i;
            }
        }
        TriangleGrid {
            cell,
            reach,
            entries: filed.into_iter().map(|(_, k)| k).collect(),
            cells,
        }
    }

    /// The triangles that may lie within the reach of `p`, in index order.
    pub fn near(&self, p: Vec3) -> &[u32] {
        if !p.is_finite() {
            return &[];
        }
        match self.cells.get(&key(p, self.cell)) {
            Some(&(a, b)) => &self.entries[a as usize..b as usize],
            None => &[],
        }
    }

    /// Those that may lie within the reach of some point of the box
    /// `lo`–`hi`, in index order, each once.
    pub fn near_box(&self, lo: Vec3, hi: Vec3) -> Vec<u32> {
        if !(lo.is_finite() && hi.is_finite()) {
            return Vec::new();
        }
        let (l, h) = (key(lo, self.cell), key(hi, self.cell));
        let count = (h - l + IVec3::ONE).as_i64vec3();
        if count.x * count.y * count.z > MAX_CELLS_PER_TRIANGLE {
            return Vec::new();
        }
        let mut out = Vec::new();
        for z in l.z..=h.z {
            for y in l.y..=h.y {
                for x in l.x..=h.x {
                    if let Some(&(a, b)) = self.cells.get(&IVec3::new(x, y, z)) {
                        out.extend_from_slice(&self.entries[a as usize..b as usize]);
                    }
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }
}

/// The mean edge of (up to 64 of) `triangles`.
fn mean_edge(points: &[Vec3], triangles: &[[u32; 3]]) -> f32 {
    let mut edge = 0.0f64;
    for t in triangles.iter().take(64) {
        edge += (points[t[0] as usize] - points[t[1] as usize]).length() as f64;
    }
    (edge / triangles.len().clamp(1, 64) as f64) as f32
}

fn key(p: Vec3, cell: f32) -> IVec3 {
    let k = (p / cell).floor();
    // Far coordinates clamp (they are refused at the API, ±10 km).
    k.clamp(Vec3::splat(-1e9), Vec3::splat(1e9)).as_ivec3()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_finds_the_triangles_within_reach_and_no_far_one() {
        let points = [
            Vec3::ZERO,
            Vec3::X * 0.01,
            Vec3::Y * 0.01,
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(1.01, 1.0, 1.0),
            Vec3::new(1.0, 1.01, 1.0),
        ];
        let grid = TriangleGrid::new(&points, &[[0, 1, 2], [3, 4, 5]], 0.002);
        assert_eq!(grid.near(Vec3::new(0.003, 0.003, 0.0015)), &[0]);
        assert_eq!(grid.near(Vec3::new(1.003, 1.003, 0.999)), &[1]);
        assert!(grid.near(Vec3::new(0.5, 0.5, 0.5)).is_empty());
        assert!(grid.near(Vec3::NAN).is_empty());
    }
}
