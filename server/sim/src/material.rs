//! Material parameters per yarn direction, and the named presets.
//!
//! Values are real fabric properties in SI units, taken from the ranges that
//! Kawabata (KES-F) measurements report for each fabric class; the conversions
//! used are `1 gf·cm²/cm = 9.807e-5 N·m` (bending rigidity B) and
//! `1 gf/(cm·deg) = 56.2 N/m per radian` (shear rigidity G). The solver keeps
//! the weight per area true and the tear strains in their real proportions
//! (see [`DirectionalMaterial::tear_strain`]); stretch, shear, bend and
//! interlace stiffness are capped by what the explicit substep can hold
//! (docs/model.md, "Integration and stiffness"; [`crate::SimParams`]), and
//! [`crate::FabricSpec::stiffness_report`] says by how much for a given spec.

use serde::{Deserialize, Serialize};

use crate::draft::{Draft, TwillDirection};
use crate::error::{SpecError, SpecResult};
use crate::interlace::InterlaceMultipliers;

/// The properties of one yarn direction (the weft or the warp).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DirectionalMaterial {
    /// Tensile stiffness per unit width, N/m (force per metre of fabric width
    /// per unit strain; KES EMT region, roughly 5e3..5e4 for apparel fabrics).
    pub tensile_stiffness_n_per_m: f32,
    /// In-plane shear rigidity G, N/m per radian of shear angle.
    pub shear_rigidity_n_per_m: f32,
    /// Out-of-plane bending rigidity B, N·m (per unit width: N·m²/m).
    pub bend_rigidity_n_m: f32,
    /// Damping of stretch springs, as a fraction of critical damping.
    pub stretch_damping_ratio: f32,
    /// Damping of shear springs, fraction of critical.
    pub shear_damping_ratio: f32,
    /// Damping of bend springs, fraction of critical.
    pub bend_damping_ratio: f32,
    /// Simulated strain (length / rest − 1) at which a stretch link of this
    /// direction breaks. Not the fabric's real breaking elongation: the
    /// solver's strain under load is larger than the real one (springs are
    /// softened, and the strain limiter lags under strong loads: a cotton
    /// panel hung by two corners in a 3 m/s gusting wind peaks near 0.3), so
    /// the presets break where a link is unmistakably being pulled apart, and
    /// keep the real ratios between directions and fabrics.
    pub tear_strain: f32,
}

/// The interlace spring between a pair's weft and warp particles: base
/// coefficients `α0`, `β0` scaled per class by the multipliers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct InterlaceMaterial {
    /// Base stiffness α0 of the yarn-on-yarn contact, N/m. Real contact is far
    /// stiffer than any explicit step holds, so this is nearly always capped.
    pub stiffness_n_per_m: f32,
    /// Base damping β0 as a fraction of critical.
    pub damping_ratio: f32,
    /// Stiffness against sliding (the pair's offset along the fabric) as a
    /// fraction of the stiffness against separation (across it), 0..1: 0
    /// lets the yarns slide freely over each other, 1 holds them as firmly
    /// along as across. Below 1 gives the seed's "slight sliding between the
    /// pair"; the lower, the more they slide.
    pub slide_ratio: f32,
    /// Class multipliers, loosest class first.
    pub multipliers: InterlaceMultipliers,
}

/// A complete fabric material.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    pub weft: DirectionalMaterial,
    pub warp: DirectionalMaterial,
    pub interlace: InterlaceMaterial,
    /// Weight per area, kg/m² (grams per square metre / 1000). Kept true.
    pub mass_per_area_kg_m2: f32,
    /// Coulomb friction coefficient against colliders (combined with the
    /// collider's by geometric mean).
    pub friction: f32,
    /// Shear springs in compression are this fraction as stiff as in tension,
    /// so the fabric buckles into folds instead of resisting them (the seed's
    /// buckling variant). 1 disables the variant.
    pub shear_compression_ratio: f32,
}

const GF_CM2_PER_CM: f32 = 9.807e-5; // N·m
const GF_PER_CM_DEG: f32 = 56.2; // N/m per radian

impl Material {
    pub fn validate(&self) -> SpecResult<()> {
        for (dir, m) in [("weft", &self.weft), ("warp", &self.warp)] {
            let fields = [
                (
                    "tensile_stiffness_n_per_m",
                    m.tensile_stiffness_n_per_m,
                    1e-3,
                    1e9,
                ),
                // No woven fabric is without shear or bending rigidity; the
                // floors are far below the softest (a chiffon's ~1e-7 N·m).
                (
                    "shear_rigidity_n_per_m",
                    m.shear_rigidity_n_per_m,
                    1e-3,
                    1e9,
                ),
                ("bend_rigidity_n_m", m.bend_rigidity_n_m, 1e-9, 1.0),
                ("stretch_damping_ratio", m.stretch_damping_ratio, 0.0, 2.0),
                ("shear_damping_ratio", m.shear_damping_ratio, 0.0, 2.0),
                ("bend_damping_ratio", m.bend_damping_ratio, 0.0, 2.0),
                ("tear_strain", m.tear_strain, 1e-3, f32::INFINITY),
            ];
            for (name, value, lo, hi) in fields {
                check_range(&format!("material.{dir}.{name}"), value, lo, hi)?;
            }
        }
        check_range(
            "material.mass_per_area_kg_m2",
            self.mass_per_area_kg_m2,
            1e-3,
            10.0,
        )?;
        for (dir, m) in [("weft", &self.weft), ("warp", &self.warp)] {
            let c = self.bending_length_m(m);
            if c > MAX_BENDING_LENGTH_M {
                return Err(SpecError::field(
                    format!("material.{dir}.bend_rigidity_n_m"),
                    format!(
                        "{} N·m at {} kg/m² is a bending length of {c:.2} m, over \
                         {MAX_BENDING_LENGTH_M} m: a sheet, not a fabric",
                        m.bend_rigidity_n_m, self.mass_per_area_kg_m2
                    ),
                ));
            }
        }
        check_range(
            "material.interlace.stiffness_n_per_m",
            self.interlace.stiffness_n_per_m,
            0.0,
            1e9,
        )?;
        check_range(
            "material.interlace.damping_ratio",
            self.interlace.damping_ratio,
            0.0,
            2.0,
        )?;
        check_range(
            "material.interlace.slide_ratio",
            self.interlace.slide_ratio,
            0.0,
            1.0,
        )?;
        for (i, &m) in self.interlace.multipliers.0.iter().enumerate() {
            check_range(
                &format!("material.interlace.multipliers[{i}]"),
                m,
                0.0,
                10.0,
            )?;
        }
        check_range("material.friction", self.friction, 0.0, 10.0)?;
        check_range(
            "material.shear_compression_ratio",
            self.shear_compression_ratio,
            0.0,
            1.0,
        )?;
        Ok(())
    }
}

impl Material {
    /// Bending length `c = (B/W)^(1/3)` of one direction, m, W being the
    /// weight per area under standard gravity (ASTM D1388): the length the
    /// cantilever test measures, and half the overhang at which a strip's
    /// tip chord reaches 41.5°.
    pub fn bending_length_m(&self, dir: &DirectionalMaterial) -> f32 {
        (dir.bend_rigidity_n_m / (self.mass_per_area_kg_m2 * STANDARD_GRAVITY)).cbrt()
    }

    /// The strain at which a strip of this direction carries `load` N per
    /// metre of width, from the tensile stiffness (KES EMT at 500 gf/cm).
    pub fn strain_at_load(&self, dir: &DirectionalMaterial, load_n_per_m: f32) -> f32 {
        load_n_per_m / dir.tensile_stiffness_n_per_m
    }
}

/// m/s², the weight per area's gravity in every standard test.
pub const STANDARD_GRAVITY: f32 = 9.806_65;

/// Longest bending length a material may have, m. The stiffest apparel and
/// technical wovens measure a few centimetres (canvas ~4 cm); a metre
/// means a typo in B or W.
pub const MAX_BENDING_LENGTH_M: f32 = 1.0;

/// `value` must be finite (or +∞ where `hi` is +∞) and within `lo..=hi`.
pub(crate) fn check_range(field: &str, value: f32, lo: f32, hi: f32) -> SpecResult<()> {
    if value.is_nan()
        || (value.is_infinite() && hi.is_finite())
        || value.is_infinite() && value < 0.0
    {
        return Err(SpecError::field(
            field,
            format!("{value} is not a finite number"),
        ));
    }
    if value < lo || value > hi {
        return Err(SpecError::field(
            field,
            format!("{value} is outside {lo}..={hi}"),
        ));
    }
    Ok(())
}

/// A named starting point: material, weave and real yarn geometry together,
/// the way a textile designer picks "a denim".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Preset {
    pub name: &'static str,
    pub material: Material,
    pub draft: Draft,
    /// Real yarn diameter, m: the crimp height `h`.
    pub yarn_diameter_m: f32,
    /// Real distance between neighbouring yarns, m (weft-wise, warp-wise).
    /// A swatch uses it as is; a garment panel groups several yarns per weave
    /// point and uses a larger spacing with the same draft.
    pub yarn_spacing_m: [f32; 2],
}

/// The names [`preset`] knows, in the order a menu would list them.
pub const PRESET_NAMES: [&str; 6] = [
    "cotton-plain",
    "denim-twill",
    "silk-satin",
    "canvas-basket",
    "wool-twill",
    "polyester-chiffon",
];

fn interlace(stiffness: f32, slide: f32) -> InterlaceMaterial {
    InterlaceMaterial {
        stiffness_n_per_m: stiffness,
        damping_ratio: 0.3,
        slide_ratio: slide,
        multipliers: InterlaceMultipliers::default(),
    }
}

fn direction(tensile: f32, shear_gf: f32, bend_gf: f32, tear: f32) -> DirectionalMaterial {
    DirectionalMaterial {
        tensile_stiffness_n_per_m: tensile,
        shear_rigidity_n_per_m: shear_gf * GF_PER_CM_DEG,
        bend_rigidity_n_m: bend_gf * GF_CM2_PER_CM,
        stretch_damping_ratio: 0.25,
        shear_damping_ratio: 0.2,
        bend_damping_ratio: 0.2,
        tear_strain: tear,
    }
}

/// Look up a preset by name (see [`PRESET_NAMES`]).
pub fn preset(name: &str) -> Option<Preset> {
    Some(match name {
        // Shirting cotton, plain weave, ~120 g/m², 30–35 ends/cm. KES: B ≈ 0.08
        // (weft) / 0.10 (warp) gf·cm²/cm, G ≈ 0.8 gf/(cm·deg), EMT ≈ 4% at
        // 500 gf/cm → ~1.2e4 N/m. Strip tests break cotton shirting at
        // 12–20% elongation, the weft (more crimp) later than the warp; the
        // simulated tear strains are three times the real ones (see
        // `DirectionalMaterial::tear_strain`), as in every preset.
        "cotton-plain" => Preset {
            name: "cotton-plain",
            material: Material {
                weft: direction(1.1e4, 0.8, 0.08, 0.54),
                warp: direction(1.3e4, 0.8, 0.10, 0.45),
                interlace: interlace(200.0, 0.35),
                mass_per_area_kg_m2: 0.120,
                friction: 0.5,
                shear_compression_ratio: 0.2,
            },
            draft: Draft::plain(),
            yarn_diameter_m: 0.25e-3,
            yarn_spacing_m: [0.30e-3, 0.30e-3],
        },
        // 12 oz denim, 3/1 right-hand twill, ~400 g/m², indigo warp and
        // undyed weft. Stiff: B ≈ 0.6 / 1.0 gf·cm²/cm, G ≈ 2.5 gf/(cm·deg),
        // ~3e4 N/m; breaks at 16–25%.
        "denim-twill" => {
            let mut draft = Draft::twill(3, 1, TwillDirection::Right).ok()?;
            draft.warp_colours = vec![crate::Rgb([30, 48, 96])];
            draft.weft_colours = vec![crate::Rgb([226, 220, 204])];
            Preset {
                name: "denim-twill",
                material: Material {
                    weft: direction(2.6e4, 2.5, 0.6, 0.66),
                    warp: direction(3.2e4, 2.5, 1.0, 0.54),
                    interlace: interlace(400.0, 0.25),
                    mass_per_area_kg_m2: 0.400,
                    friction: 0.6,
                    shear_compression_ratio: 0.25,
                },
                draft,
                yarn_diameter_m: 0.45e-3,
                yarn_spacing_m: [0.55e-3, 0.50e-3],
            }
        }
        // Silk charmeuse-like 8-shaft satin (move 3), ~80 g/m² (19 momme), very
        // soft and slippery: B ≈ 0.02 / 0.03 gf·cm²/cm, G ≈ 0.3 gf/(cm·deg),
        // ~6e3 N/m; long floats interlace loosely (the class multipliers do
        // that) and slide more: the lowest slide ratio of the presets.
        "silk-satin" => {
            let mut draft = Draft::satin(8, 3).ok()?.inverted(); // warp-faced: the lustrous face
            draft.warp_colours = vec![crate::Rgb([196, 30, 58])];
            draft.weft_colours = vec![crate::Rgb([150, 20, 40])];
            Preset {
                name: "silk-satin",
                material: Material {
                    weft: direction(5.0e3, 0.3, 0.02, 0.66),
                    warp: direction(6.5e3, 0.3, 0.03, 0.60),
                    interlace: interlace(120.0, 0.15),
                    mass_per_area_kg_m2: 0.080,
                    friction: 0.25,
                    shear_compression_ratio: 0.15,
                },
                draft,
                yarn_diameter_m: 0.12e-3,
                yarn_spacing_m: [0.10e-3, 0.10e-3],
            }
        }
        // 10 oz cotton duck / canvas in 2/2 basket, ~340 g/m², stiff and
        // firm: B ≈ 1.5 / 2.0 gf·cm²/cm, G ≈ 3.5 gf/(cm·deg), ~5e4 N/m.
        "canvas-basket" => {
            let mut draft = Draft::basket(2).ok()?;
            draft.warp_colours = vec![crate::Rgb([200, 184, 150])];
            draft.weft_colours = vec![crate::Rgb([214, 200, 168])];
            Preset {
                name: "canvas-basket",
                material: Material {
                    weft: direction(4.5e4, 3.5, 1.5, 0.60),
                    warp: direction(5.5e4, 3.5, 2.0, 0.54),
                    interlace: interlace(500.0, 0.25),
                    mass_per_area_kg_m2: 0.340,
                    friction: 0.6,
                    shear_compression_ratio: 0.3,
                },
                draft,
                yarn_diameter_m: 0.50e-3,
                yarn_spacing_m: [0.60e-3, 0.60e-3],
            }
        }
        "wool-twill" => wool_twill()?,
        "polyester-chiffon" => polyester_chiffon()?,
        _ => return None,
    })
}

/// Worsted wool suiting, 2/2 twill, ~260 g/m² (men's suit cloth,
/// 240–280): B ≈ 0.10 / 0.12 gf·cm²/cm, G ≈ 0.6 gf/(cm·deg), EMT ≈
/// 5 % (weft) / 4 % (warp) at 500 gf/cm, the ranges the KES-F suiting
/// surveys report; estimated, not one fabric's measurement.
fn wool_twill() -> Option<Preset> {
    let mut draft = Draft::twill(2, 2, TwillDirection::Right).ok()?;
    draft.warp_colours = vec![crate::Rgb([62, 64, 72])];
    draft.weft_colours = vec![crate::Rgb([88, 90, 98])];
    Some(Preset {
        name: "wool-twill",
        material: Material {
            weft: direction(9.8e3, 0.6, 0.10, 0.60),
            warp: direction(1.2e4, 0.6, 0.12, 0.50),
            interlace: interlace(250.0, 0.3),
            mass_per_area_kg_m2: 0.260,
            friction: 0.4,
            shear_compression_ratio: 0.2,
        },
        draft,
        yarn_diameter_m: 0.30e-3,
        yarn_spacing_m: [0.35e-3, 0.35e-3],
    })
}

/// Polyester chiffon, plain weave of fine high-twist filament yarns,
/// ~45 g/m², sheer and limp: B ≈ 0.008 / 0.010 gf·cm²/cm, G ≈ 0.2
/// gf/(cm·deg), EMT ≈ 9 % / 8 %; estimated from the ranges reported
/// for light filament sheers, not one fabric's measurement. Open
/// sett: yarns well apart for their diameter.
fn polyester_chiffon() -> Option<Preset> {
    let mut draft = Draft::plain();
    draft.warp_colours = vec![crate::Rgb([236, 214, 222])];
    draft.weft_colours = vec![crate::Rgb([236, 214, 222])];
    Some(Preset {
        name: "polyester-chiffon",
        material: Material {
            weft: direction(5.4e3, 0.2, 0.008, 0.75),
            warp: direction(6.1e3, 0.2, 0.010, 0.66),
            interlace: interlace(80.0, 0.2),
            mass_per_area_kg_m2: 0.045,
            friction: 0.3,
            shear_compression_ratio: 0.15,
        },
        draft,
        yarn_diameter_m: 0.08e-3,
        yarn_spacing_m: [0.14e-3, 0.14e-3],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_is_valid_and_named() {
        for name in PRESET_NAMES {
            let p = preset(name).unwrap();
            assert_eq!(p.name, name);
            p.material.validate().unwrap();
        }
        assert!(preset("tweed").is_none());
    }

    #[test]
    fn nan_and_negative_parameters_are_refused_by_name() {
        let mut m = preset("cotton-plain").unwrap().material;
        m.weft.tear_strain = f32::NAN;
        let err = m.validate().unwrap_err();
        assert_eq!(err.field, "material.weft.tear_strain");
        let mut m = preset("cotton-plain").unwrap().material;
        m.mass_per_area_kg_m2 = -1.0;
        assert_eq!(
            m.validate().unwrap_err().field,
            "material.mass_per_area_kg_m2"
        );
        let mut m = preset("cotton-plain").unwrap().material;
        m.warp.tensile_stiffness_n_per_m = f32::INFINITY;
        assert_eq!(
            m.validate().unwrap_err().field,
            "material.warp.tensile_stiffness_n_per_m"
        );
        // Zero bending rigidity, and a B that makes a 1.5 m bending length.
        let mut m = preset("cotton-plain").unwrap().material;
        m.warp.bend_rigidity_n_m = 0.0;
        assert_eq!(
            m.validate().unwrap_err().field,
            "material.warp.bend_rigidity_n_m"
        );
        let mut m = preset("cotton-plain").unwrap().material;
        m.mass_per_area_kg_m2 = 0.020;
        m.weft.bend_rigidity_n_m = 1.5f32.powi(3) * 0.020 * STANDARD_GRAVITY;
        let err = m.validate().unwrap_err();
        assert_eq!(err.field, "material.weft.bend_rigidity_n_m");
        assert!(
            err.to_string().contains("bending length of 1.50 m"),
            "{err}"
        );
        let mut m = preset("cotton-plain").unwrap().material;
        m.weft.shear_rigidity_n_per_m = 0.0;
        assert_eq!(
            m.validate().unwrap_err().field,
            "material.weft.shear_rigidity_n_per_m"
        );
        // An infinite tear strain means "never tears": allowed.
        let mut m = preset("cotton-plain").unwrap().material;
        m.warp.tear_strain = f32::INFINITY;
        m.validate().unwrap();
    }
}
