//! A garment as one fabric (DESIGN §8): its panels side by side on one
//! weave lattice, each in its own run of columns, cut to its outline and
//! placed in 3D by its own placement, and seams whose stitches pair weave
//! points of two panel edges. One lattice keeps everything a fabric has
//! (the pair model, the connectivity, tearing, cuts, pins, contact, saved
//! state) and lets the seams act inside every substep, where panels as
//! separate fabrics could meet only once a tick.
//!
//! The columns between two panels hold no weave point, so no link joins
//! two panels; only stitches do. A stitch is one more link of the
//! connectivity (`LinkDir::Seam`, numbered by its place in the garment's
//! seams): it starts open, at the gap the placements leave, closes over
//! [`Garment::sew_seconds`] and then holds its points together with
//! [`Garment::seam_stiffness_n_per_m`] (`solver/lattice/seams.rs`) until
//! its force passes [`Garment::seam_strength_n`].

/// A seam's strength over its fabric's, per stitch against per link (a
/// plain seam in a woven fabric holds less than the cloth beside it, so
/// seams part first): a chosen figure, not a measured one.
pub const SEAM_EFFICIENCY: f32 = 0.8;

use serde::{Deserialize, Serialize};

use crate::clip::{Region, check_ring};
use crate::error::{SpecError, SpecResult};
use crate::spec::{FabricSpec, Placement};

/// Empty columns between two panels' runs.
pub const PANEL_GAP: usize = 2;

/// At most this many panels, and this many stitches in all.
pub const MAX_PANELS: usize = 64;
pub const MAX_STITCHES: usize = 1 << 16;

/// Longest sewing time, s.
pub const MAX_SEW_SECONDS: f32 = 60.0;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Garment {
    /// In column order.
    pub panels: Vec<GarmentPanel>,
    pub seams: Vec<Seam>,
    /// Seconds an open seam takes to close: each stitch's target gap falls
    /// from its gap at the layout to zero over it.
    pub sew_seconds: f32,
    /// A closed stitch's stiffness, N/m (a stretch link's, by default).
    pub seam_stiffness_n_per_m: f32,
    /// The force a sewn stitch breaks at, N (infinite: it never tears).
    pub seam_strength_n: f32,
}

/// One pattern piece: columns `first_column..first_column + columns` of the
/// lattice, all rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GarmentPanel {
    pub name: String,
    pub first_column: u32,
    pub columns: u32,
    /// Its outline in its own frame (m; its first column's weave point of
    /// row 0 at the origin, x along `s`, y along `t`).
    pub outline: Vec<[f32; 2]>,
    /// Where its own frame lies in the garment's (the fabric's placement
    /// then places the garment).
    pub placement: Placement,
}

/// Stitches pairing weave points (row-major `t·m + s`) of two edges.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Seam {
    pub name: String,
    pub stitches: Vec<[u32; 2]>,
}

impl Garment {
    /// Every stitch, numbered as the connectivity numbers seam links:
    /// seam by seam, in order.
    pub fn stitches(&self) -> impl Iterator<Item = [u32; 2]> + '_ {
        self.seams.iter().flat_map(|s| s.stitches.iter().copied())
    }

    pub fn stitch_count(&self) -> usize {
        self.seams.iter().map(|s| s.stitches.len()).sum()
    }

    /// The panel whose run holds column `s` (the one before it for the
    /// empty columns between runs).
    pub fn panel_of(&self, s: usize) -> &GarmentPanel {
        let k = self
            .panels
            .partition_point(|p| p.first_column as usize <= s)
            .max(1);
        &self.panels[k - 1]
    }

    /// The seam and the index within it of stitch `k`.
    pub fn seam_of(&self, k: usize) -> Option<(&Seam, usize)> {
        let mut k = k;
        for seam in &self.seams {
            if k < seam.stitches.len() {
                return Some((seam, k));
            }
            k -= seam.stitches.len();
        }
        None
    }

    /// Checks the garment against its fabric and answers which weave points
    /// exist: those of each panel's outline within its run.
    pub(crate) fn check(&self, spec: &FabricSpec) -> SpecResult<Vec<bool>> {
        let (m, n) = (spec.warp_count, spec.weft_count);
        if self.panels.is_empty() || self.panels.len() > MAX_PANELS {
            return Err(SpecError::field(
                "garment.panels",
                format!("{} panels: 1..={MAX_PANELS}", self.panels.len()),
            ));
        }
        if !(self.sew_seconds.is_finite() && (0.0..=MAX_SEW_SECONDS).contains(&self.sew_seconds)) {
            return Err(SpecError::field(
                "garment.sew_seconds",
                format!("{} is outside 0..={MAX_SEW_SECONDS}", self.sew_seconds),
            ));
        }
        let k = self.seam_stiffness_n_per_m;
        if !(k.is_finite() && k > 0.0) {
            return Err(SpecError::field(
                "garment.seam_stiffness_n_per_m",
                format!("{k} is not a stiffness"),
            ));
        }
        let f = self.seam_strength_n;
        if f.is_nan() || f <= 0.0 {
            return Err(SpecError::field(
                "garment.seam_strength_n",
                format!("{f} is not a breaking force"),
            ));
        }
        let mut present = vec![false; m * n];
        let mut end = 0usize;
        for (i, p) in self.panels.iter().enumerate() {
            let field = |f: &str| format!("garment.panels.{}.{f}", p.name);
            let (first, cols) = (p.first_column as usize, p.columns as usize);
            if (i > 0 && first < end + 1) || cols < 2 || first + cols > m {
                return Err(SpecError::field(
                    field("columns"),
                    format!(
                        "columns {first}..{}: runs must lie within the {m} columns, in order, at least 2 wide, an empty column apart",
                        first + cols
                    ),
                ));
            }
            end = first + cols;
            check_placement(&p.placement, &field("placement"))?;
            let region = Region::of(spec, cols);
            let own = check_ring(&field("outline"), &p.outline, region)?;
            for t in 0..n {
                present[t * m + first..][..cols].copy_from_slice(&own[t * cols..][..cols]);
            }
        }
        let count = self.stitch_count();
        if count > MAX_STITCHES {
            return Err(SpecError::field(
                "garment.seams",
                format!("{count} stitches: at most {MAX_STITCHES}"),
            ));
        }
        for seam in &self.seams {
            for (j, st) in seam.stitches.iter().enumerate() {
                let ok = st[0] != st[1]
                    && st
                        .iter()
                        .all(|&i| (i as usize) < m * n && present[i as usize]);
                if !ok {
                    return Err(SpecError::field(
                        format!("garment.seams.{}.stitches[{j}]", seam.name),
                        format!(
                            "{st:?} must join two different weave points that exist (of {m}×{n})"
                        ),
                    ));
                }
            }
        }
        Ok(present)
    }
}

pub(crate) fn check_placement(p: &Placement, field: &str) -> SpecResult<()> {
    if !p.translation.is_finite() || p.translation.abs().max_element() > crate::MAX_COORDINATE_M {
        return Err(SpecError::field(
            format!("{field}.translation"),
            "must be finite and within 10 km of the origin",
        ));
    }
    if !p.rotation.is_finite() || (p.rotation.length() - 1.0).abs() > 1e-3 {
        return Err(SpecError::field(
            format!("{field}.rotation"),
            "must be a unit quaternion",
        ));
    }
    Ok(())
}
