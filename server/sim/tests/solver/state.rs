//! Determinism and state: bit-identical across thread counts, derived state that follows every command, serde round trips, rollback of non-finite states.

use glam::Vec3;
use twill_sim::*;

use super::*;

/// Both solver methods, for the tests that hold for each.
fn methods() -> [SimParams; 2] {
    [SimParams::default(), SimParams::faithful()]
}

/// The scripted run; with `reload`, the solver saves and reloads itself
/// after every command, so nothing it derives from its state (tether plan,
/// transposed link data, gains) survives from before the command.
fn scripted_run_reloading(
    model: Model,
    threads: usize,
    reload: bool,
    params: SimParams,
) -> FabricState {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut s = CpuSolver::new(
            spec(
                "denim-twill",
                // Over the lattice's serial threshold (1024 points), so the
                // passes do split over threads.
                40,
                32,
                Placement::hanging(Vec3::new(0.0, 1.0, 0.0)),
            ),
            model,
            params,
        )
        .unwrap();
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
            motions: Vec::new(),
            poses: Vec::new(),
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
    for (model, params) in [Model::Pair, Model::Single]
        .into_iter()
        .flat_map(|m| methods().map(|p| (m, p)))
    {
        let kept = scripted_run_reloading(model, 2, false, params);
        let reloaded = scripted_run_reloading(model, 2, true, params);
        let what = format!("{model:?} {}", params.method.name());
        assert_eq!(bits(&kept.positions), bits(&reloaded.positions), "{what}");
        assert_eq!(kept.connectivity, reloaded.connectivity, "{what}");
    }
}

#[test]
fn the_same_commands_give_bit_identical_states_on_any_thread_count() {
    for (model, params) in [Model::Pair, Model::Single]
        .into_iter()
        .flat_map(|m| methods().map(|p| (m, p)))
    {
        let run = |threads| scripted_run_reloading(model, threads, false, params);
        let (a, b, c, d) = (run(1), run(1), run(2), run(2));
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
        let e = run(4);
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
    for params in methods() {
        round_trip(scripted_run_reloading(Model::Pair, 2, false, params));
    }
}

fn round_trip(state: FabricState) {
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
        motions: Vec::new(),
        poses: Vec::new(),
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
