//! The GPU solver against the CPU one (the GPU-backend issue): the same
//! fabric and commands on both, on whatever adapter exists — Mesa's software
//! Vulkan driver (llvmpipe) here and in CI.
//!
//! A test skips, saying why, only where Vulkan reports no adapter at all;
//! with `TWILL_REQUIRE_GPU` set (the test script sets it) it fails instead.

#![cfg(feature = "gpu")]

use std::sync::{Arc, OnceLock};

use glam::{Quat, Vec3};
use twill_sim::*;

fn gpu() -> Option<Arc<GpuContext>> {
    static CONTEXT: OnceLock<Option<Arc<GpuContext>>> = OnceLock::new();
    CONTEXT
        .get_or_init(|| match GpuContext::new(AdapterPolicy::AllowSoftware) {
            Ok(c) => {
                eprintln!("GPU tests on {}", c.adapter_name());
                Some(c)
            }
            Err(GpuError::NoAdapter { found }) if found.is_empty() && std::env::var_os("TWILL_REQUIRE_GPU").is_none() => {
                eprintln!("skipped: Vulkan reports no adapter at all (install mesa-vulkan-drivers for the software one)");
                None
            }
            Err(e) => panic!("no GPU backend: {e}"),
        })
        .clone()
}

const SPACING_M: f32 = 4e-3;

fn spec(m: usize, n: usize) -> FabricSpec {
    FabricSpec::panel(&preset("cotton-plain").unwrap(), m, n, SPACING_M)
        .with_placement(Placement::hanging(Vec3::new(0.0, 1.0, 0.0)))
}

/// Gusting, turbulent wind and a sphere and a box in the fabric's way.
fn scene() -> Scene {
    let wind = Wind {
        velocity: Vec3::new(0.3, 0.0, 2.5),
        gust_amplitude: 0.4,
        gust_frequency_hz: 1.5,
        turbulence: 0.3,
        turbulence_scale_m: 0.05,
    };
    let sphere = Collider::new(Shape::Sphere {
        center: Vec3::new(0.05, 0.93, 0.04),
        radius: 0.03,
    });
    let tilted = Collider::new(Shape::Box {
        center: Vec3::new(0.03, 0.88, -0.05),
        half_extents: Vec3::new(0.05, 0.01, 0.02),
        rotation: Quat::from_rotation_y(0.4),
    });
    Scene {
        wind,
        colliders: vec![sphere, tilted],
        motions: Vec::new(),
        poses: Vec::new(),
    }
}

/// Both backends, the same fabric, two pinned corners and a third pin that
/// the script will drag.
fn pair_of(
    gpu: &Arc<GpuContext>,
    model: Model,
    params: SimParams,
) -> (CpuSolver, GpuSolver, PinId) {
    let (m, n) = (24, 20);
    let mut cpu = CpuSolver::new(spec(m, n), model, params).unwrap();
    let mut gpu = GpuSolver::new(Arc::clone(gpu), spec(m, n), model, params).unwrap();
    for s in [&mut cpu as &mut dyn Solver, &mut gpu] {
        s.pin(Pin::at(0, 0)).unwrap();
        s.pin(Pin::at(m - 1, 0)).unwrap();
    }
    let which = if model == Model::Pair {
        PinWhich::Weft
    } else {
        PinWhich::Pair
    };
    let a = cpu
        .pin(Pin {
            s: m / 2,
            t: 0,
            which,
            target: None,
        })
        .unwrap();
    let b = gpu
        .pin(Pin {
            s: m / 2,
            t: 0,
            which,
            target: None,
        })
        .unwrap();
    assert_eq!(a, b);
    (cpu, gpu, a)
}

/// Largest difference between the two backends' particles, relative to the
/// largest coordinate.
fn relative_gap(a: &Particles, b: &Particles) -> f64 {
    let scale = a
        .weft
        .iter()
        .chain(&a.warp)
        .map(|p| p.abs().max_element())
        .fold(0.0f32, f32::max) as f64;
    a.weft
        .iter()
        .chain(&a.warp)
        .zip(b.weft.iter().chain(&b.warp))
        .map(|(p, q)| (*p - *q).abs().max_element() as f64)
        .fold(0.0, f64::max)
        / scale
}

/// Largest difference of the last substep's displacement, relative to the
/// largest displacement: what a wrong force would show after one substep.
fn displacement_gap(cpu: &FabricState, gpu: &FabricState) -> f64 {
    let d = |s: &FabricState| {
        s.positions
            .iter()
            .zip(&s.previous)
            .map(|(p, q)| p - q)
            .collect::<Vec<f32>>()
    };
    let (a, b) = (d(cpu), d(gpu));
    let scale = a.iter().fold(0.0f32, |m, x| m.max(x.abs())) as f64;
    a.iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs() as f64)
        .fold(0.0, f64::max)
        / scale
}

/// A state that is moving and deformed: a second of the scene on the CPU.
fn moving_state(model: Model, params: SimParams) -> FabricState {
    let mut s = CpuSolver::new(spec(24, 20), model, params).unwrap();
    s.pin(Pin::at(0, 0)).unwrap();
    s.pin(Pin::at(23, 0)).unwrap();
    for _ in 0..60 {
        s.tick(&scene());
    }
    s.save()
}

#[test]
fn one_substep_agrees_to_rounding_for_both_models() {
    let Some(ctx) = gpu() else { return };
    for model in [Model::Pair, Model::Single] {
        let params = SimParams {
            substeps: 1,
            ..SimParams::default()
        };
        let state = moving_state(model, params);
        let mut cpu = CpuSolver::new(spec(24, 20), model, params).unwrap();
        let mut gpu = GpuSolver::new(Arc::clone(&ctx), spec(24, 20), model, params).unwrap();
        cpu.load(&state).unwrap();
        gpu.load(&state).unwrap();
        // A pin dragged over the substep too.
        let id = cpu.pins()[0].0;
        let target = Vec3::new(-0.01, 1.01, 0.005);
        cpu.move_pin(id, target).unwrap();
        gpu.move_pin(id, target).unwrap();
        let (rc, rg) = (cpu.tick(&scene()), gpu.tick(&scene()));
        let gap = relative_gap(&cpu.particles(), &gpu.particles());
        let moved = displacement_gap(&cpu.save(), &gpu.save());
        eprintln!("{model:?}: one substep: positions {gap:.2e}, displacement {moved:.2e} relative");
        assert!(
            gap <= 1e-6,
            "{model:?}: positions differ by {gap:e} relative after one substep"
        );
        assert!(
            moved <= 1e-3,
            "{model:?}: the substep's displacement differs by {moved:e} relative"
        );
        assert!(
            (rc.kinetic_energy_j - rg.kinetic_energy_j).abs()
                <= 1e-4 * rc.kinetic_energy_j.abs().max(1e-12),
            "kinetic energy {} vs {}",
            rc.kinetic_energy_j,
            rg.kinetic_energy_j
        );
        for d in 0..2 {
            assert!(
                (rc.max_strain[d] - rg.max_strain[d]).abs() <= 1e-5,
                "max strain {:?} vs {:?}",
                rc.max_strain,
                rg.max_strain
            );
        }
    }
}

/// The script of the long agreement test, on any solver: a pin dragged
/// each tick, a cut at tick 30, the gusting scene. `watch` sees each tick's
/// report.
fn script(s: &mut dyn Solver, dragged: PinId, tick: usize) -> (Option<Vec<LinkId>>, StepReport) {
    let target = Vec3::new(0.046, 1.0 + 0.0008 * tick as f32, -0.001 * tick as f32);
    s.move_pin(dragged, target).unwrap();
    let cut = (tick == 30).then(|| {
        s.cut(&Cut {
            points: vec![Vec3::new(0.03, 0.99, -0.2), Vec3::new(0.03, 0.90, -0.2)],
            direction: Some(Vec3::Z),
            max_work: None,
        })
        .unwrap()
    });
    (cut, s.tick(&scene()))
}

const SCRIPT_TICKS: usize = 75;

/// 600 substeps (75 ticks of 8) of the full script — three pins, one
/// dragged, gusting turbulent wind, a sphere and a box, strain tears and a
/// cut — on both backends.
///
/// The tolerance is the CPU's own: this script is chaotic (contact, tears,
/// turbulence), so a one-ULP change of a single coordinate on the CPU grows
/// to centimetres by the end (2–5e-2 of the largest coordinate, ~1 m). The
/// backends differ only where `sin` enters (calm ticks are bit-identical:
/// `calm_ticks_are_bit_identical_on_llvmpipe`), by its last bits on every
/// tick rather than one ULP once, so they may diverge somewhat faster: within
/// 4× the largest spread so far at every tick (plus 1e-6; measured on
/// llvmpipe: at most 3.25×, mid-run; 1.07× and 0.97× at the end). Tears and
/// the cut must agree link for link while the two are still within 1e-4
/// (up to and including the cut), and some must have torn in that window,
/// so the check is not empty.
#[test]
fn six_hundred_substeps_with_pins_wind_colliders_and_a_cut_agree() {
    let Some(ctx) = gpu() else { return };
    for model in [Model::Pair, Model::Single] {
        let params = SimParams::default();
        let (mut cpu, mut gpu, dragged) = pair_of(&ctx, model, params);
        // The CPU against itself with one coordinate one ULP off.
        let (mut reference, _, _) = pair_of(&ctx, model, params);
        let mut nudged = reference.save();
        nudged.positions[100] = f32::from_bits(nudged.positions[100].to_bits() + 1);
        let mut nudged_solver = CpuSolver::new(spec(24, 20), model, params).unwrap();
        nudged_solver.load(&nudged).unwrap();
        let (mut worst, mut spread, mut torn) = (0.0f64, 0.0f64, 0);
        for tick in 0..SCRIPT_TICKS {
            let (cut_c, rc) = script(&mut cpu, dragged, tick);
            let (cut_g, rg) = script(&mut gpu, dragged, tick);
            script(&mut reference, dragged, tick);
            script(&mut nudged_solver, dragged, tick);
            let gap = relative_gap(&cpu.particles(), &gpu.particles());
            if let Some(cut) = &cut_c {
                assert!(!cut.is_empty(), "the cut crosses the fabric");
            }
            if gap < 1e-4 {
                assert_eq!(cut_c, cut_g, "{model:?}: the cut severed different links");
                assert_eq!(
                    rc.torn, rg.torn,
                    "{model:?}: tick {tick} tore different links"
                );
                torn += rc.torn.len();
            }
            assert_eq!(rc.restored, rg.restored);
            worst = worst.max(gap);
            spread = spread.max(relative_gap(
                &reference.particles(),
                &nudged_solver.particles(),
            ));
            assert!(
                worst <= 4.0 * spread + 1e-6,
                "{model:?}: tick {tick}: the backends are {worst:e} apart, past 4× the CPU's own spread {spread:e}"
            );
        }
        eprintln!(
            "{model:?}: 600 substeps: worst relative gap {worst:.2e}; the CPU's own spread from one ULP {spread:.2e}; {torn} links torn alike"
        );
        assert!(
            torn > 0,
            "{model:?}: no link tore while the backends were close"
        );
    }
}

/// Steady wind (no gusts or turbulence: no `sin`) and a sphere.
fn calm() -> Scene {
    Scene {
        wind: Wind::steady(Vec3::new(0.0, 0.0, 0.8)),
        colliders: vec![Collider::new(Shape::Sphere {
            center: Vec3::new(0.05, 0.93, 0.045),
            radius: 0.03,
        })],
        motions: Vec::new(),
        poses: Vec::new(),
    }
}

/// The same without the chaos: steady wind, a sphere, pins (one dragged
/// slowly) and a cut, 600 substeps: the backends stay within 1e-4 of the
/// fabric's size throughout and cut the same links.
#[test]
fn six_hundred_calm_substeps_agree_closely() {
    let Some(ctx) = gpu() else { return };
    for model in [Model::Pair, Model::Single] {
        let (mut cpu, mut gpu, dragged) = pair_of(&ctx, model, SimParams::default());
        let calm = calm();
        let mut worst = 0.0f64;
        for tick in 0..SCRIPT_TICKS {
            let target = Vec3::new(0.046, 1.0, -0.0002 * tick as f32);
            for s in [&mut cpu as &mut dyn Solver, &mut gpu] {
                s.move_pin(dragged, target).unwrap();
            }
            if tick == 30 {
                let cut = Cut {
                    points: vec![Vec3::new(0.03, 0.99, -0.2), Vec3::new(0.03, 0.95, -0.2)],
                    direction: Some(Vec3::Z),
                    max_work: None,
                };
                let (a, b) = (cpu.cut(&cut).unwrap(), gpu.cut(&cut).unwrap());
                assert!(!a.is_empty());
                assert_eq!(a, b, "{model:?}: the cut severed different links");
            }
            let (rc, rg) = (cpu.tick(&calm), gpu.tick(&calm));
            assert_eq!(rc.torn, rg.torn);
            worst = worst.max(relative_gap(&cpu.particles(), &gpu.particles()));
        }
        eprintln!("{model:?}: 600 calm substeps: worst relative gap {worst:.2e}");
        assert!(worst <= 1e-4, "{model:?}: {worst:e} apart");
    }
}

/// Where no `sin` enters (steady wind: no gusts, no turbulence), the
/// backends compute the same operations in the same order, so on llvmpipe
/// (no fused multiply-adds the CPU does not also make) they agree to the
/// bit: every position of every tick, with pins, a dragged pin, a sphere
/// and a cut. On another adapter the compiler may fuse differently and
/// only the closeness above holds, so this is llvmpipe's test.
#[test]
fn calm_ticks_are_bit_identical_on_llvmpipe() {
    let Some(ctx) = gpu() else { return };
    if !ctx.adapter_name().contains("llvmpipe") {
        eprintln!(
            "skipped: bit identity is llvmpipe's ({})",
            ctx.adapter_name()
        );
        return;
    }
    for model in [Model::Pair, Model::Single] {
        let (mut cpu, mut gpu, dragged) = pair_of(&ctx, model, SimParams::default());
        let calm = calm();
        for tick in 0..120 {
            let target = Vec3::new(0.046, 1.0, -0.0002 * tick as f32);
            for s in [&mut cpu as &mut dyn Solver, &mut gpu] {
                s.move_pin(dragged, target).unwrap();
            }
            if tick == 30 {
                let cut = Cut::segment(Vec3::new(0.03, 0.99, -0.2), Vec3::new(0.03, 0.95, -0.2));
                let cut = Cut {
                    direction: Some(Vec3::Z),
                    ..cut
                };
                assert_eq!(cpu.cut(&cut).unwrap(), gpu.cut(&cut).unwrap());
            }
            cpu.tick(&calm);
            gpu.tick(&calm);
            let bits = |s: &dyn Solver| -> Vec<u32> {
                s.save().positions.iter().map(|p| p.to_bits()).collect()
            };
            let (c, g) = (bits(&cpu), bits(&gpu));
            if let Some(i) = (0..c.len()).find(|&i| c[i] != g[i]) {
                panic!(
                    "{model:?}, tick {tick}: position component {i} differs: {} on the CPU, {} on the GPU",
                    f32::from_bits(c[i]),
                    f32::from_bits(g[i])
                );
            }
        }
    }
}

/// Strain tearing: a strip dragged apart tears on both backends, the same
/// links in the same ticks.
#[test]
fn a_strip_pulled_apart_tears_the_same_links_in_the_same_ticks() {
    let Some(ctx) = gpu() else { return };
    let (m, n) = (30, 6);
    let params = SimParams {
        gravity: Vec3::ZERO,
        ..SimParams::default()
    };
    let flat = |_: ()| FabricSpec::panel(&preset("cotton-plain").unwrap(), m, n, SPACING_M);
    let mut cpu = CpuSolver::new(flat(()), Model::Pair, params).unwrap();
    let mut gpu = GpuSolver::new(Arc::clone(&ctx), flat(()), Model::Pair, params).unwrap();
    let mut pulled = Vec::new();
    for s in [&mut cpu as &mut dyn Solver, &mut gpu] {
        s.pin_edge(Edge::Start).unwrap();
        pulled = s.pin_edge(Edge::End).unwrap();
    }
    let start: Vec<(PinId, Vec3)> = cpu
        .pins()
        .into_iter()
        .filter(|(id, _)| pulled.contains(id))
        .map(|(id, p)| (id, p.target.unwrap()))
        .collect();
    let mut torn = 0;
    for tick in 1..=180 {
        for &(id, p0) in &start {
            let target = p0 + Vec3::X * (0.5 * tick as f32 / 60.0);
            cpu.move_pin(id, target).unwrap();
            gpu.move_pin(id, target).unwrap();
        }
        let (rc, rg) = (cpu.tick(&Scene::default()), gpu.tick(&Scene::default()));
        assert_eq!(rc.torn, rg.torn, "tick {tick}");
        torn += rc.torn.len();
    }
    assert!(torn > 0, "pulled to four times its length, the strip tears");
    assert_eq!(cpu.connectivity(), gpu.connectivity());
    assert!(
        gpu.connectivity()
            .broken()
            .iter()
            .all(|l| l.dir == LinkDir::Weft)
    );
}

/// The unstable parameters of the CPU's non-finite test blow the GPU state
/// up too; it is detected, rolled back and reported as on the CPU.
#[test]
fn non_finite_state_on_the_gpu_is_detected_and_restored() {
    let Some(ctx) = gpu() else { return };
    let mut s = GpuSolver::new(ctx, spec(24, 24), Model::Pair, SimParams::default()).unwrap();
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
    for _ in 0..10 {
        s.tick(&gusty);
    }
    let wild = SimParams {
        cap_stretch: 1.0,
        cap_shear: 1.0,
        cap_bend: 1.0,
        cap_interlace: 1.0,
        strain_limit: 10.0,
        ..SimParams::default()
    };
    s.set_params(wild).unwrap();
    let reports: Vec<StepReport> = (0..300).map(|_| s.tick(&gusty)).collect();
    let first = reports
        .iter()
        .position(|r| r.restored)
        .expect("the unstable parameters blow up within 5 s");
    assert!(
        reports[first].torn.is_empty(),
        "tears of the failed tick are undone"
    );
    assert!(
        s.particles().is_finite(),
        "after rollback the state is finite"
    );
    s.set_params(SimParams::default()).unwrap();
    let after: Vec<StepReport> = (0..60).map(|_| s.tick(&gusty)).collect();
    assert!(after.iter().all(|r| !r.restored));
    assert!(s.particles().is_finite());
}

/// Commands between ticks see the GPU's state: save, reset, load and a
/// weave edit round-trip, and streamed positions are the tick's own.
#[test]
fn state_moves_between_the_backends_and_streams_the_current_tick() {
    let Some(ctx) = gpu() else { return };
    let params = SimParams::default();
    let (mut cpu, mut gpu, _) = pair_of(&ctx, Model::Pair, params);
    for _ in 0..20 {
        cpu.tick(&scene());
        gpu.tick(&scene());
    }
    // Streaming: particles() after each tick, from the staging buffers.
    for _ in 0..5 {
        cpu.tick(&scene());
        gpu.tick(&scene());
        assert!(relative_gap(&cpu.particles(), &gpu.particles()) < 1e-4);
    }
    // The GPU state continues on the CPU exactly.
    let saved = gpu.save();
    let mut other = CpuSolver::new(spec(24, 20), Model::Pair, params).unwrap();
    other.load(&saved).unwrap();
    assert_eq!(other.particles(), gpu.particles());
    let draft = Draft::twill(2, 1, TwillDirection::Right).unwrap();
    cpu.set_draft(draft.clone()).unwrap();
    gpu.set_draft(draft).unwrap();
    for _ in 0..10 {
        cpu.tick(&scene());
        gpu.tick(&scene());
    }
    assert!(relative_gap(&cpu.particles(), &gpu.particles()) < 1e-3);
    gpu.reset();
    cpu.reset();
    assert_eq!(gpu.particles(), cpu.particles());
    assert!(gpu.pins().is_empty());
    let r = gpu.tick(&Scene::default());
    assert!(!r.restored);
    // Too large for the adapter: a clear error, not a crash.
    let huge = FabricSpec::panel(&preset("cotton-plain").unwrap(), 4096, 4096, 1e-3);
    if let Err(e) = GpuSolver::new(Arc::clone(&ctx), huge, Model::Pair, params) {
        assert!(e.to_string().contains("adapter binds at most"), "{e}");
    }
}

/// A fabric stretched to three times its size overloads more links in one
/// tick than the report carries inline (4096): the rest are read back too,
/// and the tears still agree link for link.
#[test]
fn more_overloaded_links_than_the_inline_report_tear_alike() {
    let Some(ctx) = gpu() else { return };
    let (m, n) = (96, 64);
    let params = SimParams {
        gravity: Vec3::ZERO,
        strain_limit: 10.0,
        ..SimParams::default()
    };
    let flat = || FabricSpec::panel(&preset("cotton-plain").unwrap(), m, n, SPACING_M);
    let mut cpu = CpuSolver::new(flat(), Model::Pair, params).unwrap();
    let mut gpu = GpuSolver::new(Arc::clone(&ctx), flat(), Model::Pair, params).unwrap();
    let mut state = cpu.save();
    for x in state.positions.iter_mut().chain(state.previous.iter_mut()) {
        *x *= 3.0;
    }
    cpu.load(&state).unwrap();
    gpu.load(&state).unwrap();
    let mut torn = 0;
    for tick in 0..4 {
        let (rc, rg) = (cpu.tick(&Scene::default()), gpu.tick(&Scene::default()));
        assert_eq!(rc.torn, rg.torn, "tick {tick}");
        torn += rc.torn.len();
    }
    assert!(
        torn > 4096,
        "{torn} links torn: more than the inline report holds"
    );
    assert_eq!(cpu.connectivity(), gpu.connectivity());
}

/// The fabric lab through the GPU solver reads what it reads through the
/// CPU one: the tensile curve and the cantilever's first settled angle.
#[test]
fn the_fabric_lab_reads_the_same_on_both_backends() {
    let Some(gpu) = gpu() else { return };
    let denim = preset("denim-twill").unwrap();
    let case = lab::Case {
        preset: &denim,
        direction: lab::Direction::Warp,
        spacing_m: 10e-3,
        model: Model::Pair,
        method: twill_sim::Method::Capped,
    };
    let cpu_make: &lab::MakeSolver = &|spec, model, params| {
        Ok(Box::new(CpuSolver::new(spec, model, params)?) as Box<dyn Solver>)
    };
    let gpu_make: &lab::MakeSolver = &|spec, model, params| {
        Ok(Box::new(GpuSolver::new(gpu.clone(), spec, model, params)?) as Box<dyn Solver>)
    };
    let (c, g) = (
        lab::tensile(&case, cpu_make).unwrap(),
        lab::tensile(&case, gpu_make).unwrap(),
    );
    assert_eq!((c.backend, g.backend), ("cpu", "gpu"));
    assert_eq!(c.curve.len(), g.curve.len(), "{} / {}", c.note, g.note);
    for (a, b) in c.curve.iter().zip(&g.curve) {
        for i in 0..2 {
            let scale = a[i].abs().max(1e-6);
            assert!((a[i] - b[i]).abs() / scale < 1e-3, "cpu {a:?} gpu {b:?}");
        }
    }
    let (a, b) = (
        lab::cantilever_tip_angle(&case, cpu_make, 0.04).unwrap(),
        lab::cantilever_tip_angle(&case, gpu_make, 0.04).unwrap(),
    );
    assert!(
        (a - b).abs() < 0.05,
        "tip chord {a}° on the CPU, {b}° on the GPU"
    );
}

/// The WGSL passes are the capped solver's: the GPU backend refuses the
/// faithful method by name, at creation and on new parameters, and the
/// fabric goes on as it was.
#[test]
fn the_gpu_backend_refuses_the_faithful_method_by_name() {
    let Some(gpu) = gpu() else { return };
    let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), 8, 8, 0.01);
    let err = GpuSolver::new(
        gpu.clone(),
        spec.clone(),
        Model::Pair,
        SimParams::faithful(),
    )
    .err()
    .expect("refused");
    assert!(err.to_string().contains("params.method"), "{err}");
    assert!(err.to_string().contains("CPU backend only"), "{err}");
    let mut solver = GpuSolver::new(gpu, spec, Model::Pair, SimParams::default()).unwrap();
    let err = solver.set_params(SimParams::faithful()).unwrap_err();
    assert!(err.to_string().contains("faithful"), "{err}");
    assert_eq!(solver.params().method, twill_sim::Method::Capped);
    solver.tick(&Scene::default());
    assert!(solver.particles().is_finite());
}

/// A panel cut to an outline (a 30 cm disc from a pattern file at 1 cm)
/// on both backends, flat, clamped at its centre, with a sphere over a
/// corner of its square where there is no fabric: one substep within
/// 1e-6 relative and 600 calm substeps within 1e-4, and on the GPU too
/// nothing outside the outline moves by a bit.
#[test]
fn a_panel_cut_to_an_outline_agrees_and_its_absent_points_stay() {
    let Some(ctx) = gpu() else { return };
    let p = twill_sim::pattern::parse_pattern(include_str!("data/patterns/disc.json")).unwrap();
    let spec = p
        .panel("disc")
        .unwrap()
        .fabric(p.units_in_meter, &preset("cotton-plain").unwrap(), 0.01)
        .unwrap();
    let (m, n) = (spec.warp_count, spec.weft_count);
    let present = twill_sim::clip::present_points(&spec).unwrap();
    for substeps in [1, 8] {
        let params = SimParams {
            substeps,
            ..SimParams::default()
        };
        let mut cpu = CpuSolver::new(spec.clone(), Model::Pair, params).unwrap();
        let mut gpu = GpuSolver::new(Arc::clone(&ctx), spec.clone(), Model::Pair, params).unwrap();
        let rest = cpu.particles();
        for s in [&mut cpu as &mut dyn Solver, &mut gpu] {
            for t in n / 2 - 2..=n / 2 + 2 {
                for k in m / 2 - 2..=m / 2 + 2 {
                    s.pin(Pin::at(k, t)).unwrap();
                }
            }
        }
        let scene = Scene {
            colliders: vec![Collider::new(Shape::Sphere {
                center: rest.point(0, 0),
                radius: 0.04,
            })],
            ..Scene::default()
        };
        let ticks = if substeps == 1 {
            1
        } else {
            600 / substeps as usize
        };
        let mut worst = 0.0f64;
        for _ in 0..ticks {
            cpu.tick(&scene);
            gpu.tick(&scene);
            worst = worst.max(relative_gap(&cpu.particles(), &gpu.particles()));
        }
        let bound = if substeps == 1 { 1e-6 } else { 1e-4 };
        eprintln!(
            "disc panel, {ticks} ticks of {substeps} substeps: worst relative gap {worst:.2e}"
        );
        assert!(
            worst <= bound,
            "{worst:e} apart after {ticks} ticks of {substeps}"
        );
        let now = gpu.particles();
        for i in (0..m * n).filter(|&i| !present[i]) {
            assert_eq!(
                now.weft[i], rest.weft[i],
                "absent point {i} moved on the GPU"
            );
            assert_eq!(
                now.warp[i], rest.warp[i],
                "absent point {i} moved on the GPU"
            );
        }
        if ticks > 1 {
            let fell = rest.point(0, n / 2).y - now.point(0, n / 2).y;
            assert!(fell > 0.05, "the disc's rim fell {fell} m");
        }
    }
}
