//! Fit maps (DESIGN §8): per weave point, how a garment wears. Strain
//! along the warp, the weft and the bias (the cell diagonals) from the
//! pair midpoints against their rest spacing; the distance to the nearest
//! collider's surface; and contact pressure where the point touches one,
//! from the membrane's equilibrium there: the body holds the cloth's
//! tension round its curvature, `p = −(T_weft·κ_weft + T_warp·κ_warp)`.
//! (How far the collision pass pushes a point out per substep, `m·δ/τ²`,
//! read 0.5 % of T/r on a tube stretched round a cylinder: the faithful
//! solver's iterations leave most of the tension unsolved within a
//! substep, so it is not used.)

use serde::{Deserialize, Serialize};

/// Farthest a gap is measured, m; a point farther reads this.
pub const GAP_REACH_M: f32 = 0.05;

/// A point this close to a collider's surface (its thickness counted as
/// surface, the pair's clearance added) touches it, m.
pub const CONTACT_M: f32 = 1e-3;

/// Per weave point (row-major `t·m + s`); absent points read 0.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FitMap {
    pub m: usize,
    pub n: usize,
    /// Mean strain of the point's intact warp links (along `t`), weft
    /// links (along `s`) and cell diagonals; 0 where it has none.
    pub strain_warp: Vec<f32>,
    pub strain_weft: Vec<f32>,
    pub strain_bias: Vec<f32>,
    /// Contact pressure, Pa, where the point touches a collider.
    pub pressure_pa: Vec<f32>,
    /// Distance from the nearest collider's surface (its thickness
    /// counted as surface), m, up to [`GAP_REACH_M`]; negative inside.
    pub gap_m: Vec<f32>,
}

/// Strain sums and counts per point, averaged at the end.
pub(crate) struct Mean {
    sum: Vec<f32>,
    count: Vec<u32>,
}

impl Mean {
    pub(crate) fn new(points: usize) -> Mean {
        Mean {
            sum: vec![0.0; points],
            count: vec![0; points],
        }
    }

    /// One link from `a` to `b` of strain `e`.
    pub(crate) fn add(&mut self, a: usize, b: usize, e: f32) {
        for i in [a, b] {
            self.sum[i] += e;
            self.count[i] += 1;
        }
    }

    pub(crate) fn finish(self) -> Vec<f32> {
        (self.sum.iter().zip(&self.count))
            .map(|(&s, &c)| if c > 0 { s / c as f32 } else { 0.0 })
            .collect()
    }
}
