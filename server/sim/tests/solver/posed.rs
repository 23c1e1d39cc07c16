//! A posed body (issue 21): the mannequin, skinned, raises its left arm
//! 90° in 1 s under a draped cotton square; in no tick is a weave point
//! deeper than 2 mm inside the posed mesh, by parry3d's exact distance on
//! a BVH built afresh from each tick's pose (not the solver's nearest-
//! triangle planes), and by trimesh on the last.

use std::sync::Arc;

use glam::{Quat, Vec3};
use parry3d::query::PointQuery;
use parry3d::shape::{TriMesh, TriMeshFlags};
use twill_sim::body::{PoseMotion, mannequin};
use twill_sim::*;

use super::bodies::{mannequin_body, square_over_the_mannequin, trimesh_deepest};
use super::midpoints;

/// The deepest of `points` inside the mesh posed at `positions`, m.
fn deepest_inside(positions: &[Vec3], triangles: &[[u32; 3]], points: &[Vec3]) -> f32 {
    let v = |p: Vec3| parry3d::math::Vector::from_array(p.to_array());
    let mesh = TriMesh::with_flags(
        positions.iter().map(|&p| v(p)).collect(),
        triangles.to_vec(),
        TriMeshFlags::ORIENTED,
    )
    .unwrap();
    points
        .iter()
        .map(|&p| {
            let proj = mesh.project_local_point(v(p), false);
            if proj.is_inside {
                (Vec3::from_array(proj.point.to_array()) - p).length()
            } else {
                0.0
            }
        })
        .fold(0.0, f32::max)
}

#[test]
fn a_draped_square_stays_out_of_an_arm_raised_90_degrees() {
    let body = mannequin_body();
    let skin = mannequin::skin(body.mesh()).unwrap();
    let triangles = &body.mesh().triangles;
    let arm = skin.joint("upper_arm.L").unwrap();
    let spec = square_over_the_mannequin();
    let params = SimParams::faithful();
    let mut solver = CpuSolver::new(spec, Model::Pair, params).unwrap();
    let collider = Collider::new(Shape::Mesh {
        body: body.clone(),
        translation: Vec3::ZERO,
        rotation: Quat::IDENTITY,
    });
    // The arm's angle (about +z, which lifts the left arm out to the side)
    // at time t of the raise: 0 to 90° over 1 s, easing in and out.
    let angle = |t: f32| {
        let s = t.clamp(0.0, 1.0);
        std::f32::consts::FRAC_PI_2 * s * s * (3.0 - 2.0 * s)
    };
    let pose_at =
        |t: f32| -> Arc<[Vec3]> { skin.pose(&[(arm, Quat::from_rotation_z(angle(t)))]).into() };
    let rest = pose_at(0.0);
    let mut scene = Scene {
        colliders: vec![collider],
        poses: vec![Some(PoseMotion::still(rest.clone()))],
        ..Scene::default()
    };
    // Settle 2 s on the still (posed at rest) body.
    let dt = params.tick_s();
    for _ in 0..(2.0 / dt).round() as usize {
        assert!(!solver.tick(&scene).restored, "rolled back while settling");
    }
    let settled = deepest_inside(&rest, triangles, &midpoints(&solver));
    // Raise the arm over 1 s, checking every tick's pose.
    let (mut from, mut deepest, mut worst_tick) = (rest, 0.0f32, 0);
    let ticks = (1.0 / dt).round() as usize;
    let mut wall = 0.0;
    for k in 1..=ticks {
        let to = pose_at(k as f32 * dt);
        scene.poses = vec![Some(PoseMotion {
            from: from.clone(),
            to: to.clone(),
        })];
        let started = std::time::Instant::now();
        assert!(!solver.tick(&scene).restored, "rolled back at tick {k}");
        wall += started.elapsed().as_secs_f64();
        let d = deepest_inside(&to, triangles, &midpoints(&solver));
        if d > deepest {
            (deepest, worst_tick) = (d, k);
        }
        from = to;
    }
    let points = midpoints(&solver);
    let by_trimesh = trimesh_deepest(&from, triangles, &points);
    // The hand went up by about its distance from the shoulder.
    let hand = (body.mesh().positions.iter())
        .zip(from.iter())
        .map(|(b, p)| p.y - b.y)
        .fold(0.0f32, f32::max);
    let lifted = points.iter().filter(|p| p.x > 0.3 && p.y > 1.2).count();
    eprintln!(
        "arm raised 90° in 1 s under a 128² square: deepest {:.2} mm (parry, every tick; worst at tick {worst_tick}), {:.2} mm at the end by trimesh, {:.2} mm after settling; the hand rose {:.0} cm; {lifted} weave points beyond x 0.3 m above 1.2 m; {:.1} solver ticks/s while posed",
        deepest * 1e3,
        by_trimesh * 1e3,
        settled * 1e3,
        hand * 1e2,
        ticks as f64 / wall
    );
    assert!(
        hand > 0.4,
        "the pose did not raise the arm: the hand rose {hand} m"
    );
    assert!(settled < 1e-3, "{settled} m inside after settling");
    assert!(deepest < 2e-3, "{deepest} m inside at tick {worst_tick}");
    assert!(
        by_trimesh < 2e-3,
        "{by_trimesh} m inside at the end (trimesh)"
    );
    // The cloth on the arm went up with it.
    assert!(
        lifted > 100,
        "only {lifted} weave points were lifted by the arm"
    );
}

/// A 40 cm box with its top at y = 1 m (its rest vertices too), and a
/// weightless 16² cotton square flat 3 cm above it, 1 cm weave points.
fn box_under_a_square() -> (Arc<twill_sim::body::Body>, Arc<[Vec3]>, CpuSolver) {
    let mesh =
        twill_sim::body::BodyMesh::cuboid(Vec3::new(-0.2, 0.6, -0.2), Vec3::new(0.2, 1.0, 0.2))
            .unwrap();
    let body = Arc::new(twill_sim::body::Body::new("box", mesh, 0.02).unwrap());
    let rest: Arc<[Vec3]> = body.mesh().positions.clone().into();
    let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), 16, 16, 0.01)
        .with_placement(Placement::flat(Vec3::new(-0.075, 1.03, 0.075)));
    let params = SimParams {
        gravity: Vec3::ZERO,
        ..SimParams::default()
    };
    (
        body,
        rest,
        CpuSolver::new(spec, Model::Pair, params).unwrap(),
    )
}

/// No weave point of `solver` is more than 1 mm under the box's top
/// raised 6 cm (y = 1.06 m).
fn assert_over_the_raised_top(solver: &CpuSolver) {
    let lowest = midpoints(solver)
        .iter()
        .map(|p| p.y)
        .fold(f32::INFINITY, f32::min);
    assert!(
        lowest > 1.06 - 1e-3,
        "a weave point was left {} mm under the raised top",
        (1.06 - lowest) * 1e3
    );
}

/// A body moved rigidly and posed in the same tick: the box (its pose
/// held) rises 6 cm in one tick through the weightless square 3 cm above
/// it. The nearest-triangle search stands at the end placement, where the
/// square is 3 cm inside; it widens by how far the motion carries each
/// point, so the square is pushed up with the top, not left inside.
#[test]
fn a_body_moved_and_posed_in_one_tick_pushes_what_it_sweeps_through() {
    let (body, rest, mut solver) = box_under_a_square();
    let at = |y: f32| Shape::Mesh {
        body: body.clone(),
        translation: Vec3::Y * y,
        rotation: Quat::IDENTITY,
    };
    let mut scene = Scene {
        colliders: vec![Collider::new(at(0.06))],
        motions: vec![Motion::between(&at(0.0), &at(0.06))],
        poses: vec![Some(PoseMotion::still(rest))],
        ..Scene::default()
    };
    assert!(scene.motions[0].is_some());
    solver.tick(&scene);
    scene.motions = vec![None];
    for _ in 0..5 {
        solver.tick(&scene);
    }
    assert_over_the_raised_top(&solver);
}

/// A pose that jumps (a client posing slower than the tick): a box's top
/// rises 6 cm in one tick through a weightless square hanging 3 cm above
/// it. The surface sweeps past points farther than the usual search from
/// both its poses; the search widens by the jump, so the square is pushed
/// up with the face, not left inside the box.
#[test]
fn a_pose_that_jumps_still_pushes_what_it_sweeps_through() {
    let (body, rest, mut solver) = box_under_a_square();
    let top_up = |dy: f32| -> Arc<[Vec3]> {
        rest.iter()
            .map(|p| if p.y > 0.9 { *p + Vec3::Y * dy } else { *p })
            .collect()
    };
    let mut scene = Scene {
        colliders: vec![Collider::new(Shape::Mesh {
            body: body.clone(),
            translation: Vec3::ZERO,
            rotation: Quat::IDENTITY,
        })],
        poses: vec![Some(PoseMotion {
            from: rest.clone(),
            to: top_up(0.06),
        })],
        ..Scene::default()
    };
    solver.tick(&scene);
    scene.poses = vec![Some(PoseMotion::still(top_up(0.06)))];
    for _ in 0..5 {
        solver.tick(&scene);
    }
    assert_over_the_raised_top(&solver);
}
