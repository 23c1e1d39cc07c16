//! A pattern panel as a fabric: the weave lattice over its outline's
//! bounding box, cut to the outline (`crate::clip`), with the warp along
//! the panel's y axis (the format's grain line: it has no other) and the
//! fabric placed where the pattern places the panel.

use glam::{EulerRot, Quat, Vec3};

use super::Panel;
use crate::error::{SpecError, SpecResult};
use crate::material::Preset;
use crate::spec::{FabricSpec, MAX_YARNS, MIN_YARNS, Placement};

/// A panel on a lattice of some spacing: its weave points' extent, its
/// outline and edges in its own frame (metres, weave point `(0,0)` at the
/// outline's low corner), and where that frame lies.
#[derive(Clone, Debug)]
pub(super) struct Region {
    pub m: usize,
    pub n: usize,
    pub outline: Vec<[f32; 2]>,
    /// Each edge's flattened points from its start to its end.
    pub edges: Vec<Vec<[f64; 2]>>,
    pub placement: Placement,
}

impl Panel {
    /// This panel in `preset` with weave points `spacing_m` apart (the
    /// pattern in `units` per metre): weave point `(0,0)` at the outline's
    /// low corner, the lattice reaching past its far corner, and every
    /// point more than half a spacing outside the outline absent.
    pub fn fabric(&self, units: f64, preset: &Preset, spacing_m: f32) -> SpecResult<FabricSpec> {
        let r = self.region(units, spacing_m)?;
        let spec = FabricSpec::panel(preset, r.m, r.n, spacing_m)
            .with_placement(r.placement)
            .with_outline(r.outline);
        spec.validate().map_err(|e| {
            SpecError::field(format!("panels.{}.{}", self.name, e.field), e.message)
        })?;
        Ok(spec)
    }

    /// The panel on a lattice `spacing_m` apart (see [`Region`]).
    pub(super) fn region(&self, units: f64, spacing_m: f32) -> SpecResult<Region> {
        let field = |f: &str| format!("panels.{}.{f}", self.name);
        if !(spacing_m.is_finite() && spacing_m > 0.0) {
            return Err(SpecError::field(
                "spacing_m",
                format!("{spacing_m} is not a spacing"),
            ));
        }
        let flat = self.outline(units);
        let ring = flat.ring();
        let (lo, hi) = (ring.iter()).fold(
            ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
            |(lo, hi), p| {
                (
                    [lo[0].min(p[0]), lo[1].min(p[1])],
                    [hi[0].max(p[0]), hi[1].max(p[1])],
                )
            },
        );
        let l = spacing_m as f64;
        let count = |extent: f64, axis: &str| -> SpecResult<usize> {
            // Past the far edge by a rounding is not a weave point more.
            let c = (extent / l - 1e-4).ceil() + 1.0;
            if !(c.is_finite() && (MIN_YARNS as f64..=MAX_YARNS as f64).contains(&c)) {
                return Err(SpecError::field(
                    field("vertices"),
                    format!(
                        "{:.1} cm along {axis} makes {c} weave points at {:.1} mm: at most {MAX_YARNS}, at least {MIN_YARNS}",
                        100.0 * extent,
                        1e3 * l
                    ),
                ));
            }
            Ok(c as usize)
        };
        let (m, n) = (count(hi[0] - lo[0], "x")?, count(hi[1] - lo[1], "y")?);
        let local = |p: &[f64; 2]| [p[0] - lo[0], p[1] - lo[1]];
        let outline = (ring.iter()).map(|p| local(p).map(|c| c as f32)).collect();
        let edges = (flat.edges.iter())
            .map(|e| e.iter().map(local).collect())
            .collect();
        let [rx, ry, rz] = self.rotation_deg.map(|d| (d as f32).to_radians());
        let placement = Placement {
            translation: Vec3::from_array(self.to_world(lo, units).map(|c| c as f32)),
            // R = Rz·Ry·Rx, as the format applies it.
            rotation: Quat::from_euler(EulerRot::ZYX, rz, ry, rx),
        };
        Ok(Region {
            m,
            n,
            outline,
            edges,
            placement,
        })
    }
}
