//! What a fabric is: size, yarn geometry, material, weave and placement.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use crate::draft::Draft;
use crate::error::{SpecError, SpecResult};
use crate::garment::Garment;
use crate::material::{Material, Preset, check_range};
use crate::params::SimParams;

/// Most yarns in one direction of one fabric. 4096² pairs is 33 M particles,
/// past what one GPU steps at 60 Hz; the server sets lower per-session limits.
pub const MAX_YARNS: usize = 4096;
/// Fewest yarns in a direction: bend springs span two links.
pub const MIN_YARNS: usize = 3;

/// Where the fabric lies at rest: its local frame has weft yarns along +x
/// (index `s` grows along x), warp yarns along +y (index `t`), the face
/// normal +z, and the weave point `(0,0)` at the origin.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    pub translation: Vec3,
    pub rotation: Quat,
}

impl Default for Placement {
    fn default() -> Self {
        Placement {
            translation: Vec3::ZERO,
            rotation: Quat::IDENTITY,
        }
    }
}

impl Placement {
    /// A hanging curtain: the fabric's local +y (warp direction) pointing
    /// down, face toward −z, top edge (t = 0) at `top_left`.
    pub fn hanging(top_left: Vec3) -> Placement {
        Placement {
            translation: top_left,
            rotation: Quat::from_rotation_x(std::f32::consts::PI),
        }
    }

    /// Lying flat, face up (+y), at `corner`: local y maps to world −z.
    pub fn flat(corner: Vec3) -> Placement {
        Placement {
            translation: corner,
            rotation: Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2),
        }
    }

    pub fn world_from_fabric(&self, p: Vec3) -> Vec3 {
        self.translation + self.rotation * p
    }
}

/// A complete, validated description of one fabric.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FabricSpec {
    /// Number of warp yarns `m` (index `s`, along local x).
    pub warp_count: usize,
    /// Number of weft yarns `n` (index `t`, along local y).
    pub weft_count: usize,
    /// Distance between neighbouring warp yarns, i.e. along a weft yarn, m.
    pub warp_spacing_m: f32,
    /// Distance between neighbouring weft yarns, i.e. along a warp yarn, m.
    pub weft_spacing_m: f32,
    /// Yarn diameter, m: the crimp height `h` separating a pair.
    pub yarn_diameter_m: f32,
    pub material: Material,
    pub draft: Draft,
    pub placement: Placement,
    /// A panel's outline in the fabric's own plane (x along `s`, y along
    /// `t`, m; weave point `(0,0)` at the origin), closed by its last edge:
    /// weave points outside it are absent (`clip.rs`). `None`: the whole
    /// rectangle.
    #[serde(default)]
    pub outline: Option<Vec<[f32; 2]>>,
    /// A garment's panels and seams on this one lattice
    /// ([`crate::garment`]); with it, `outline` is `None`.
    #[serde(default)]
    pub garment: Option<Garment>,
}

impl FabricSpec {
    /// A fabric from a preset at its real yarn spacing (a swatch).
    pub fn from_preset(preset: &Preset, warp_count: usize, weft_count: usize) -> FabricSpec {
        FabricSpec {
            warp_count,
            weft_count,
            warp_spacing_m: preset.yarn_spacing_m[0],
            weft_spacing_m: preset.yarn_spacing_m[1],
            yarn_diameter_m: preset.yarn_diameter_m,
            material: preset.material,
            draft: preset.draft.clone(),
            placement: Placement::default(),
            outline: None,
            garment: None,
        }
    }

    /// The same preset at a panel scale: each weave point stands for a group
    /// of crossings `spacing_m` apart (the draft repeats at that scale).
    pub fn panel(
        preset: &Preset,
        warp_count: usize,
        weft_count: usize,
        spacing_m: f32,
    ) -> FabricSpec {
        FabricSpec {
            warp_spacing_m: spacing_m,
            weft_spacing_m: spacing_m,
            ..FabricSpec::from_preset(preset, warp_count, weft_count)
        }
    }

    pub fn with_placement(mut self, placement: Placement) -> FabricSpec {
        self.placement = placement;
        self
    }

    /// This fabric cut to `outline` (see [`FabricSpec::outline`]).
    pub fn with_outline(mut self, outline: Vec<[f32; 2]>) -> FabricSpec {
        self.outline = Some(outline);
        self
    }

    pub fn pair_count(&self) -> usize {
        self.warp_count * self.weft_count
    }

    /// Mass of one weave point (both particles of a pair), kg.
    pub fn point_mass_kg(&self) -> f32 {
        self.material.mass_per_area_kg_m2 * self.warp_spacing_m * self.weft_spacing_m
    }

    pub fn validate(&self) -> SpecResult<()> {
        self.validate_present().map(drop)
    }

    /// [`FabricSpec::validate`], answering which weave points exist
    /// ([`crate::clip::present_points`], computed once for both).
    pub fn validate_present(&self) -> SpecResult<Option<Vec<bool>>> {
        for (field, count) in [
            ("warp_count", self.warp_count),
            ("weft_count", self.weft_count),
        ] {
            if !(MIN_YARNS..=MAX_YARNS).contains(&count) {
                return Err(SpecError::field(
                    field,
                    format!("{count} is outside {MIN_YARNS}..={MAX_YARNS}"),
                ));
            }
        }
        check_range("warp_spacing_m", self.warp_spacing_m, 1e-5, 1.0)?;
        check_range("weft_spacing_m", self.weft_spacing_m, 1e-5, 1.0)?;
        check_range("yarn_diameter_m", self.yarn_diameter_m, 0.0, 0.01)?;
        if self.yarn_diameter_m > 2.0 * self.warp_spacing_m.min(self.weft_spacing_m) {
            return Err(SpecError::field(
                "yarn_diameter_m",
                "more than twice the yarn spacing: yarns would pass through each other",
            ));
        }
        self.material.validate()?;
        crate::garment::check_placement(&self.placement, "placement")?;
        match &self.garment {
            None => crate::clip::check_outline(self),
            Some(_) if self.outline.is_some() => Err(SpecError::field(
                "outline",
                "a garment's outlines are its panels'",
            )),
            Some(g) => g.check(self).map(Some),
        }
    }

    /// The effective spring constants against the material's real ones, for
    /// the given parameters: how much of each property the substep keeps.
    pub fn stiffness_report(&self, params: &SimParams) -> Vec<StiffnessLine> {
        let k = crate::solver::coefficients::Coefficients::new(self, params);
        k.report()
    }
}

/// One line of [`FabricSpec::stiffness_report`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StiffnessLine {
    pub group: &'static str,
    /// Spring constant the material asks for, N/m.
    pub real_n_per_m: f32,
    /// Spring constant the solver uses, N/m.
    pub effective_n_per_m: f32,
}

impl StiffnessLine {
    /// `effective / real`: 1 means the property is kept true.
    pub fn kept(&self) -> f32 {
        if self.real_n_per_m > 0.0 {
            self.effective_n_per_m / self.real_n_per_m
        } else {
            1.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::preset;

    fn cotton(m: usize, n: usize) -> FabricSpec {
        FabricSpec::panel(&preset("cotton-plain").unwrap(), m, n, 3e-3)
    }

    #[test]
    fn zero_and_absurd_sizes_are_refused_by_field() {
        assert_eq!(cotton(0, 10).validate().unwrap_err().field, "warp_count");
        assert_eq!(cotton(10, 1).validate().unwrap_err().field, "weft_count");
        assert_eq!(
            cotton(100_000, 10).validate().unwrap_err().field,
            "warp_count"
        );
        let mut s = cotton(10, 10);
        s.warp_spacing_m = 0.0;
        assert_eq!(s.validate().unwrap_err().field, "warp_spacing_m");
        s.warp_spacing_m = f32::NAN;
        assert_eq!(s.validate().unwrap_err().field, "warp_spacing_m");
        let mut s = cotton(10, 10);
        s.weft_spacing_m = 1e6;
        assert_eq!(s.validate().unwrap_err().field, "weft_spacing_m");
        let mut s = cotton(10, 10);
        s.placement.rotation = Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0);
        assert_eq!(s.validate().unwrap_err().field, "placement.rotation");
        let mut s = cotton(10, 10);
        s.material.friction = f32::NAN;
        assert_eq!(s.validate().unwrap_err().field, "material.friction");
        cotton(64, 64).validate().unwrap();
    }

    #[test]
    fn stiffness_report_says_what_is_softened() {
        let report = cotton(64, 64).stiffness_report(&SimParams::default());
        let stretch = report.iter().find(|l| l.group == "weft stretch").unwrap();
        assert!(
            stretch.kept() < 0.01,
            "real cotton stretch cannot be held at 480 Hz: {stretch:?}"
        );
        assert!(
            report
                .iter()
                .all(|l| l.effective_n_per_m <= l.real_n_per_m * 1.0001)
        );
    }
}
