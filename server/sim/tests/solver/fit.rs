//! Fit maps (issue 22): a seamed tube of circumference C sewn onto a rigid
//! cylinder of 1.10·C (its pair midpoints' circle) reads a hoop strain of
//! 10 ± 1 % and a contact pressure within 10 % of T/r, T the tension the
//! fabric lab's strip tensile test measures at that strain.

use glam::Vec3;
use twill_sim::lab::{Case, Direction, LabTest};
use twill_sim::pattern::parse_pattern;
use twill_sim::*;

/// Two panels of `half_c` × `height` (cm) either side of the y axis,
/// `apart` cm from it, sewn at both sides: a tube of circumference 2·half_c.
fn tube(half_c: f64, height: f64, apart: f64) -> twill_sim::pattern::Pattern {
    let panel = |z: f64, ry: f64| {
        serde_json::json!({
            "vertices": [[-half_c / 2.0, 0], [half_c / 2.0, 0], [half_c / 2.0, height], [-half_c / 2.0, height]],
            "edges": [{"endpoints": [0, 1]}, {"endpoints": [1, 2]}, {"endpoints": [2, 3]}, {"endpoints": [3, 0]}],
            "translation": [0, 90, z],
            "rotation": [0, ry, 0]
        })
    };
    let text = serde_json::json!({
        "pattern": {
            "panels": {"front": panel(apart, 0.0), "back": panel(-apart, 180.0)},
            "panel_order": ["front", "back"],
            "stitches": [
                [{"panel": "front", "edge": 1}, {"panel": "back", "edge": 3}],
                [{"panel": "back", "edge": 1}, {"panel": "front", "edge": 3}]
            ]
        },
        "properties": {"units_in_meter": 100}
    });
    parse_pattern(&text.to_string()).unwrap()
}

#[test]
fn a_tube_on_a_wider_cylinder_reads_its_hoop_strain_and_pressure() {
    let spacing = 0.01;
    let cotton = preset("cotton-plain").unwrap();
    let c = 0.60f32;
    let spec = tube(30.0, 20.0, 15.0).garment(&cotton, spacing).unwrap();
    let params = SimParams {
        gravity: Vec3::ZERO,
        // Garments run 2 iterations (the hoop then reads 4.2 %: most of the
        // stretch stays in the stitches and the links beside them); 32
        // solve the tube's tension through.
        iterations: 32,
        ..SimParams::faithful()
    };
    let mut solver = CpuSolver::new(spec.clone(), Model::Pair, params).unwrap();
    // The midpoints ride the collider's thickness plus a yarn diameter
    // off its surface: their circle is the one 10 % wider than the tube.
    let thickness = 1e-3;
    let r_mid = 1.10 * c / std::f32::consts::TAU;
    let radius = r_mid - thickness - spec.yarn_diameter_m;
    let mut cylinder = Collider::new(Shape::Capsule {
        a: Vec3::new(0.0, 0.5, 0.0),
        b: Vec3::new(0.0, 1.5, 0.0),
        radius,
    });
    cylinder.thickness_m = thickness;
    cylinder.friction = 0.0;
    let scene = Scene {
        colliders: vec![cylinder],
        ..Scene::default()
    };
    let ticks = (3.0 * params.rate_hz) as usize;
    for _ in 0..ticks {
        let r = solver.tick(&scene);
        assert!(!r.restored && r.torn.is_empty(), "tick {}: {r:?}", r.tick);
    }
    let fit = solver.fit_map(&scene).unwrap();
    let m = fit.m;
    let absent = solver.absent_points().to_vec();
    let sewn: std::collections::BTreeSet<u32> = (solver.connectivity().seam_ends().iter())
        .flatten()
        .copied()
        .collect();
    // The body of the tube: away from its top and bottom rows and from
    // the points next to a seam.
    let inner: Vec<usize> = (0..fit.m * fit.n)
        .filter(|&i| {
            let (s, t) = (i % m, i / m);
            !absent[i]
                && (3..=17).contains(&t)
                && (0..m).all(|k| !sewn.contains(&((t * m + k) as u32)) || s.abs_diff(k) > 2)
        })
        .collect();
    let mean = |v: &[f32]| inner.iter().map(|&i| v[i]).sum::<f32>() / inner.len() as f32;
    let hoop = mean(&fit.strain_weft);
    let pressure = mean(&fit.pressure_pa);
    let gap = inner
        .iter()
        .map(|&i| fit.gap_m[i])
        .fold(0.0f32, |a, g| a.max(g.abs()));
    // T at that strain from the lab's strip tensile curve (weft, faithful).
    let case = Case {
        preset: &cotton,
        direction: Direction::Weft,
        spacing_m: spacing,
        model: Model::Pair,
        method: Method::Faithful,
    };
    let make = |spec, model, params| -> SpecResult<Box<dyn Solver>> {
        Ok(Box::new(CpuSolver::new(spec, model, params)?))
    };
    let lab = twill_sim::lab::run(LabTest::Tensile, &case, &make).unwrap();
    let tension = lab
        .curve
        .windows(2)
        .find(|w| w[0][0] <= hoop && hoop <= w[1][0])
        .map(|w| w[0][1] + (hoop - w[0][0]) / (w[1][0] - w[0][0]) * (w[1][1] - w[0][1]))
        .expect("the lab's curve reaches the hoop strain");
    let expected = tension / r_mid;
    eprintln!(
        "tube on a cylinder 1.10× wider: hoop strain {:.2} % over {} points, warp {:.2} %; pressure {:.0} Pa against T/r = {:.0} N/m / {:.4} m = {:.0} Pa ({:.1} %); |gap| ≤ {:.2} mm",
        100.0 * hoop,
        inner.len(),
        100.0 * mean(&fit.strain_warp),
        pressure,
        tension,
        r_mid,
        expected,
        100.0 * (pressure / expected - 1.0),
        1e3 * gap
    );
    assert!(gap <= 1e-3, "the tube stands {gap} m off the cylinder");
    assert!((hoop - 0.10).abs() <= 0.01, "hoop strain {hoop}");
    assert!(
        (pressure / expected - 1.0).abs() <= 0.10,
        "pressure {pressure} Pa against {expected}"
    );
    let along = mean(&fit.strain_warp).abs();
    assert!(along < 0.005, "stretched along by {along}");
    assert!(
        solver
            .connectivity()
            .broken()
            .iter()
            .all(|l| l.dir != LinkDir::Seam)
    );
}
