//! A panel's outline in metres: each edge flattened (lyon_geom's Bézier
//! and arc flattening) to within [`FLATTEN_TOLERANCE_M`], checked for
//! self-crossings (geo's polygon validation), measured, and placed in 3D.

use geo::Validation;
use lyon_geom::{
    Angle, ArcFlags, CubicBezierSegment, QuadraticBezierSegment, SvgArc, point, vector,
};

use super::{Curve, Panel, Pattern, PatternError, refuse};

/// Largest distance between a flattened edge and its curve, m.
pub const FLATTEN_TOLERANCE_M: f64 = 5e-5;

/// Longest of two stitched edges over the shorter: up to this the seam eases
/// the longer one in (sleeve caps and waists are cut with a few per cent of
/// ease); past it the pattern is refused.
pub const MAX_STITCH_RATIO: f64 = 1.5;

/// A panel's closed outline in its own plane, metres.
#[derive(Clone, Debug, PartialEq)]
pub struct Outline {
    /// Each edge's points, from its start to its end (the end is the next
    /// edge's start).
    pub edges: Vec<Vec<[f64; 2]>>,
}

impl Outline {
    /// The outline's points once each, in order.
    pub fn ring(&self) -> Vec<[f64; 2]> {
        self.edges
            .iter()
            .flat_map(|e| e[..e.len() - 1].iter().copied())
            .collect()
    }

    /// Signed area, m²: positive when counter-clockwise (the front side).
    pub fn signed_area(&self) -> f64 {
        let r = self.ring();
        (0..r.len())
            .map(|i| {
                let (a, b) = (r[i], r[(i + 1) % r.len()]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum::<f64>()
            / 2.0
    }

    /// Length of edge `e` along its curve, m.
    pub fn edge_length(&self, e: usize) -> f64 {
        self.edges[e]
            .windows(2)
            .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
            .sum()
    }

    pub fn perimeter(&self) -> f64 {
        (0..self.edges.len()).map(|e| self.edge_length(e)).sum()
    }
}

impl Panel {
    /// The outline, flattened, in metres (`units` per metre).
    pub fn outline(&self, units: f64) -> Outline {
        let edges = self
            .edges
            .iter()
            .map(|e| {
                let [a, b] = e.endpoints.map(|i| self.vertices[i].map(|c| c / units));
                flatten(a, b, e.curve, units)
            })
            .collect();
        Outline { edges }
    }

    /// A point of the panel's plane (metres) in the world: `R·[x, y, 0] + t`,
    /// `R = Rz·Ry·Rx`, the translation in metres too.
    pub fn to_world(&self, p: [f64; 2], units: f64) -> [f64; 3] {
        let [rx, ry, rz] = self.rotation_deg.map(f64::to_radians);
        let (x, y, z) = (p[0], p[1], 0.0);
        // Rx, then Ry, then Rz.
        let (y, z) = (y * rx.cos() - z * rx.sin(), y * rx.sin() + z * rx.cos());
        let (x, z) = (x * ry.cos() + z * ry.sin(), -x * ry.sin() + z * ry.cos());
        let (x, y) = (x * rz.cos() - y * rz.sin(), x * rz.sin() + y * rz.cos());
        let t = self.translation.map(|c| c / units);
        [x + t[0], y + t[1], z + t[2]]
    }
}

/// The points of one edge from `a` to `b` (metres), both included.
fn flatten(a: [f64; 2], b: [f64; 2], curve: Curve, units: f64) -> Vec<[f64; 2]> {
    let (pa, pb) = (point(a[0], a[1]), point(b[0], b[1]));
    let d = pb - pa;
    // Relative control point: along the edge and across it (perp = (−dy, dx)).
    let control = |c: [f64; 2]| pa + d * c[0] + vector(-d.y, d.x) * c[1];
    let mut out = vec![a];
    let mut push = |p: lyon_geom::Point<f64>| out.push([p.x, p.y]);
    match curve {
        Curve::Straight => push(pb),
        Curve::Quadratic(c) => QuadraticBezierSegment {
            from: pa,
            ctrl: control(c),
            to: pb,
        }
        .for_each_flattened(FLATTEN_TOLERANCE_M, &mut |l| push(l.to)),
        Curve::Cubic([c1, c2]) => CubicBezierSegment {
            from: pa,
            ctrl1: control(c1),
            ctrl2: control(c2),
            to: pb,
        }
        .for_each_flattened(FLATTEN_TOLERANCE_M, &mut |l| push(l.to)),
        Curve::Circle {
            radius,
            large_arc,
            right,
        } => {
            let r = radius / units;
            let arc = |sweep: bool| {
                SvgArc {
                    from: pa,
                    to: pb,
                    radii: vector(r, r),
                    x_rotation: Angle::radians(0.0),
                    flags: ArcFlags { large_arc, sweep },
                }
                .to_arc()
            };
            // The sweep whose middle lies on the side `right` names.
            let side = |arc: &lyon_geom::Arc<f64>| d.cross(arc.sample(0.5) - pa) < 0.0;
            let mut chosen = arc(true);
            if side(&chosen) != right {
                chosen = arc(false);
            }
            chosen.for_each_flattened(FLATTEN_TOLERANCE_M, &mut |l| push(l.to));
            // The arc's last point lands on `b` to rounding; make it exact.
            let last = out.len() - 1;
            out[last] = b;
        }
    }
    out
}

impl Pattern {
    /// Each outline closes without crossing itself; each stitch's edges
    /// are within [`MAX_STITCH_RATIO`] of each other's length.
    pub(super) fn check_geometry(&self) -> Result<(), PatternError> {
        for p in &self.panels {
            let ring: Vec<(f64, f64)> = p
                .outline(self.units_in_meter)
                .ring()
                .iter()
                .map(|q| (q[0], q[1]))
                .collect();
            let polygon = geo::Polygon::new(geo::LineString::from(ring), vec![]);
            if let Err(e) = polygon.check_validation() {
                return refuse(
                    format!("panels.{}", p.name),
                    format!("the outline is not a simple polygon: {e}"),
                );
            }
        }
        for (i, s) in self.stitches.iter().enumerate() {
            let len = |r: &super::EdgeRef| {
                let p = self.panel(&r.panel).expect("checked when read");
                p.outline(self.units_in_meter).edge_length(r.edge)
            };
            let (a, b) = (len(&s.a), len(&s.b));
            let ratio = a.max(b) / a.min(b);
            if ratio.is_nan() || ratio > MAX_STITCH_RATIO {
                return refuse(
                    format!("stitches[{i}]"),
                    format!(
                        "its edges are {:.1} and {:.1} cm long ({ratio:.2}×): past {MAX_STITCH_RATIO}× a seam cannot ease one into the other",
                        100.0 * a,
                        100.0 * b
                    ),
                );
            }
        }
        Ok(())
    }
}
