//! Bodies and moving colliders (issue 21): a cotton square draped on the
//! mannequin's shoulders, checked by trimesh's signed distance (an
//! independent reader); cloth carried by friction on an accelerating box.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use glam::{Quat, Vec3};
use twill_sim::body::{Body, DEFAULT_CELL_M, mannequin};
use twill_sim::*;

use super::midpoints;

pub(super) fn mannequin_body() -> Arc<Body> {
    static BODY: OnceLock<Arc<Body>> = OnceLock::new();
    BODY.get_or_init(|| {
        Arc::new(
            Body::new(
                "mannequin",
                mannequin::mesh(mannequin::CELL_M).unwrap(),
                DEFAULT_CELL_M,
            )
            .unwrap(),
        )
    })
    .clone()
}

/// The bounds `(lo, hi)` of every weave point.
pub(super) fn bounds(solver: &CpuSolver) -> (Vec3, Vec3) {
    midpoints(solver).iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    )
}

/// The deepest of `points` inside the mesh of `positions` and
/// `triangles`, by trimesh (tests/bodies/signed_distance.py).
pub(super) fn trimesh_deepest(positions: &[Vec3], triangles: &[[u32; 3]], points: &[Vec3]) -> f64 {
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("twill-bodies-{}-{call}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut obj = String::new();
    for p in positions {
        obj += &format!("v {} {} {}\n", p.x, p.y, p.z);
    }
    for t in triangles {
        obj += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    let pts: String = points
        .iter()
        .map(|p| format!("{} {} {}\n", p.x, p.y, p.z))
        .collect();
    std::fs::write(dir.join("body.obj"), obj).unwrap();
    std::fs::write(dir.join("points.txt"), pts).unwrap();
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/bodies/signed_distance.py");
    let out = std::process::Command::new("python3")
        .arg(script)
        .arg(dir.join("body.obj"))
        .arg(dir.join("points.txt"))
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "trimesh check failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["points"], points.len());
    assert_eq!(v["watertight"], true, "trimesh reads the mannequin as open");
    std::fs::remove_dir_all(&dir).ok();
    v["deepest_m"].as_f64().unwrap()
}

/// A 1.2 m cotton square of 128² weave points, flat, centred over the
/// mannequin's head, 5 cm above it.
pub(super) fn square_over_the_mannequin() -> FabricSpec {
    let n = 128;
    let size = 1.2;
    let spacing = size / (n - 1) as f32;
    let corner = Vec3::new(-size / 2.0, mannequin::HEIGHT_M + 0.05, size / 2.0);
    FabricSpec::panel(&preset("cotton-plain").unwrap(), n, n, spacing)
        .with_placement(Placement::flat(corner))
}

#[test]
fn a_cotton_square_drapes_on_the_mannequins_shoulders() {
    let body = mannequin_body();
    let spec = square_over_the_mannequin();
    // The faithful solver: on the capped one the square slides off the head
    // at the default friction (0.5) and tears under its own weight at 1.0.
    let mut solver = CpuSolver::new(spec, Model::Pair, SimParams::faithful()).unwrap();
    let (lo, hi) = bounds(&solver);
    let centre = (lo + hi) * 0.5;
    assert!(
        centre.x.abs() < 0.01 && centre.z.abs() < 0.01,
        "placed at {centre}"
    );
    let scene = super::garments::wearing(body.clone());
    let ticks = (3.0 * SimParams::default().rate_hz) as usize;
    let mut deepest_any = 0.0f32;
    let mut last = StepReport::default();
    for k in 0..ticks {
        last = solver.tick(&scene);
        assert!(!last.restored, "rolled back");
        if k % 10 != 9 {
            continue;
        }
        let deepest = midpoints(&solver)
            .iter()
            .map(|&p| -body.exact_distance(p).0)
            .fold(0.0f32, f32::max);
        deepest_any = deepest_any.max(deepest);
    }
    let points = midpoints(&solver);
    let deepest = trimesh_deepest(&body.mesh().positions, &body.mesh().triangles, &points);
    let resting = points
        .iter()
        .filter(|p| body.exact_distance(**p).0 < 0.01)
        .count();
    eprintln!(
        "drape on the mannequin: deepest {:.2} mm (trimesh), {:.2} mm in every 10th tick (parry); KE {:.2e} J; {resting} weave points within 1 cm of the body",
        deepest * 1e3,
        deepest_any * 1e3,
        last.kinetic_energy_j
    );
    assert!(deepest < 1e-3, "a midpoint is {deepest} m inside the body");
    assert!(deepest_any < 1e-3, "{deepest_any} m inside in a 10th tick");
    assert!(
        last.kinetic_energy_j < 1e-3,
        "still moving: {} J",
        last.kinetic_energy_j
    );
    // It rests on the body, not beside it: the shoulders and head hold it.
    assert!(resting > 1000, "{resting} points rest on the body");
    let (lo, _) = bounds(&solver);
    assert!(lo.y > 0.3, "slid to the floor: lowest point at {} m", lo.y);
}

/// A cotton square lying on a box that accelerates along +x at `a` from
/// rest for 1 s: how far the cloth's centre fell behind the box's.
fn slip_on_accelerating_box(friction: f32, a: f32) -> f32 {
    let n = 24;
    let spacing = 8e-3;
    let size = spacing * (n - 1) as f32;
    let top = 0.1;
    let corner = Vec3::new(-size / 2.0, top + 0.004, size / 2.0);
    let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), n, n, spacing)
        .with_placement(Placement::flat(corner));
    let params = SimParams::default();
    let mut solver = CpuSolver::new(spec, Model::Pair, params).unwrap();
    let block = |x: f32| Shape::Box {
        center: Vec3::new(x, top - 0.05, 0.0),
        half_extents: Vec3::new(0.5, 0.05, 0.5),
        rotation: Quat::IDENTITY,
    };
    let mut collider = Collider::new(block(0.0));
    collider.friction = friction;
    // Settle on the still box first.
    let mut scene = Scene {
        colliders: vec![collider.clone()],
        ..Scene::default()
    };
    for _ in 0..30 {
        solver.tick(&scene);
    }
    let centre = |s: &CpuSolver| {
        let (lo, hi) = bounds(s);
        (lo.x + hi.x) * 0.5
    };
    let start = centre(&solver);
    let dt = params.tick_s();
    let ticks = (1.0 / dt).round() as usize;
    let mut x = 0.0;
    for k in 1..=ticks {
        let t = k as f32 * dt;
        let next = 0.5 * a * t * t;
        let from = block(x);
        collider.shape = block(next);
        scene.colliders = vec![collider.clone()];
        scene.motions = vec![Motion::between(&from, &collider.shape)];
        solver.tick(&scene);
        x = next;
    }
    x - (centre(&solver) - start)
}

#[test]
fn friction_carries_cloth_on_an_accelerating_box() {
    let grip = slip_on_accelerating_box(0.6, 2.0);
    let slide = slip_on_accelerating_box(0.05, 2.0);
    eprintln!(
        "on a box at 2 m/s² for 1 s: slip {:.2} mm at μ 0.6, {:.1} mm at μ 0.05",
        grip * 1e3,
        slide * 1e3
    );
    assert!(grip.abs() < 0.01, "slipped {grip} m at friction 0.6");
    assert!(slide > 0.05, "slipped only {slide} m at friction 0.05");
}
