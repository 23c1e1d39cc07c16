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
//! Inside and distance come from geo (`Euclidean` distance to the polygon,
//! zero inside it), in f64.

use geo::{Distance, Euclidean, LineString, Point, Polygon, Validation};

use crate::error::{SpecError, SpecResult};
use crate::spec::FabricSpec;

/// Most vertices an outline may have (a flattened sleeve cap has a few
/// hundred).
pub const MAX_OUTLINE_POINTS: usize = 1 << 16;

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
/// four present weave points.
pub fn check_outline(spec: &FabricSpec) -> SpecResult<()> {
    let Some(outline) = &spec.outline else {
        return Ok(());
    };
    let bad = |m: String| Err(SpecError::field("outline", m));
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
    let present = present_points(spec).unwrap_or_default();
    let (m, n) = (spec.warp_count, spec.weft_count);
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
    Ok(())
}

/// Per weave point, row-major (`t·m + s`), whether it exists: inside the
/// outline or less than half the smaller spacing outside it; `None` where
/// the fabric has no outline (every point exists).
pub fn present_points(spec: &FabricSpec) -> Option<Vec<bool>> {
    let outline = spec.outline.as_ref()?;
    let polygon = polygon(outline);
    let half = 0.5 * spec.warp_spacing_m.min(spec.weft_spacing_m) as f64;
    let (ls, lt) = (spec.warp_spacing_m as f64, spec.weft_spacing_m as f64);
    let (m, n) = (spec.warp_count, spec.weft_count);
    Some(
        (0..n)
            .flat_map(|t| (0..m).map(move |s| (s, t)))
            .map(|(s, t)| {
                let p = Point::new(s as f64 * ls, t as f64 * lt);
                Euclidean.distance(&p, &polygon) < half
            })
            .collect(),
    )
}
