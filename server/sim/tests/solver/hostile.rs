//! Hostile numbers in every float field the solver takes — NaN, ±∞,
//! subnormals, ±0, the extremes — one to three fields of an otherwise
//! good input at a time: the scene's wind and colliders, pin targets,
//! cut strokes, the simulation parameters, the fabric spec (material and
//! placement included) and a loaded state. Each input is refused with an
//! error that names its field, or accepted, and then the fabric stays
//! finite tick after tick without the solver having to roll a tick back
//! (a rollback every tick would be a frozen fabric, not a working one).

use glam::{Quat, Vec3};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;
use twill_sim::*;

use super::*;

/// A hostile value, or now and then an ordinary one.
fn hostile() -> impl Strategy<Value = f32> {
    let specials = vec![
        f32::NAN,
        -f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MIN_POSITIVE / 8.0, // subnormal
        -f32::MIN_POSITIVE / 8.0,
        f32::from_bits(1), // the smallest subnormal
        f32::MIN_POSITIVE,
        0.0,
        -0.0,
        f32::MAX,
        f32::MIN,
        f32::EPSILON,
        1e-30,
        1e30,
    ];
    prop_oneof![3 => prop::sample::select(specials), 1 => -3.0f32..3.0]
}

/// `base` with one to three of its entries replaced by hostile values.
fn perturbed(base: Vec<f32>) -> impl Strategy<Value = Vec<f32>> {
    let n = base.len();
    prop::collection::vec((0..n, hostile()), 1..=3).prop_map(move |edits| {
        let mut v = base.clone();
        for (i, x) in edits {
            v[i] = x;
        }
        v
    })
}

fn v3(v: &[f32]) -> Vec3 {
    Vec3::new(v[0], v[1], v[2])
}

/// An 8×8 cotton swatch hanging from its top edge at y = 1 m.
fn swatch() -> FabricSpec {
    spec(
        "cotton-plain",
        8,
        8,
        Placement::hanging(Vec3::new(0.0, 1.0, 0.0)),
    )
}

fn swatch_solver() -> CpuSolver {
    let mut s = solver(swatch(), Model::Pair);
    s.pin_edge(Edge::First).unwrap();
    s
}

/// Three ticks in `scene`: every one finite, none rolled back.
fn stays_finite(s: &mut CpuSolver, scene: &Scene) -> Result<(), TestCaseError> {
    for tick in 0..3 {
        let r = s.tick(scene);
        prop_assert!(
            !r.restored,
            "tick {} went non-finite and was rolled back",
            tick
        );
        prop_assert!(s.particles().is_finite());
        prop_assert!(r.kinetic_energy_j.is_finite());
        prop_assert!(r.max_strain.iter().all(|e| e.is_finite()));
    }
    Ok(())
}

/// A refusal names the field (`NotFinite`, `OutOfRange`, a spec error).
fn names_a_field(e: &dyn std::fmt::Display) -> Result<(), TestCaseError> {
    let text = e.to_string();
    prop_assert!(
        text.contains('.') || text.contains('_') || text.contains("point"),
        "an error that names no field: {}",
        text
    );
    Ok(())
}

fn wind(v: &[f32]) -> Wind {
    Wind {
        velocity: v3(&v[0..3]),
        gust_amplitude: v[3],
        gust_frequency_hz: v[4],
        turbulence: v[5],
        turbulence_scale_m: v[6],
    }
}

const WIND: [f32; 7] = [0.5, 0.0, 1.5, 0.5, 0.4, 0.3, 0.2];

/// Every shape's numbers in one vector: a centre or point (0..3), a
/// radius (3), a normal or second end (4..7), half extents (7..10), a
/// rotation (10..14), then thickness (14) and friction (15).
const COLLIDER: [f32; 16] = [
    0.02, 0.9, 0.03, 0.02, 0.0, 1.0, 0.0, 0.01, 0.01, 0.01, 0.0, 0.0, 0.0, 1.0, 1e-3, 0.5,
];

fn collider(kind: usize, v: &[f32]) -> Collider {
    let shape = match kind {
        0 => Shape::Plane {
            point: v3(&v[0..3]) - Vec3::Y,
            normal: v3(&v[4..7]),
        },
        1 => Shape::Sphere {
            center: v3(&v[0..3]),
            radius: v[3],
        },
        2 => Shape::Capsule {
            a: v3(&v[0..3]),
            b: v3(&v[4..7]),
            radius: v[3],
        },
        _ => Shape::Box {
            center: v3(&v[0..3]),
            half_extents: v3(&v[7..10]),
            rotation: Quat::from_xyzw(v[10], v[11], v[12], v[13]),
        },
    };
    Collider {
        shape,
        thickness_m: v[14],
        friction: v[15],
    }
}

/// Every float field of `SimParams`, in order.
fn params(v: &[f32]) -> SimParams {
    SimParams {
        rate_hz: v[0],
        gravity: v3(&v[1..4]),
        damping: v[4],
        strain_limit: v[5],
        strain_relaxation: v[6],
        air_density_kg_m3: v[7],
        drag_coefficient: v[8],
        lift_coefficient: v[9],
        cap_stretch: v[10],
        cap_shear: v[11],
        cap_bend: v[12],
        cap_interlace: v[13],
        ..SimParams::default()
    }
}

fn params_base() -> Vec<f32> {
    let p = SimParams::default();
    let g = p.gravity;
    vec![
        p.rate_hz,
        g.x,
        g.y,
        g.z,
        p.damping,
        p.strain_limit,
        p.strain_relaxation,
        p.air_density_kg_m3,
        p.drag_coefficient,
        p.lift_coefficient,
        p.cap_stretch,
        p.cap_shear,
        p.cap_bend,
        p.cap_interlace,
    ]
}

fn directional_fields(d: &mut DirectionalMaterial) -> [&mut f32; 7] {
    [
        &mut d.tensile_stiffness_n_per_m,
        &mut d.shear_rigidity_n_per_m,
        &mut d.bend_rigidity_n_m,
        &mut d.stretch_damping_ratio,
        &mut d.shear_damping_ratio,
        &mut d.bend_damping_ratio,
        &mut d.tear_strain,
    ]
}

/// Every float field of a `FabricSpec` (material and placement included),
/// as mutable references in a fixed order.
fn spec_fields(s: &mut FabricSpec) -> Vec<&mut f32> {
    let m = &mut s.material;
    let mut fields: Vec<&mut f32> = vec![
        &mut s.warp_spacing_m,
        &mut s.weft_spacing_m,
        &mut s.yarn_diameter_m,
    ];
    fields.extend(directional_fields(&mut m.weft));
    fields.extend(directional_fields(&mut m.warp));
    fields.extend([
        &mut m.interlace.stiffness_n_per_m,
        &mut m.interlace.damping_ratio,
        &mut m.interlace.slide_ratio,
    ]);
    fields.extend(m.interlace.multipliers.0.iter_mut());
    fields.extend([
        &mut m.mass_per_area_kg_m2,
        &mut m.friction,
        &mut m.shear_compression_ratio,
    ]);
    let p = &mut s.placement;
    fields.extend([
        &mut p.translation.x,
        &mut p.translation.y,
        &mut p.translation.z,
    ]);
    fields
}

/// The fields of `spec_fields`, then the placement's rotation (a SIMD
/// quaternion, its parts not fields of their own) as x, y, z, w.
fn spec_base() -> Vec<f32> {
    let mut s = swatch();
    let mut v: Vec<f32> = spec_fields(&mut s).into_iter().map(|f| *f).collect();
    v.extend(s.placement.rotation.to_array());
    v
}

fn spec_from(v: &[f32]) -> FabricSpec {
    let mut s = swatch();
    let fields = spec_fields(&mut s);
    let n = fields.len();
    for (f, x) in fields.into_iter().zip(v) {
        *f = *x;
    }
    s.placement.rotation = Quat::from_xyzw(v[n], v[n + 1], v[n + 2], v[n + 3]);
    s
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn wind_and_colliders(w in perturbed(WIND.to_vec()), kind in 0usize..4, c in perturbed(COLLIDER.to_vec())) {
        let mut s = swatch_solver();
        let wind = wind(&w);
        let collider = collider(kind, &c);
        let mut scene = Scene::default();
        match wind.validate() {
            Ok(()) => scene.wind = wind,
            Err(e) => names_a_field(&e)?,
        }
        match collider.validate() {
            Ok(()) => scene.colliders.push(collider),
            Err(e) => names_a_field(&e)?,
        }
        stays_finite(&mut s, &scene)?;
    }

    #[test]
    fn pin_targets(t in perturbed(vec![0.01, 0.98, 0.02]), moved in perturbed(vec![0.0, 1.02, 0.01])) {
        let mut s = swatch_solver();
        let pin = Pin { target: Some(v3(&t)), ..Pin::at(3, 5) };
        match s.pin(pin) {
            Ok(id) => {
                stays_finite(&mut s, &Scene::default())?;
                if let Err(e) = s.move_pin(id, v3(&moved)) {
                    names_a_field(&e)?;
                }
            }
            Err(e) => names_a_field(&e)?,
        }
        stays_finite(&mut s, &Scene::default())?;
    }

    #[test]
    fn cut_strokes(v in perturbed(vec![-0.01, 0.99, 0.0, 0.015, 0.985, 0.0, 0.04, 0.99, 0.0, 0.0, 0.0, 1.0])) {
        let mut s = swatch_solver();
        let cut = Cut {
            points: vec![v3(&v[0..3]), v3(&v[3..6]), v3(&v[6..9])],
            direction: Some(v3(&v[9..12])),
            max_work: None,
        };
        let before = s.connectivity().broken().len();
        match s.cut(&cut) {
            Ok(_) => {}
            Err(e) => {
                names_a_field(&e)?;
                prop_assert_eq!(s.connectivity().broken().len(), before, "a refused cut tore links");
            }
        }
        stays_finite(&mut s, &Scene::default())?;
    }

    #[test]
    fn simulation_parameters(v in perturbed(params_base())) {
        match CpuSolver::new(swatch(), Model::Pair, params(&v)) {
            Ok(mut s) => {
                s.pin_edge(Edge::First).unwrap();
                stays_finite(&mut s, &Scene { wind: Wind::demo_breeze(), ..Scene::default() })?;
            }
            Err(e) => names_a_field(&e)?,
        }
    }

    #[test]
    fn fabric_specs(v in perturbed(spec_base())) {
        match CpuSolver::new(spec_from(&v), Model::Pair, SimParams::default()) {
            Ok(mut s) => {
                s.pin_edge(Edge::First).unwrap();
                stays_finite(&mut s, &Scene { wind: Wind::demo_breeze(), ..Scene::default() })?;
            }
            Err(e) => names_a_field(&e)?,
        }
    }

    #[test]
    fn loaded_states(i in 0usize..6, j in 0usize..(2 * 3 * 64), x in hostile()) {
        let mut s = swatch_solver();
        stays_finite(&mut s, &Scene::default())?;
        let mut state = s.save();
        let before = s.save();
        // Positions, previous positions, or the time.
        match i {
            0 | 1 => state.positions[j] = x,
            2 | 3 => state.previous[j] = x,
            _ => state.time_s = x as f64,
        }
        match s.load(&state) {
            Ok(()) => stays_finite(&mut s, &Scene::default())?,
            Err(e) => {
                names_a_field(&e)?;
                prop_assert_eq!(s.save().positions, before.positions, "a refused load changed the fabric");
            }
        }
    }
}
