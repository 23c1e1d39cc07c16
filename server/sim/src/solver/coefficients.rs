//! From a material's real properties to the spring constants the explicit
//! substep can hold (docs/model.md, "Integration and stiffness").
//!
//! Every spring constant is `min(real, cap·m/τ²)` with `m` half a weave
//! point's mass. Both models use the same constants per weave point, so a
//! single particle (mass `2m`) feels what a pair feels together; that is what
//! makes them drape alike at the panel scale.

use crate::params::{Method, SimParams};
use crate::spec::{FabricSpec, StiffnessLine};

/// One spring group's stiffness and damping.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpringCoeff {
    /// Spring constant used, N/m.
    pub k: f32,
    /// Damping coefficient along the link, N·s/m.
    pub c: f32,
    /// Spring constant the material asks for, N/m (for the report only).
    pub real_k: f32,
    /// Stiffness multiplier while the link is shorter than rest (buckling).
    pub compression_ratio: f32,
}

impl SpringCoeff {
    fn new(
        real_k: f32,
        cap: f32,
        damping_ratio: f32,
        reduced_mass: f32,
        compression_ratio: f32,
    ) -> SpringCoeff {
        let k = real_k.min(cap).max(0.0);
        SpringCoeff {
            k,
            c: 2.0 * damping_ratio * (k * reduced_mass).sqrt(),
            real_k,
            compression_ratio,
        }
    }
}

/// All coefficients of one fabric under one set of parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coefficients {
    pub weft_stretch: SpringCoeff,
    pub warp_stretch: SpringCoeff,
    pub weft_bend: SpringCoeff,
    pub warp_bend: SpringCoeff,
    pub weft_shear: SpringCoeff,
    pub warp_shear: SpringCoeff,
    /// Base interlace α0/β0 (per-point class multipliers scale both).
    pub interlace: SpringCoeff,
    /// Mass of one particle of a pair, kg.
    pub particle_mass_kg: f32,
    /// Stretch, bend and shear are constraints at their real stiffness
    /// ([`Method::Faithful`]); their `k` is then uncapped.
    pub faithful: bool,
    /// Hinge stiffness of a weave point along the weft / warp, N/m, for the
    /// faithful solver's bending (see [`hinge_k`]).
    pub hinge_k: [f32; 2],
    /// Shear stiffness of one cell per unit shear, N·m, for the faithful
    /// solver (`G·A`, G the mean of both directions' rigidity).
    pub cell_k: f32,
}

/// The stiffness of a bending hinge `C = |p_i − (p_{i−1} + p_{i+1})/2|`
/// over segments of length `l` of a strip of width `w` with bending rigidity
/// `b` per width: for a small turn θ, `C ≈ l·θ/2`, and matching the beam's
/// `½·(b·w/l)·θ²` gives `k = 4·b·w/l³`. Refining halves `l` and the energy
/// per length stays the beam's, so the bending converges with spacing.
pub fn hinge_k(b: f32, w: f32, l: f32) -> f32 {
    4.0 * b * w / (l * l * l)
}

impl Coefficients {
    pub fn new(spec: &FabricSpec, params: &SimParams) -> Coefficients {
        let tau = params.substep_s();
        let m = 0.5 * spec.point_mass_kg();
        let mu = 0.5 * m; // reduced mass of two particles of mass m
        let faithful = params.method == Method::Faithful;
        // The faithful solver's constraints take the real stiffness.
        let cap = |c: f32| {
            if faithful {
                f32::INFINITY
            } else {
                c * m / (tau * tau)
            }
        };
        let (ls, lt) = (spec.warp_spacing_m, spec.weft_spacing_m);
        let mat = &spec.material;
        // Stretch: a strip of width lt (one weft yarn's share) and length ls.
        let weft_stretch_k = mat.weft.tensile_stiffness_n_per_m * lt / ls;
        let warp_stretch_k = mat.warp.tensile_stiffness_n_per_m * ls / lt;
        // Bend: k_b = B·w/l³, the stiffness scale of a beam element of length
        // l and width w. A heuristic, not a derivation (a distance spring over
        // two links cannot match a beam's energy at every curvature); at panel
        // scale every preset's bending is capped anyway, so it only orders them.
        let weft_bend_k = mat.weft.bend_rigidity_n_m * lt / ls.powi(3);
        let warp_bend_k = mat.warp.bend_rigidity_n_m * ls / lt.powi(3);
        // Shear: two diagonals of an ls×lt cell store ½·G·A·γ² at shear angle
        // γ when k = G·L²/(2·ls·lt); each of the pair's lattices carries half.
        let diag2 = ls * ls + lt * lt;
        let weft_shear_k = mat.weft.shear_rigidity_n_per_m * diag2 / (4.0 * ls * lt);
        let warp_shear_k = mat.warp.shear_rigidity_n_per_m * diag2 / (4.0 * ls * lt);
        let shear_cr = mat.shear_compression_ratio;
        Coefficients {
            weft_stretch: SpringCoeff::new(
                weft_stretch_k,
                cap(params.cap_stretch),
                mat.weft.stretch_damping_ratio,
                mu,
                1.0,
            ),
            warp_stretch: SpringCoeff::new(
                warp_stretch_k,
                cap(params.cap_stretch),
                mat.warp.stretch_damping_ratio,
                mu,
                1.0,
            ),
            weft_bend: SpringCoeff::new(
                weft_bend_k,
                cap(params.cap_bend),
                mat.weft.bend_damping_ratio,
                mu,
                1.0,
            ),
            warp_bend: SpringCoeff::new(
                warp_bend_k,
                cap(params.cap_bend),
                mat.warp.bend_damping_ratio,
                mu,
                1.0,
            ),
            weft_shear: SpringCoeff::new(
                weft_shear_k,
                cap(params.cap_shear),
                mat.weft.shear_damping_ratio,
                mu,
                shear_cr,
            ),
            warp_shear: SpringCoeff::new(
                warp_shear_k,
                cap(params.cap_shear),
                mat.warp.shear_damping_ratio,
                mu,
                shear_cr,
            ),
            interlace: SpringCoeff::new(
                mat.interlace.stiffness_n_per_m,
                cap(params.cap_interlace),
                mat.interlace.damping_ratio,
                mu,
                1.0,
            ),
            particle_mass_kg: m,
            faithful,
            hinge_k: [
                hinge_k(mat.weft.bend_rigidity_n_m, lt, ls),
                hinge_k(mat.warp.bend_rigidity_n_m, ls, lt),
            ],
            cell_k: 0.5
                * (mat.weft.shear_rigidity_n_per_m + mat.warp.shear_rigidity_n_per_m)
                * ls
                * lt,
        }
    }

    /// The single model's shear springs stand for both lattices' diagonals.
    pub fn single_shear(&self) -> SpringCoeff {
        let (a, b) = (self.weft_shear, self.warp_shear);
        SpringCoeff {
            k: a.k + b.k,
            c: a.c + b.c,
            real_k: a.real_k + b.real_k,
            compression_ratio: a.compression_ratio,
        }
    }

    pub fn report(&self) -> Vec<StiffnessLine> {
        [
            ("weft stretch", self.weft_stretch),
            ("warp stretch", self.warp_stretch),
            ("weft bend", self.weft_bend),
            ("warp bend", self.warp_bend),
            ("weft shear", self.weft_shear),
            ("warp shear", self.warp_shear),
            ("interlace", self.interlace),
        ]
        .into_iter()
        .map(|(group, c)| StiffnessLine {
            group,
            real_n_per_m: c.real_k,
            effective_n_per_m: c.k,
        })
        .collect()
    }
}
