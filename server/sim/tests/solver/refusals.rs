//! Bad commands, specs and params: refused with nothing changed, never a panic.

use glam::Vec3;
use twill_sim::*;

use super::*;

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
            direction: None,
            max_work: None,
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
