//! The solver against what DESIGN.md §1 and the simulation-core issue
//! require: hanging, energy, crimp, pair vs single, tearing, cuts,
//! determinism, state round trips and bad input.

use glam::Vec3;
use twill_sim::*;

const SPACING_M: f32 = 4e-3;

fn spec(preset_name: &str, m: usize, n: usize, placement: Placement) -> FabricSpec {
    FabricSpec::panel(&preset(preset_name).unwrap(), m, n, SPACING_M).with_placement(placement)
}

fn solver(spec: FabricSpec, model: Model) -> CpuSolver {
    CpuSolver::new(spec, model, SimParams::default()).unwrap()
}

fn run(solver: &mut CpuSolver, scene: &Scene, ticks: usize) -> Vec<StepReport> {
    (0..ticks).map(|_| solver.tick(scene)).collect()
}

fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f32::max)
}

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
        assert!(
            reports.last().unwrap().max_strain.iter().all(|&e| e < 0.12),
            "{name}: strain {:?}",
            reports.last().unwrap().max_strain
        );
    }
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
        let centre = p.point(24, 24);
        assert!(
            (centre.length() - 0.06).abs() < 0.01,
            "{name}: the middle rests on the sphere: {centre}"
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
    // The seed's claim, after 4 s of settling from two and from three pins.
    // Bounds, as fractions of the fabric's size: the mean distance between
    // pair midpoints and single particles under 2% (measured 1.0% and 0.6%),
    // the largest, at the free fold between the pins, under 10% (8.7%, 5.7%).
    let size_m = 47.0 * SPACING_M;
    for pins in [vec![(0, 0), (47, 0)], vec![(0, 0), (47, 0), (24, 0)]] {
        let mut points = Vec::new();
        for model in [Model::Pair, Model::Single] {
            let mut s = solver(
                spec(
                    "cotton-plain",
                    48,
                    48,
                    Placement::hanging(Vec3::new(0.0, 1.0, 0.0)),
                ),
                model,
            );
            for &(ps, pt) in &pins {
                s.pin(Pin::at(ps, pt)).unwrap();
            }
            run(&mut s, &Scene::default(), 240);
            let p = s.particles();
            points.push(
                (0..48 * 48)
                    .map(|i| p.point(i % 48, i / 48))
                    .collect::<Vec<_>>(),
            );
        }
        let distances: Vec<f32> = points[0]
            .iter()
            .zip(&points[1])
            .map(|(a, b)| a.distance(*b))
            .collect();
        let mean = distances.iter().sum::<f32>() / distances.len() as f32;
        let max = distances.iter().copied().fold(0.0, f32::max);
        assert!(
            mean < 0.02 * size_m,
            "pins {pins:?}: mean difference {:.2}% of the size",
            100.0 * mean / size_m
        );
        assert!(
            max < 0.10 * size_m,
            "pins {pins:?}: largest difference {:.2}% of the size",
            100.0 * max / size_m
        );
    }
}

/// A flat strip in zero gravity held by two opposite edges, one edge dragged away.
fn pull_apart(along_weft: bool) -> CpuSolver {
    let (m, n) = if along_weft { (40, 8) } else { (8, 40) };
    let params = SimParams {
        gravity: Vec3::ZERO,
        ..SimParams::default()
    };
    let mut s = CpuSolver::new(
        spec("cotton-plain", m, n, Placement::default()),
        Model::Pair,
        params,
    )
    .unwrap();
    let (fixed, pulled, dir) = if along_weft {
        (Edge::Start, Edge::End, Vec3::X)
    } else {
        (Edge::First, Edge::Last, Vec3::Y)
    };
    s.pin_edge(fixed).unwrap();
    let pulled = s.pin_edge(pulled).unwrap();
    let start: Vec<(PinId, Vec3)> = s
        .pins()
        .into_iter()
        .filter(|(id, _)| pulled.contains(id))
        .map(|(id, p)| (id, p.target.unwrap()))
        .collect();
    // Drag at 0.25 m/s until the strip is twice its length.
    let length = 39.0 * SPACING_M;
    for tick in 1..=(2.0 * length / (0.25 / 60.0)) as usize {
        for &(id, p0) in &start {
            s.move_pin(id, p0 + dir * (0.25 * tick as f32 / 60.0))
                .unwrap();
        }
        s.tick(&Scene::default());
    }
    s
}

#[test]
fn pulling_a_strip_weft_wise_breaks_weft_links_only() {
    let s = pull_apart(true);
    let broken = s.connectivity().broken();
    assert!(
        !broken.is_empty(),
        "pulled to twice its length, it must tear"
    );
    assert!(
        broken.iter().all(|l| l.dir == LinkDir::Weft),
        "warp links broke: {:?}",
        broken
            .iter()
            .filter(|l| l.dir == LinkDir::Warp)
            .collect::<Vec<_>>()
    );
    let (_, pieces) = s.connectivity().components();
    assert!(pieces >= 2, "the strip came apart");
}

#[test]
fn pulling_a_strip_warp_wise_breaks_warp_links_only() {
    let s = pull_apart(false);
    let broken = s.connectivity().broken();
    assert!(!broken.is_empty());
    assert!(
        broken.iter().all(|l| l.dir == LinkDir::Warp),
        "weft links broke"
    );
    assert!(s.connectivity().components().1 >= 2);
}

/// Does the segment a–b (2D, f64) cross the link p–q? An independent check:
/// parametric intersection instead of the orientation predicates.
fn crosses(a: (f64, f64), b: (f64, f64), p: (f64, f64), q: (f64, f64)) -> Option<bool> {
    let r = (b.0 - a.0, b.1 - a.1);
    let d = (q.0 - p.0, q.1 - p.1);
    let den = r.0 * d.1 - r.1 * d.0;
    if den.abs() < 1e-12 {
        return None; // parallel: ambiguous, skip
    }
    let u = ((p.0 - a.0) * d.1 - (p.1 - a.1) * d.0) / den; // along the cut
    let v = ((p.0 - a.0) * r.1 - (p.1 - a.1) * r.0) / den; // along the link
    let eps = 1e-6;
    if (u - 0.0).abs() < eps || (u - 1.0).abs() < eps || v.abs() < eps || (v - 1.0).abs() < eps {
        return None; // touching an end: the half-open rule decides, skip
    }
    Some(u > 0.0 && u < 1.0 && v > 0.0 && v < 1.0)
}

fn check_cut(points: &[(f64, f64)]) {
    let mut s = solver(
        spec("cotton-plain", 20, 16, Placement::default()),
        Model::Pair,
    );
    let cut = Cut {
        points: points
            .iter()
            .map(|&(x, y)| Vec3::new(x as f32, y as f32, 0.0))
            .collect(),
        direction: Some(Vec3::Z),
    };
    let severed = s.cut(&cut).unwrap();
    let l = SPACING_M as f64;
    for dir in [LinkDir::Weft, LinkDir::Warp] {
        for t in 0..16 {
            for si in 0..20 {
                let link = LinkId { dir, s: si, t };
                if !Connectivity::new(20, 16).contains(link) {
                    continue;
                }
                let ((s0, t0), (s1, t1)) = link.ends();
                let (p, q) = (
                    (s0 as f64 * l, t0 as f64 * l),
                    (s1 as f64 * l, t1 as f64 * l),
                );
                let expected = points
                    .windows(2)
                    .map(|w| crosses(w[0], w[1], p, q))
                    .collect::<Vec<_>>();
                if expected.contains(&None) {
                    continue;
                }
                let expected = expected.contains(&Some(true));
                assert_eq!(
                    severed.contains(&link),
                    expected,
                    "link {link} for cut {points:?}"
                );
                assert_eq!(s.connectivity().get(link), !expected);
            }
        }
    }
}

#[test]
fn a_cut_severs_exactly_the_links_it_crosses() {
    let l = SPACING_M as f64;
    // Straight across the warp direction between columns 9 and 10: weft links only.
    check_cut(&[(9.5 * l, -l), (9.5 * l, 16.0 * l)]);
    let mut s = solver(
        spec("cotton-plain", 20, 16, Placement::default()),
        Model::Pair,
    );
    let severed = s
        .cut(&Cut::segment(
            Vec3::new(9.5 * SPACING_M, -0.01, 0.0),
            Vec3::new(9.5 * SPACING_M, 0.1, 0.0),
        ))
        .unwrap();
    assert_eq!(
        severed,
        (0..16).map(|t| LinkId::weft(9, t)).collect::<Vec<_>>(),
        "the blade defaults to the fabric normal"
    );
    // A diagonal and a polyline that stops inside the fabric.
    check_cut(&[(0.3 * l, 2.7 * l), (12.6 * l, 14.1 * l)]);
    check_cut(&[(3.3 * l, -l), (5.2 * l, 7.7 * l), (15.1 * l, 6.4 * l)]);
}

mod cut_properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        #[test]
        fn random_strokes_sever_exactly_what_they_cross(pts in proptest::collection::vec((-2.0f64..22.0, -2.0f64..18.0), 2..5)) {
            let l = SPACING_M as f64;
            check_cut(&pts.iter().map(|&(x, y)| (x * l, y * l)).collect::<Vec<_>>());
        }
    }
}

#[test]
fn a_torn_fabric_falls_apart_into_the_pieces_the_cut_implies() {
    let mut s = solver(
        spec(
            "cotton-plain",
            32,
            32,
            Placement::hanging(Vec3::new(0.0, 1.0, 0.0)),
        ),
        Model::Pair,
    );
    s.pin_edge(Edge::First).unwrap();
    run(&mut s, &Scene::default(), 30);
    // Horizontally through the middle, across the whole width (a stroke in
    // world space: the curtain hangs in the x–y plane).
    let y = s.particles().point(0, 16).y + 0.5 * SPACING_M;
    let severed = s
        .cut(&Cut {
            points: vec![Vec3::new(-0.05, y, 0.0), Vec3::new(0.2, y, 0.0)],
            direction: Some(Vec3::Z),
        })
        .unwrap();
    assert!(
        severed.iter().all(|l| l.dir == LinkDir::Warp),
        "a cut along the weft severs warp links only"
    );
    assert_eq!(severed.len(), 32);
    let (labels, pieces) = s.connectivity().components();
    assert_eq!(pieces, 2);
    run(&mut s, &Scene::default(), 60);
    let p = s.particles();
    let top = labels[0];
    for t in 0..32 {
        for si in 0..32 {
            let y = p.point(si, t).y;
            if labels[t * 32 + si] == top {
                assert!(
                    y > 1.0 - 0.2,
                    "the upper piece still hangs: ({si},{t}) at {y}"
                );
            } else {
                assert!(
                    y < 1.0 - 32.0 * SPACING_M - 1.0,
                    "the lower piece fell free: ({si},{t}) at {y}"
                );
            }
        }
    }
}

#[test]
fn bend_and_shear_links_across_a_tear_carry_no_force() {
    // Zero gravity and air: only springs act. Deform the right half and see
    // whether anything reaches the left half.
    let params = SimParams {
        gravity: Vec3::ZERO,
        air_density_kg_m3: 0.0,
        ..SimParams::default()
    };
    let left_motion = |torn: bool| {
        let mut s = CpuSolver::new(
            spec("cotton-plain", 16, 12, Placement::default()),
            Model::Pair,
            params,
        )
        .unwrap();
        if torn {
            let severed = s
                .cut(&Cut::segment(
                    Vec3::new(7.5 * SPACING_M, -0.01, 0.0),
                    Vec3::new(7.5 * SPACING_M, 0.1, 0.0),
                ))
                .unwrap();
            assert_eq!(severed.len(), 12);
        }
        let mut state = s.save();
        let before = s.particles();
        for t in 0..12 {
            for sp in 0..2 {
                for si in 8..16 {
                    let z = ((t * 2 + sp) * 3 + 2) * 16 + si;
                    state.positions[z] += 0.003 * (si as f32 - 7.0);
                    state.previous[z] += 0.003 * (si as f32 - 7.0);
                }
            }
        }
        s.load(&state).unwrap();
        run(&mut s, &Scene::default(), 30);
        let after = s.particles();
        let left = |p: &Particles| {
            (0..12)
                .flat_map(|t| (0..8).map(move |si| t * 16 + si))
                .flat_map(|i| [p.weft[i], p.warp[i]])
                .collect::<Vec<_>>()
        };
        max_distance(&left(&before), &left(&after))
    };
    let intact = left_motion(false);
    assert!(
        intact > 1e-4,
        "control: through intact links the left half moves ({intact} m)"
    );
    let torn = left_motion(true);
    assert!(torn < 1e-7, "across the tear the left half moved {torn} m");
}

fn scripted_run(model: Model, threads: usize) -> FabricState {
    scripted_run_reloading(model, threads, false)
}

/// The scripted run; with `reload`, the solver saves and reloads itself
/// after every command, so nothing it derives from its state (tether plan,
/// transposed link data, gains) survives from before the command.
fn scripted_run_reloading(model: Model, threads: usize, reload: bool) -> FabricState {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut s = solver(
            spec(
                "denim-twill",
                // Over the lattice's serial threshold (1024 points), so the
                // passes do split over threads.
                40,
                32,
                Placement::hanging(Vec3::new(0.0, 1.0, 0.0)),
            ),
            model,
        );
        let corner = s.pin(Pin::at(0, 0)).unwrap();
        s.pin(Pin::at(39, 0)).unwrap();
        let scene = Scene {
            wind: Wind {
                velocity: Vec3::new(0.5, 0.0, 2.0),
                gust_amplitude: 0.5,
                gust_frequency_hz: 1.0,
                turbulence: 0.3,
                turbulence_scale_m: 0.1,
            },
            colliders: vec![Collider::new(Shape::Capsule {
                a: Vec3::new(-0.1, 0.93, 0.03),
                b: Vec3::new(0.2, 0.93, 0.03),
                radius: 0.02,
            })],
        };
        for tick in 0..90 {
            if tick == 30 {
                s.cut(&Cut::segment(
                    Vec3::new(0.02, 0.99, -0.1),
                    Vec3::new(0.06, 0.94, 0.1),
                ))
                .unwrap();
            }
            if tick == 45 {
                s.move_pin(corner, Vec3::new(-0.05, 1.05, 0.02)).unwrap();
            }
            if tick == 60 {
                // A new pin: inverse masses and tethers change.
                s.pin(Pin::at(16, 0)).unwrap();
            }
            if reload && [30, 45, 60].contains(&tick) {
                let state = s.save();
                s.load(&state).unwrap();
            }
            s.tick(&scene);
        }
        s.save()
    })
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn state_derived_inside_the_solver_follows_every_command() {
    // A run that reloads itself after each command (so it derives
    // everything afresh) and one that keeps going must agree bit for bit:
    // no cache survives a cut, a moved pin or a new pin.
    for model in [Model::Pair, Model::Single] {
        let kept = scripted_run_reloading(model, 2, false);
        let reloaded = scripted_run_reloading(model, 2, true);
        assert_eq!(
            bits(&kept.positions),
            bits(&reloaded.positions),
            "{model:?}"
        );
        assert_eq!(kept.connectivity, reloaded.connectivity, "{model:?}");
    }
}

#[test]
fn the_same_commands_give_bit_identical_states_on_any_thread_count() {
    for model in [Model::Pair, Model::Single] {
        let a = scripted_run(model, 1);
        let b = scripted_run(model, 1);
        let c = scripted_run(model, 2);
        let d = scripted_run(model, 2);
        assert!(a.positions.iter().all(|x| x.is_finite()));
        assert_eq!(
            bits(&a.positions),
            bits(&b.positions),
            "{model:?}: single-threaded runs differ"
        );
        assert_eq!(
            bits(&c.positions),
            bits(&d.positions),
            "{model:?}: multi-threaded runs differ"
        );
        assert_eq!(
            bits(&a.positions),
            bits(&c.positions),
            "{model:?}: 1 and 2 threads differ"
        );
        // Four threads split the pair model's warp sweep into two runs.
        let e = scripted_run(model, 4);
        assert_eq!(
            bits(&a.positions),
            bits(&e.positions),
            "{model:?}: 1 and 4 threads differ"
        );
        assert_eq!(bits(&a.previous), bits(&c.previous));
        assert_eq!(a.connectivity, c.connectivity);
    }
}

#[test]
fn state_round_trips_bit_exactly_through_serde() {
    let state = scripted_run(Model::Pair, 2);
    let binary: FabricState = postcard::from_bytes(&postcard::to_stdvec(&state).unwrap()).unwrap();
    let text: FabricState = serde_json::from_str(&serde_json::to_string(&state).unwrap()).unwrap();
    for restored in [binary, text] {
        assert_eq!(bits(&restored.positions), bits(&state.positions));
        assert_eq!(restored, state);
        // Continuing from the restored state matches continuing the original.
        let mut a = solver(state.spec.clone(), Model::Pair);
        a.load(&state).unwrap();
        let mut b = solver(state.spec.clone(), Model::Pair);
        b.load(&restored).unwrap();
        run(&mut a, &Scene::default(), 10);
        run(&mut b, &Scene::default(), 10);
        assert_eq!(bits(&a.save().positions), bits(&b.save().positions));
    }
}

#[test]
fn a_fabric_that_goes_non_finite_is_restored_and_reported() {
    // Unpinned: a pin's tethers would bound the positions and keep them finite.
    // Every stiffness cap at its maximum is far past the explicit step's
    // stability bound (documented on SimParams): the state blows up.
    let mut s = solver(
        spec(
            "cotton-plain",
            24,
            24,
            Placement::hanging(Vec3::new(0.0, 1.0, 0.0)),
        ),
        Model::Pair,
    );
    let gusty = Scene {
        wind: Wind {
            velocity: Vec3::new(0.0, 0.0, 2.0),
            turbulence: 0.5,
            turbulence_scale_m: 0.02,
            ..Wind::default()
        },
        colliders: vec![],
    };
    run(&mut s, &gusty, 10);
    let wild = SimParams {
        cap_stretch: 1.0,
        cap_shear: 1.0,
        cap_bend: 1.0,
        cap_interlace: 1.0,
        strain_limit: 10.0,
        ..SimParams::default()
    };
    s.set_params(wild).unwrap();
    let reports = run(&mut s, &gusty, 300);
    let first = reports
        .iter()
        .position(|r| r.restored)
        .expect("the unstable parameters blow up within 5 s");
    assert!(
        s.particles().is_finite(),
        "after rollback the state is finite"
    );
    assert!(
        reports[first].torn.is_empty(),
        "tears of the failed tick are undone"
    );
    // Back to sane parameters, the fabric carries on.
    s.set_params(SimParams::default()).unwrap();
    let after = run(&mut s, &gusty, 60);
    assert!(after.iter().all(|r| !r.restored));
    assert!(s.particles().is_finite());
}

#[test]
fn bad_commands_are_refused_with_nothing_changed() {
    let mut s = solver(
        spec("cotton-plain", 10, 8, Placement::default()),
        Model::Pair,
    );
    let before = s.save();
    assert_eq!(
        s.pin(Pin::at(10, 0)),
        Err(CommandError::PointOutOfRange {
            s: 10,
            t: 0,
            m: 10,
            n: 8
        })
    );
    assert!(matches!(
        s.pin(Pin {
            target: Some(Vec3::NAN),
            ..Pin::at(0, 0)
        }),
        Err(CommandError::NotFinite {
            field: "pin.target"
        })
    ));
    assert!(matches!(
        s.pin(Pin {
            target: Some(Vec3::splat(1e9)),
            ..Pin::at(0, 0)
        }),
        Err(CommandError::OutOfRange { .. })
    ));
    assert_eq!(
        s.move_pin(77, Vec3::ZERO),
        Err(CommandError::UnknownPin(77))
    );
    assert_eq!(s.unpin(3), Err(CommandError::UnknownPin(3)));
    assert_eq!(
        s.cut(&Cut {
            points: vec![Vec3::ZERO],
            direction: None
        }),
        Err(CommandError::CutTooShort)
    );
    assert!(
        s.cut(&Cut::segment(
            Vec3::ZERO,
            Vec3::new(f32::INFINITY, 0.0, 0.0)
        ))
        .is_err()
    );
    assert!(matches!(
        s.tear_links(&[LinkId::weft(0, 0), LinkId::weft(9, 0)]),
        Err(CommandError::LinkOutOfRange { .. })
    ));
    assert!(
        s.tear_links(&[LinkId::warp(0, 7)]).is_err(),
        "the last row has no warp links"
    );
    let mut other = s.save();
    other.positions.pop();
    assert!(matches!(
        s.load(&other),
        Err(CommandError::StateMismatch(_))
    ));
    assert_eq!(s.save(), before, "refused commands change nothing");
    // A valid pin still works afterwards.
    let id = s.pin(Pin::at(9, 7)).unwrap();
    s.move_pin(id, Vec3::new(0.1, 0.1, 0.0)).unwrap();
    s.tick(&Scene::default());
    let p = s.particles().point(9, 7);
    assert!(
        (p - Vec3::new(0.1, 0.1, 0.0)).length() < 1e-5,
        "the pin holds its point at the target: {p}"
    );
}

#[test]
fn bad_specs_and_params_are_errors_not_panics() {
    let good = spec("cotton-plain", 8, 8, Placement::default());
    for (field, bad) in [
        (
            "warp_count",
            FabricSpec {
                warp_count: 0,
                ..good.clone()
            },
        ),
        (
            "weft_count",
            FabricSpec {
                weft_count: 1 << 20,
                ..good.clone()
            },
        ),
        (
            "yarn_diameter_m",
            FabricSpec {
                yarn_diameter_m: f32::NAN,
                ..good.clone()
            },
        ),
    ] {
        let err = CpuSolver::new(bad, Model::Pair, SimParams::default()).unwrap_err();
        assert_eq!(err.field, field);
    }
    let err = CpuSolver::new(
        good.clone(),
        Model::Single,
        SimParams {
            substeps: 0,
            ..SimParams::default()
        },
    )
    .unwrap_err();
    assert_eq!(err.field, "params.substeps");
    let err = CpuSolver::new(
        good,
        Model::Pair,
        SimParams {
            rate_hz: f32::NAN,
            ..SimParams::default()
        },
    )
    .unwrap_err();
    assert_eq!(err.field, "params.rate_hz");
    assert!(parse_wif("[WIF]\n[WEAVING]\nShafts=2\n").is_err());
}

#[test]
fn a_pinned_edge_holds_and_unpinning_lets_go() {
    let mut s = solver(
        spec(
            "silk-satin",
            16,
            16,
            Placement::hanging(Vec3::new(0.0, 1.0, 0.0)),
        ),
        Model::Pair,
    );
    let ids = s.pin_edge(Edge::First).unwrap();
    assert_eq!(ids.len(), 16);
    run(&mut s, &Scene::default(), 60);
    let p = s.particles();
    for si in 0..16 {
        assert!((p.point(si, 0) - Vec3::new(si as f32 * SPACING_M, 1.0, 0.0)).length() < 1e-5);
    }
    for id in ids {
        s.unpin(id).unwrap();
    }
    run(&mut s, &Scene::default(), 30);
    assert!(s.particles().point(8, 0).y < 0.99, "without pins it falls");
}

#[test]
fn a_curtain_in_a_gusting_breeze_flutters_but_does_not_tear() {
    // Regression: a gust's first tick pushed warp links past their tear
    // strain for one tick (the strain limiter lags) and shredded the demo
    // curtain; a link now has to stay overloaded for TEAR_TICKS ticks.
    let mut s = solver(
        spec(
            "cotton-plain",
            48,
            48,
            Placement::hanging(Vec3::new(0.0, 1.0, 0.0)),
        ),
        Model::Pair,
    );
    s.pin_edge(Edge::First).unwrap();
    let breeze = demo_breeze();
    let reports = run(&mut s, &breeze, 300);
    assert!(reports.iter().all(|r| !r.restored));
    assert!(
        s.connectivity().broken().is_empty(),
        "{} links tore",
        s.connectivity().broken().len()
    );
    let bottom = s.particles().point(24, 47);
    assert!(
        bottom.z > 0.02,
        "the wind blows the curtain downwind: {bottom}"
    );
}

/// Regression: with red-black warp passes (a correction crawled one link per
/// iteration) a 128² curtain in the demo breeze tore itself, 490 links in
/// 8 s, the first after 13 ticks. Warp links are now swept Gauss–Seidel
/// down each column; 4 s hold whole.
#[test]
fn a_128_curtain_in_the_demo_breeze_does_not_tear_itself() {
    let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), 128, 128, 5e-3)
        .with_placement(Placement::hanging(Vec3::new(-0.16, 1.5, 0.0)));
    let mut s = solver(spec, Model::Pair);
    s.pin_edge(Edge::First).unwrap();
    let breeze = demo_breeze();
    let reports = run(&mut s, &breeze, 240);
    assert!(reports.iter().all(|r| !r.restored));
    let peak = reports
        .iter()
        .map(|r| r.max_strain[1])
        .fold(0.0f32, f32::max);
    assert!(
        s.connectivity().broken().is_empty(),
        "{} links tore (peak warp strain {peak})",
        s.connectivity().broken().len()
    );
}

/// Regression: the drape scenario's sheet dropped from 80 cm instead of
/// 32 cm onto the 12 cm sphere tore 797 links in 3 s with red-black warp
/// passes (peak warp strain 1.3); with the column sweeps none tear.
#[test]
fn a_sheet_dropped_from_80_cm_onto_a_sphere_does_not_tear() {
    let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), 64, 64, 5e-3)
        .with_placement(Placement::flat(Vec3::new(-0.1575, 0.8, 0.1575)));
    let mut s = solver(spec, Model::Pair);
    let sphere = Collider {
        shape: Shape::Sphere {
            center: Vec3::new(0.0, 0.12, 0.0),
            radius: 0.12,
        },
        thickness_m: 1e-3,
        friction: 0.6,
    };
    let floor = Collider {
        shape: Shape::Plane {
            point: Vec3::ZERO,
            normal: Vec3::Y,
        },
        thickness_m: 1e-3,
        friction: 0.8,
    };
    let reports = run(
        &mut s,
        &Scene {
            wind: Wind::default(),
            colliders: vec![sphere, floor],
        },
        180,
    );
    assert!(reports.iter().all(|r| !r.restored));
    assert!(
        s.connectivity().broken().is_empty(),
        "{} links tore",
        s.connectivity().broken().len()
    );
    // It landed: draped over the sphere, its centre on top of it.
    let top = s.particles().point(32, 32);
    assert!((top.y - 0.24).abs() < 0.02, "centre at {top}");
}

/// The demo session's gusting 1.5 m/s breeze (`server/src/demo.rs`).
fn demo_breeze() -> Scene {
    Scene {
        wind: Wind {
            velocity: Vec3::new(0.0, 0.0, 1.5),
            gust_amplitude: 0.5,
            gust_frequency_hz: 0.4,
            turbulence: 0.3,
            turbulence_scale_m: 0.2,
        },
        colliders: vec![],
    }
}
