//! A panel's outline over its weave lattice: which weave points exist.
//!
//! A fabric with an outline ([`FabricSpec::outline`], a closed polygon in
//! the fabric's own plane) is the rectangle of weave points around it with
//! those outside removed: a weave point exists where it lies inside the
//! outline or less than half a spacing (the smaller one) outside it, so
//! every point on the lattice's new border is within half a spacing of the
//! outline (inside it by less than half, or outside by less). An absent
//! point has no links (every link to it is severed for good: no mend, no
//! reset brings it back), no weight and no motion; it meets no collider
//! and no other fabric, and a pin may not hold it. The rectangle's arrays
//! keep a place for it, so the row-blocked passes run unchanged.
//!
//! The outline is checked with geo (a simple polygon). Which points lie
//! inside it or near it is found by hand, in f64, in time linear in the
//! rows times the edges plus the perimeter in spacings: rows filled
//! between the outline's crossings (even–odd), then each edge marks the
//! points within half a spacing of it. geo answers one point at a time
//! against every edge, which for a 4096² lattice and a finely flattened
//! outline is 10¹¹ tests.

use geo::{LineString, Polygon, Validation};

use crate::error::{SpecError, SpecResult};
use crate::spec::FabricSpec;

/// Most vertices an outline may have (a flattened sleeve cap has a few
/// hundred).
pub const MAX_OUTLINE_POINTS: usize = 8192;

/// The outline as a geo polygon.
fn polygon(outline: &[[f32; 2]]) -> Polygon<f64> {
    let ring: Vec<(f64, f64)> = (outline.iter())
        .map(|p| (p[0] as f64, p[1] as f64))
        .collect();
    Polygon::new(LineString::from(ring), vec![])
}

/// Checks `spec`'s outline: at least three finite points, at most
/// [`MAX_OUTLINE_POINTS`], a simple polygon (closed by its last edge back to
/// the first point, not crossing itself), holding at least one cell of
/// four present weave points. Returns [`present_points`], which it needs.
pub fn check_outline(spec: &FabricSpec) -> SpecResult<Option<Vec<bool>>> {
    let Some(outline) = &spec.outline else {
        return Ok(None);
    };
    let lattice = Region::of(spec, spec.warp_count);
    check_ring("outline", outline, lattice).map(Some)
}

/// The part of a lattice an outline clips: `m×n` weave points with the
/// spacings of `spec` (a garment panel's columns, or the whole fabric).
#[derive(Clone, Copy, Debug)]
pub struct Region {
    pub m: usize,
    pub n: usize,
    pub spacing: [f64; 2],
}

impl Region {
    pub fn of(spec: &FabricSpec, m: usize) -> Region {
        Region {
            m,
            n: spec.weft_count,
            spacing: [spec.warp_spacing_m as f64, spec.weft_spacing_m as f64],
        }
    }
}

/// [`check_outline`] for one outline over `region`, refused under `field`;
/// answers [`present_in`].
pub fn check_ring(field: &str, outline: &[[f32; 2]], region: Region) -> SpecResult<Vec<bool>> {
    let bad = |m: String| Err(SpecError::field(field, m));
    if outline.len() < 3 {
        return bad(format!(
            "{} points: an outline needs at least 3",
            outline.len()
        ));
    }
    if outline.len() > MAX_OUTLINE_POINTS {
        return bad(format!("more than {MAX_OUTLINE_POINTS} points"));
    }
    if let Some(i) = outline
        .iter()
        .position(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        return bad(format!("point {i} is not finite: {:?}", outline[i]));
    }
    if let Err(e) = polygon(outline).check_validation() {
        return bad(format!("not a simple polygon: {e}"));
    }
    let present = present_in(outline, region);
    let (m, n) = (region.m, region.n);
    let cell = (0..n - 1).any(|t| {
        (0..m - 1).any(|s| {
            [(s, t), (s + 1, t), (s, t + 1), (s + 1, t + 1)]
                .iter()
                .all(|&(s, t)| present[t * m + s])
        })
    });
    if !cell {
        return bad(
            "it holds no cell of the lattice: no weave point, or too few to form one".into(),
        );
    }
    Ok(present)
}

/// Per weave point, row-major (`t·m + s`), whether it exists: inside the
/// outline or less than half the smaller spacing outside it; `None` where
/// the fabric has no outline (every point exists).
pub fn present_points(spec: &FabricSpec) -> Option<Vec<bool>> {
    let outline = spec.outline.as_ref()?;
    Some(present_in(outline, Region::of(spec, spec.warp_count)))
}

/// [`present_points`] of one outline over `region`, row-major `t·m + s`.
pub fn present_in(outline: &[[f32; 2]], region: Region) -> Vec<bool> {
    let v: Vec<[f64; 2]> = (outline.iter())
        .map(|p| [p[0] as f64, p[1] as f64])
        .collect();
    let [ls, lt] = region.spacing;
    let half = 0.5 * ls.min(lt);
    let (m, n) = (region.m, region.n);
    let mut present = vec![false; m * n];
    let edges = || (0..v.len()).map(|i| (v[i], v[(i + 1) % v.len()]));
    // Inside: each row between pairs of the outline's crossings of it.
    let mut xs = Vec::new();
    for t in 0..n {
        let y = t as f64 * lt;
        xs.clear();
        for (a, b) in edges() {
            if (a[1] > y) != (b[1] > y) {
                xs.push(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]));
            }
        }
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            let from = (pair[0] / ls).ceil().max(0.0) as usize;
            let to = ((pair[1] / ls).floor() + 1.0).clamp(0.0, m as f64) as usize;
            for s in from..to {
                if (s as f64 * ls) > pair[0] && (s as f64 * ls) < pair[1] {
                    present[t * m + s] = true;
                }
            }
        }
    }
    // Near: the points within half a spacing of each edge, row by row
    // over the stretch of the edge within half a spacing of the row (so an
    // edge costs its length in spacings, not its bounding box).
    let range = |lo: f64, hi: f64, l: f64, len: usize| {
        let from = (lo / l).ceil().max(0.0);
        let to = (hi / l).floor().min(len as f64 - 1.0);
        (from as usize)..=(to.max(from - 1.0) as usize)
    };
    for (a, b) in edges() {
        let d = [b[0] - a[0], b[1] - a[1]];
        let dd = d[0] * d[0] + d[1] * d[1];
        let rows = range(a[1].min(b[1]) - half, a[1].max(b[1]) + half, lt, n);
        if a[1].min(b[1]) - half > (n - 1) as f64 * lt || a[1].max(b[1]) + half < 0.0 {
            continue;
        }
        for t in rows {
            let y = t as f64 * lt;
            // The edge's parameters with y within half a spacing of the row.
            let (u0, u1) = if d[1].abs() > 0.0 {
                let (p, q) = ((y - half - a[1]) / d[1], (y + half - a[1]) / d[1]);
                (p.min(q).max(0.0), p.max(q).min(1.0))
            } else {
                (0.0, 1.0)
            };
            if u0 > u1 {
                continue;
            }
            let (x0, x1) = (a[0] + u0 * d[0], a[0] + u1 * d[0]);
            let cols = range(x0.min(x1) - half, x0.max(x1) + half, ls, m);
            if x0.min(x1) - half > (m - 1) as f64 * ls || x0.max(x1) + half < 0.0 {
                continue;
            }
            for s in cols {
                let p = [s as f64 * ls - a[0], t as f64 * lt - a[1]];
                let u = if dd > 0.0 {
                    ((p[0] * d[0] + p[1] * d[1]) / dd).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (ex, ey) = (p[0] - u * d[0], p[1] - u * d[1]);
                if ex * ex + ey * ey < half * half {
                    present[t * m + s] = true;
                }
            }
        }
    }
    present
}

#[cfg(test)]
mod tests {
    use geo::{Distance, Euclidean, Point};

    use super::*;
    use crate::material::preset;

    /// The rows-and-edges fill against geo, one point at a time: star
    /// outlines of random radii over lattices of several spacings, some
    /// reaching past the lattice.
    #[test]
    fn present_points_agree_with_geo_point_by_point() {
        let mut seed = 7u64;
        let mut random = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 40) as f64 / (1u64 << 24) as f64
        };
        for case in 0..24 {
            let spacing = [2e-3, 5e-3, 7.3e-3][case % 3];
            let (cx, cy) = (0.05 + 0.1 * random(), 0.05 + 0.1 * random());
            let k = 5 + (case % 7) * 3;
            let outline: Vec<[f32; 2]> = (0..k)
                .map(|i| {
                    let a = i as f64 / k as f64 * std::f64::consts::TAU;
                    let r = 0.02 + 0.08 * random();
                    [(cx + r * a.cos()) as f32, (cy + r * a.sin()) as f32]
                })
                .collect();
            let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), 40, 33, spacing)
                .with_outline(outline.clone());
            let got = present_points(&spec).unwrap();
            let poly = polygon(&outline);
            let half = 0.5 * spacing as f64;
            let mut differ = 0;
            for t in 0..33 {
                for s in 0..40 {
                    let p = Point::new(s as f64 * spacing as f64, t as f64 * spacing as f64);
                    let d = Euclidean.distance(&p, &poly);
                    // Exactly at half a spacing either answer is right.
                    if (d - half).abs() > 1e-9 && (d < half) != got[t * 40 + s] {
                        differ += 1;
                    }
                }
            }
            assert_eq!(differ, 0, "case {case}: {differ} points differ from geo");
        }
    }
}
