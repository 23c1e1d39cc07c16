//! Pinned edges and the demo breeze: curtains flutter, hold, and do not tear themselves.

use glam::Vec3;
use twill_sim::*;

use super::*;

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
            motions: Vec::new(),
            poses: Vec::new(),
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
        wind: Wind::demo_breeze(),
        colliders: vec![],
        motions: Vec::new(),
        poses: Vec::new(),
    }
}
