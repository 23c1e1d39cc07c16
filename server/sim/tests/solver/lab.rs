//! The fabric lab's machinery, checked where the answer is known without
//! it: a strip the solver holds by its springs alone must read the
//! stiffness of those springs; a weightless strip never bends over the edge;
//! a heavier overhang bends further; the JSON fields are there.

use twill_sim::lab::{self, Case, Direction, LabTest};

use super::*;

fn cpu(spec: FabricSpec, model: Model, params: SimParams) -> SpecResult<Box<dyn Solver>> {
    Ok(Box::new(CpuSolver::new(spec, model, params)?))
}

/// The CPU solver with the strain limiter out of reach: the springs carry
/// everything.
fn springs_only(
    spec: FabricSpec,
    model: Model,
    mut params: SimParams,
) -> SpecResult<Box<dyn Solver>> {
    params.strain_limit = 10.0;
    cpu(spec, model, params)
}

/// The CPU solver without gravity.
fn weightless(
    spec: FabricSpec,
    model: Model,
    mut params: SimParams,
) -> SpecResult<Box<dyn Solver>> {
    params.gravity = Vec3::ZERO;
    cpu(spec, model, params)
}

fn case(preset: &Preset, direction: Direction, model: Model) -> Case<'_> {
    Case {
        preset,
        direction,
        spacing_m: 10e-3,
        model,
        method: twill_sim::Method::Capped,
    }
}

/// The slope of the force–strain curve between two strains, N/m.
fn slope(curve: &[[f32; 2]], from: f32, to: f32) -> f32 {
    let at = |e: f32| {
        let i = curve
            .iter()
            .position(|c| c[0] >= e)
            .expect("strain reached");
        curve[i]
    };
    let (a, b) = (at(from), at(to));
    (b[1] - a[1]) / (b[0] - a[0])
}

/// With the strain limiter off the springs carry all the tension, so the
/// measured curve's slope is the springs' own. Per width and unit strain, a
/// uniformly stretched strip of `w` yarns carries: the stretch constant
/// `k` (one link per yarn, extended `ε·l`); the bend constant four times
/// (two links per yarn cross, each extended `2ε·l`); and each shear
/// diagonal's half (extended `ε·l/2`, pulling at 45°; two per cell, `w − 1`
/// cells). Derived here from the constants the solver reports, not from the
/// lab's own section sum.
#[test]
fn tensile_reads_the_stiffness_of_a_strip_held_by_its_springs() {
    let cotton = preset("cotton-plain").unwrap();
    for (model, direction) in [
        (Model::Pair, Direction::Weft),
        (Model::Single, Direction::Warp),
    ] {
        let c = case(&cotton, direction, model);
        let r = lab::tensile(&c, &springs_only).unwrap();
        assert!(r.note.contains("not reached"), "{}", r.note);
        let spec = FabricSpec::panel(&cotton, 8, 8, c.spacing_m);
        let report = spec.stiffness_report(&lab_params());
        let k = |name: &str| {
            report
                .iter()
                .find(|l| l.group == name)
                .unwrap_or_else(|| panic!("{name} in {report:?}"))
                .effective_n_per_m
        };
        let d = direction.name();
        let w = 6.0; // 5 cm at 10 mm: 6 yarns
        let expect = k(&format!("{d} stretch"))
            + 4.0 * k(&format!("{d} bend"))
            + (k("weft shear") + k("warp shear")) * (w - 1.0) / w;
        let got = slope(&r.curve, 0.01, 0.03);
        assert!(
            (got / expect - 1.0).abs() < 0.06,
            "{model:?} {direction:?}: measured {got} N/m per unit strain, springs {expect}"
        );
    }
}

fn lab_params() -> SimParams {
    SimParams {
        damping: 0.02,
        gravity: Vec3::ZERO,
        ..SimParams::default()
    }
}

#[test]
fn a_weightless_strip_never_bends_over_the_edge() {
    let canvas = preset("canvas-basket").unwrap();
    let r = lab::cantilever(&case(&canvas, Direction::Weft, Model::Pair), &weightless).unwrap();
    assert_eq!(r.measured, None);
    assert!(r.note.contains("reached only"), "{}", r.note);
    // Every overhang up to 15 cm, the strip straight and level.
    assert!(r.curve.len() >= 4, "{:?}", r.curve);
    assert!(r.curve.iter().all(|c| c[1].abs() < 1.0), "{:?}", r.curve);
    assert!((r.curve.last().unwrap()[0] - 0.15).abs() < 1e-6);
}

#[test]
fn the_tip_falls_further_as_the_overhang_grows() {
    let denim = preset("denim-twill").unwrap();
    let c = case(&denim, Direction::Warp, Model::Pair);
    let angles: Vec<f32> = [0.02, 0.04, 0.08]
        .iter()
        .map(|&o| lab::cantilever_tip_angle(&c, &cpu, o).unwrap())
        .collect();
    assert!(
        angles.windows(2).all(|w| w[1] > w[0]) && angles[0] > 1.0 && angles[2] < 90.5,
        "tip chord angles at 2, 4, 8 cm: {angles:?}"
    );
}

#[test]
fn a_result_has_the_fields_and_the_preset_target() {
    let denim = preset("denim-twill").unwrap();
    let r = lab::cantilever(&case(&denim, Direction::Warp, Model::Pair), &cpu).unwrap();
    let json = serde_json::to_value(&r).unwrap();
    for field in [
        "test",
        "preset",
        "direction",
        "spacing_mm",
        "measured",
        "target",
        "unit",
        "model",
        "backend",
    ] {
        assert!(json.get(field).is_some(), "{field} missing from {json}");
    }
    assert_eq!(json["test"], "cantilever");
    assert_eq!(json["direction"], "warp");
    assert_eq!(json["backend"], "cpu");
    assert_eq!(json["spacing_mm"], 10.0);
    // The target is the preset's own c = (B/W)^(1/3), in cm.
    let c = (denim.material.warp.bend_rigidity_n_m / (0.400 * 9.80665)).cbrt();
    assert!((r.target.unwrap() - 100.0 * c).abs() < 1e-4);
    // The settled shape: flat on the platform, falling past the edge.
    let (first, last) = (r.shape[0], *r.shape.last().unwrap());
    assert!(first[0] < 0.0 && first[1] > 0.0, "{first:?}");
    assert!(last[1] < first[1], "{last:?} below {first:?}");
    for t in LabTest::ALL {
        assert_eq!(LabTest::parse(t.name()), Some(t));
    }
}

/// Where tearing is the material's own threshold and the springs carry the
/// load (strain limiter off), the onset comes at the same force whatever
/// the draw rate; a fabric that never tears reads no onset.
#[test]
fn tear_onset_by_a_strain_threshold_is_the_same_at_every_rate() {
    let mut cotton = preset("cotton-plain").unwrap();
    cotton.material.weft.tear_strain = 0.05;
    let r = lab::tear(&case(&cotton, Direction::Weft, Model::Pair), &springs_only).unwrap();
    assert_eq!(r.curve.len(), 3, "{}", r.note);
    let mean = r.measured.unwrap();
    for c in &r.curve {
        assert!((c[1] / mean - 1.0).abs() < 0.1, "{:?}: {}", r.curve, r.note);
    }
    cotton.material.weft.tear_strain = f32::INFINITY;
    cotton.material.warp.tear_strain = f32::INFINITY;
    let r = lab::tear(&case(&cotton, Direction::Weft, Model::Pair), &springs_only).unwrap();
    assert_eq!(r.measured, None);
    assert!(
        r.note
            .contains("no break by 60 % strain at 3 of the 3 rates"),
        "{}",
        r.note
    );
}

/// The drape coefficient's ends: a weightless disc keeps its whole shadow
/// (DC 1: the areas and their normalisation agree), and under gravity the
/// ring outside the clamp covers less of it.
#[test]
fn a_weightless_disc_drapes_with_a_coefficient_of_one() {
    let silk = preset("silk-satin").unwrap();
    let c = case(&silk, Direction::Weft, Model::Pair);
    let flat = lab::drape(&c, &weightless).unwrap();
    assert_eq!(flat.test, "drape");
    assert_eq!(flat.direction, "none");
    let dc = flat.measured.unwrap();
    assert!((dc - 1.0).abs() < 0.02, "weightless DC {dc}");
    assert_eq!(flat.note, "0 nodes");
    let hung = lab::drape(&c, &cpu).unwrap().measured.unwrap();
    assert!(hung > 0.0 && hung < 0.9, "DC under gravity {hung}");
}

/// Bias extension: with yarns held near inextensible (the strain limiter at
/// its 3 %), the sample's centre trellises as pure-shear kinematics say;
/// the angle between its yarns is the figure the rigidity is fitted
/// against. (The rigidity itself is not checked here: with the capped
/// solver's soft yarns the work also stretches and kinks them; in a
/// springs-only run with G uncapped it read 1.45× the material's G while
/// the centre reached 23° of 30°.)
#[test]
fn bias_extension_shears_the_centre_as_pure_shear_kinematics() {
    let denim = preset("denim-twill").unwrap();
    let r = lab::bias(&case(&denim, Direction::Weft, Model::Pair), &cpu).unwrap();
    let angles: Vec<f32> = r
        .note
        .split("central shear ")
        .nth(1)
        .unwrap()
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .filter_map(|w| w.parse().ok())
        .collect();
    let (measured, kinematic) = (angles[0], angles[1]);
    assert!(kinematic > 15.0, "{}", r.note);
    assert!(
        (measured / kinematic - 1.0).abs() < 0.15,
        "centre {measured}° against {kinematic}° of pure shear"
    );
    assert!(r.measured.unwrap() > 0.0, "{r:?}");
    assert_eq!(r.unit, "N/m");
    let g = 0.5
        * (denim.material.weft.shear_rigidity_n_per_m + denim.material.warp.shear_rigidity_n_per_m);
    assert_eq!(r.target, Some(g));
}
