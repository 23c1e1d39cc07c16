//! A whole pattern as one garment fabric ([`crate::garment`]): every panel
//! on one lattice in its own run of columns, and each stitch of the
//! pattern a seam whose stitches pair the two edges' weave points by arc
//! length.

use super::{Pattern, Stitch, fabric::Region};
use crate::error::{SpecError, SpecResult};
use crate::garment::{Garment, GarmentPanel, PANEL_GAP, SEAM_EFFICIENCY, Seam};
use crate::material::Preset;
use crate::spec::{FabricSpec, MAX_YARNS};

/// Default sewing time, s.
pub const SEW_SECONDS: f32 = 1.0;

/// How far from an edge's point its stitch looks for a weave point of the
/// panel, in spacings.
const REACH: i64 = 3;

impl Pattern {
    /// The pattern in `preset` with weave points `spacing_m` apart, its
    /// seams closing over [`SEW_SECONDS`], as stiff as a weft link and
    /// breaking at [`SEAM_EFFICIENCY`] of what a link breaks at.
    pub fn garment(&self, preset: &Preset, spacing_m: f32) -> SpecResult<FabricSpec> {
        let regions = (self.panels.iter())
            .map(|p| p.region(self.units_in_meter, spacing_m))
            .collect::<SpecResult<Vec<Region>>>()?;
        let mut first = Vec::new();
        let mut m = 0;
        for r in &regions {
            first.push(m);
            m += r.m + PANEL_GAP;
        }
        let m = m - PANEL_GAP;
        if m > MAX_YARNS {
            return Err(SpecError::field(
                "panels",
                format!(
                    "the panels side by side make {m} weave points across at {:.1} mm: at most {MAX_YARNS}",
                    1e3 * spacing_m
                ),
            ));
        }
        let n = regions.iter().map(|r| r.n).max().unwrap_or(0);
        let panels = (self.panels.iter().zip(&regions).zip(&first))
            .map(|((p, r), &first)| GarmentPanel {
                name: p.name.clone(),
                first_column: first as u32,
                columns: r.m as u32,
                outline: r.outline.clone(),
                placement: r.placement,
            })
            .collect();
        let mut spec = FabricSpec::panel(preset, m, n, spacing_m);
        // A link of the weaker direction breaks at its tensile stiffness ×
        // tear strain × spacing; a stitch at SEAM_EFFICIENCY of that.
        let (weft, warp) = (&preset.material.weft, &preset.material.warp);
        let link_breaks = (weft.tensile_stiffness_n_per_m * weft.tear_strain)
            .min(warp.tensile_stiffness_n_per_m * warp.tear_strain)
            * spacing_m;
        spec.garment = Some(Garment {
            panels,
            seams: Vec::new(),
            sew_seconds: SEW_SECONDS,
            seam_stiffness_n_per_m: weft.tensile_stiffness_n_per_m,
            seam_strength_n: SEAM_EFFICIENCY * link_breaks,
        });
        let present = spec.validate_present()?.expect("a garment has a mask");
        let lattice = Lattice {
            m,
            spacing: spacing_m as f64,
            present: &present,
        };
        let seams = (self.stitches.iter().enumerate())
            .map(|(i, st)| self.seam(i, st, &regions, &first, &lattice))
            .collect::<SpecResult<Vec<Seam>>>()?;
        spec.garment.as_mut().expect("set above").seams = seams;
        spec.validate()?;
        Ok(spec)
    }

    /// Stitch `i` as a seam: as many points along each edge as the longer
    /// has spacings, at equal fractions of each's length (the end of `a`
    /// meeting the start of `b`, or start meeting start where
    /// `right_wrong`), each at its panel's nearest weave point.
    fn seam(
        &self,
        i: usize,
        st: &Stitch,
        regions: &[Region],
        first: &[usize],
        lattice: &Lattice,
    ) -> SpecResult<Seam> {
        let side = |r: &super::EdgeRef| {
            let k = (self.panels.iter())
                .position(|p| p.name == r.panel)
                .expect("checked when read");
            (k, &regions[k].edges[r.edge])
        };
        let (ka, a) = side(&st.a);
        let (kb, b) = side(&st.b);
        let (la, lb) = (length(a), length(b));
        let count = ((la.max(lb) / lattice.spacing).ceil() as usize + 1).max(2);
        let mut stitches: Vec<[u32; 2]> = Vec::new();
        for k in 0..count {
            let u = k as f64 / (count - 1) as f64;
            let v = if st.right_wrong { u } else { 1.0 - u };
            let found = [
                lattice.nearest(along(a, u * la), first[ka], regions[ka].m),
                lattice.nearest(along(b, v * lb), first[kb], regions[kb].m),
            ];
            let [Some(pa), Some(pb)] = found else {
                return Err(SpecError::field(
                    format!("stitches[{i}]"),
                    format!(
                        "no weave point within {REACH} spacings of its edges at {:.0} % of their length",
                        100.0 * u
                    ),
                ));
            };
            if pa != pb && stitches.last() != Some(&[pa, pb]) {
                stitches.push([pa, pb]);
            }
        }
        let edge = |r: &super::EdgeRef| format!("{}.edges[{}]", r.panel, r.edge);
        Ok(Seam {
            name: format!("{}–{}", edge(&st.a), edge(&st.b)),
            stitches,
        })
    }
}

/// The garment's lattice as stitches look for points on it.
struct Lattice<'a> {
    m: usize,
    spacing: f64,
    present: &'a [bool],
}

impl Lattice<'_> {
    /// The present weave point of columns `first..first + columns` nearest
    /// to `p` (the run's frame, metres), within [`REACH`] spacings.
    fn nearest(&self, p: [f64; 2], first: usize, columns: usize) -> Option<u32> {
        let rows = self.present.len() / self.m;
        let (cs, ct) = (
            (p[0] / self.spacing).round() as i64,
            (p[1] / self.spacing).round() as i64,
        );
        let mut best: Option<(f64, u32)> = None;
        for t in (ct - REACH).max(0)..=(ct + REACH).min(rows as i64 - 1) {
            for s in (cs - REACH).max(0)..=(cs + REACH).min(columns as i64 - 1) {
                let i = t as usize * self.m + first + s as usize;
                if !self.present[i] {
                    continue;
                }
                let d = (s as f64 * self.spacing - p[0]).powi(2)
                    + (t as f64 * self.spacing - p[1]).powi(2);
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, i as u32));
                }
            }
        }
        best.map(|(_, i)| i)
    }
}

fn length(poly: &[[f64; 2]]) -> f64 {
    poly.windows(2).map(|w| dist(w[0], w[1])).sum()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
}

/// The point `at` metres along `poly` from its start.
fn along(poly: &[[f64; 2]], at: f64) -> [f64; 2] {
    let mut left = at;
    for w in poly.windows(2) {
        let d = dist(w[0], w[1]);
        if left <= d && d > 0.0 {
            let f = left / d;
            return [
                w[0][0] + f * (w[1][0] - w[0][0]),
                w[0][1] + f * (w[1][1] - w[0][1]),
            ];
        }
        left -= d;
    }
    *poly.last().expect("an edge has two points")
}
