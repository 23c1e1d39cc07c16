//! Tearing and cuts: direction by direction, exactly the links a cut crosses, the pieces it implies, no force across a tear.

use glam::Vec3;
use twill_sim::*;

use super::*;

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
        max_work: None,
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
                let ((s0, t0), (s1, t1)) = Connectivity::new(20, 16).ends(link);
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
            max_work: None,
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
