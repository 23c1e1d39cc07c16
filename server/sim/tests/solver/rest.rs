//! Hanging, energy, crimp, and pair against single at panel scale.

use glam::Vec3;
use twill_sim::*;

use super::*;

#[test]
fn every_preset_hangs_from_two_corners_comes_to_rest_and_stays_finite() {
    for name in PRESET_NAMES {
        let mut s = solver(
            spec(name, 64, 64, Placement::hanging(Vec3::new(0.0, 1.0, 0.0))),
            Model::Pair,
        );
        s.pin(Pin::at(0, 0)).unwrap();
        s.pin(Pin::at(63, 0)).unwrap();
        let reports = run(&mut s, &Scene::default(), 600); // 10 simulated seconds
        assert!(
            reports.iter().all(|r| !r.restored),
            "{name}: a tick went non-finite"
        );
        assert!(s.particles().is_finite());
        assert!(
            s.connectivity().broken().is_empty(),
            "{name}: hanging tore {} links",
            s.connectivity().broken().len()
        );
        // At rest: RMS speed below 2 mm/s.
        let mass = 64.0 * 64.0 * s.spec().point_mass_kg() as f64;
        let rms = (2.0 * reports.last().unwrap().kinetic_energy_j / mass).sqrt();
        assert!(rms < 2e-3, "{name}: still moving at {rms} m/s RMS");
        // It hangs: the bottom is below the pins, and the fabric is not stretched past its limit by much.
        let p = s.particles();
        assert!(
            p.point(32, 63).y < 1.0 - 0.2,
            "{name}: bottom at {}",
            p.point(32, 63)
        );
        // Hung by two corners, the links at the corners carry the whole
        // weight and the strain limiter (4 Gauss–Seidel sweeps a substep)
        // lags there: measured 0.084–0.113 over the presets, against its
        // 0.03 target. 0.12 bounds what it does, not what it aims at.
        assert!(
            reports.last().unwrap().max_strain.iter().all(|&e| e < 0.12),
            "{name}: strain {:?}",
            reports.last().unwrap().max_strain
        );
    }
}

/// The strain limit's own bound, where it can be held: hung from its
/// whole top edge, every link carries a share of the weight, and the
/// limiter's sweeps with the tethers to the pins (which hold it alone:
/// with no sweeps the figures are the same) keep every stretch link
/// within 1.05× the limit: measured 0.0286–0.0309 over the presets after
/// 5 s (1.03× at worst). With both skipped, the capped springs alone
/// stretch to 0.50–0.86.
#[test]
fn hung_from_an_edge_no_link_rests_past_the_strain_limit() {
    let limit = SimParams::default().strain_limit;
    let mut worst = 0.0f32;
    for name in PRESET_NAMES {
        let mut s = solver(
            spec(name, 32, 48, Placement::hanging(Vec3::new(0.0, 1.0, 0.0))),
            Model::Pair,
        );
        s.pin_edge(Edge::First).unwrap();
        let reports = run(&mut s, &Scene::default(), 300);
        let strain = reports.last().unwrap().max_strain;
        eprintln!("{name}: edge-hung max strain {strain:?}");
        worst = worst.max(strain[0].max(strain[1]));
    }
    assert!(
        worst <= limit * 1.05,
        "worst strain {worst} against the limit {limit}"
    );
}

#[test]
fn with_damping_and_no_external_force_energy_never_grows() {
    for model in [Model::Pair, Model::Single] {
        let params = SimParams {
            gravity: Vec3::ZERO,
            air_density_kg_m3: 0.0,
            ..SimParams::default()
        };
        let mut s = CpuSolver::new(
            spec("cotton-plain", 24, 24, Placement::default()),
            model,
            params,
        )
        .unwrap();
        // Start from a rippled state: out-of-plane waves that bend and shear,
        // small enough to stay under the strain limit (a projection moves
        // positions without their history, which is not an energy-conserving
        // force and is not what this test is about).
        let mut state = s.save();
        let m = 24;
        let species = model.species();
        for t in 0..24 {
            for sp in 0..species {
                for sidx in 0..m {
                    let z = ((t * species + sp) * 3 + 2) * m + sidx;
                    let wave = 0.0004 * ((sidx as f32 * 0.7).sin() + (t as f32 * 0.45).cos());
                    state.positions[z] += wave;
                    state.previous[z] += wave;
                }
            }
        }
        s.load(&state).unwrap();
        let mut last = s.energy().total();
        assert!(last > 0.0);
        for tick in 0..300 {
            s.tick(&Scene::default());
            let e = s.energy().total();
            // Relative tolerance for f32 rounding of a nearly settled state.
            assert!(
                e <= last * (1.0 + 1e-6) + 1e-15,
                "{model:?} tick {tick}: energy grew from {last:e} to {e:e}"
            );
            last = e;
        }
    }
}

/// The fabric normal at a weave point from its neighbours' midpoints.
fn normal(p: &Particles, s: usize, t: usize) -> Vec3 {
    let (s0, s1) = (s.saturating_sub(1), (s + 1).min(p.m - 1));
    let (t0, t1) = (t.saturating_sub(1), (t + 1).min(p.n - 1));
    (p.point(s1, t) - p.point(s0, t))
        .cross(p.point(s, t1) - p.point(s, t0))
        .normalize()
}

/// Fraction of weave points where the weft lies on the side the draft says.
fn crimp_agreement(s: &CpuSolver) -> f32 {
    let p = s.particles();
    let draft = &s.spec().draft;
    let mut agree = 0;
    for t in 0..p.n {
        for si in 0..p.m {
            let i = t * p.m + si;
            let weft_above = (p.weft[i] - p.warp[i]).dot(normal(&p, si, t)) > 0.0;
            if weft_above != draft.get(si as i64, t as i64) {
                agree += 1;
            }
        }
    }
    agree as f32 / (p.m * p.n) as f32
}

#[test]
fn crimp_survives_draping_over_a_sphere() {
    for name in ["cotton-plain", "denim-twill"] {
        // 48² at 4 mm (19 cm) dropped flat onto a 6 cm sphere.
        let mut s = solver(
            spec(
                name,
                48,
                48,
                Placement::flat(Vec3::new(-0.096, 0.08, 0.096)),
            ),
            Model::Pair,
        );
        assert_eq!(crimp_agreement(&s), 1.0, "the layout follows the draft");
        let scene = Scene {
            colliders: vec![Collider::new(Shape::Sphere {
                center: Vec3::ZERO,
                radius: 0.06,
            })],
            ..Scene::default()
        };
        run(&mut s, &scene, 180);
        let p = s.particles();
        assert!(
            p.point(0, 0).y < 0.0,
            "{name}: the corners fell past the sphere's equator: {}",
            p.point(0, 0)
        );
        // The collision pass puts each pair's midpoint a yarn diameter off
        // the surface (its lower particle half a diameter), last in every
        // substep: no midpoint is closer, and the middle, at rest under
        // friction, sits exactly there (to f32 rounding at 6 cm).
        let clearance = scene.colliders[0].thickness_m + s.spec().yarn_diameter_m;
        let closest = (0..48)
            .flat_map(|t| (0..48).map(move |s| (s, t)))
            .map(|(s, t)| p.point(s, t).length() - 0.06)
            .fold(f32::MAX, f32::min);
        assert!(
            closest >= clearance - 1e-6,
            "{name}: a midpoint is {closest} m off the sphere, inside the {clearance} m clearance"
        );
        let centre = p.point(24, 24);
        assert!(
            (centre.length() - 0.06 - clearance).abs() < 1e-5,
            "{name}: the middle rests {} m off the sphere, not at the {clearance} m clearance",
            centre.length() - 0.06
        );
        let agreement = crimp_agreement(&s);
        assert!(
            agreement > 0.99,
            "{name}: weft on the draft's side at only {:.1}% of points",
            100.0 * agreement
        );
    }
}

#[test]
fn a_weave_edit_moves_the_crimp_live() {
    let mut s = solver(
        spec("cotton-plain", 24, 24, Placement::default()),
        Model::Pair,
    );
    s.set_draft(Draft::plain().inverted()).unwrap();
    assert!(
        crimp_agreement(&s) < 0.01,
        "before any step every pair is on the old side"
    );
    let params = SimParams {
        gravity: Vec3::ZERO,
        ..SimParams::default()
    };
    s.set_params(params).unwrap();
    run(&mut s, &Scene::default(), 120);
    assert!(
        crimp_agreement(&s) > 0.99,
        "after 2 s the weft moved to the new side at {:.1}% of points",
        100.0 * crimp_agreement(&s)
    );
}

#[test]
fn pair_and_single_models_drape_alike_at_panel_scale() {
    // The seed's claim, after 4 s of settling from two and from three pins,
    // each model's weave point weighing the same (the single particle twice
    // a pair's). Bounds, as fractions of the fabric's size, on the mean
    // distance between pair midpoints and single particles and the largest
    // (at the free fold between the pins). Measured: two pins 0.19% / 0.61%,
    // three 0.51% / 5.73%; with the single particle at a pair particle's
    // mass (the old bug) two pins read 0.41% / 1.48%, over these bounds.
    for (pins, mean_bound, max_bound) in [
        (vec![(0, 0), (47, 0)], 0.003, 0.01),
        (vec![(0, 0), (47, 0), (24, 0)], 0.008, 0.07),
    ] {
        let (mean, max) = pair_single_gap(SimParams::default(), &pins);
        assert!(
            mean < mean_bound,
            "pins {pins:?}: mean difference {:.2}% of the size",
            100.0 * mean
        );
        assert!(
            max < max_bound,
            "pins {pins:?}: largest difference {:.2}% of the size",
            100.0 * max
        );
    }
}
