//! The API's unit tests: validation of every command, and a property test over messages.

use super::*;
use pb::client_message::Command as Pb;
use proptest::prelude::*;

fn msg(command: Pb) -> pb::ClientMessage {
    pb::ClientMessage {
        seq: 1,
        command: Some(command),
    }
}

#[test]
fn unknown_enum_values_are_refused_by_name() {
    let e = validate(&msg(Pb::Pin(pb::Pin {
        fabric_id: 1,
        which: 99,
        ..Default::default()
    })))
    .unwrap_err();
    assert_eq!(
        (e.code, e.field.as_str()),
        (ErrorCode::InvalidArgument, "pin.which")
    );
    let e = validate(&msg(Pb::CreateFabric(pb::CreateFabric {
        warp_count: 8,
        weft_count: 8,
        model: 7,
        ..Default::default()
    })))
    .unwrap_err();
    assert_eq!(e.field, "create_fabric.model");
}

#[test]
fn non_finite_numbers_are_refused_by_name() {
    let nan = Some(pb::Vec3 {
        x: f32::NAN,
        y: 0.0,
        z: 0.0,
    });
    let e = validate(&msg(Pb::MovePin(pb::MovePin {
        fabric_id: 1,
        pin_id: 1,
        target: nan,
    })))
    .unwrap_err();
    assert_eq!(
        (e.code, e.field.as_str()),
        (ErrorCode::InvalidArgument, "move_pin.target")
    );
    let inf = pb::Wind {
        velocity: Some(pb::Vec3 {
            x: f32::INFINITY,
            y: 0.0,
            z: 0.0,
        }),
        ..Default::default()
    };
    let e = validate(&msg(Pb::SetWind(pb::SetWind { wind: Some(inf) }))).unwrap_err();
    assert_eq!(e.field, "set_wind.wind.velocity");
    let e = validate(&msg(Pb::SetTickRate(pb::SetTickRate { rate_hz: 0.5 }))).unwrap_err();
    assert_eq!(
        (e.code, e.field.as_str()),
        (ErrorCode::OutOfRange, "set_tick_rate.rate_hz")
    );
}

#[test]
fn a_fabric_needs_a_known_preset_and_a_valid_size() {
    let e = validate(&msg(Pb::CreateFabric(pb::CreateFabric {
        warp_count: 2,
        weft_count: 8,
        ..Default::default()
    })))
    .unwrap_err();
    assert_eq!(e.field, "create_fabric.warp_count");
    let e = validate(&msg(Pb::CreateFabric(pb::CreateFabric {
        warp_count: 8,
        weft_count: 8,
        preset: "tweed".into(),
        ..Default::default()
    })))
    .unwrap_err();
    assert!(e.message.contains("denim-twill"), "{e}");
    let ok = validate(&msg(Pb::CreateFabric(pb::CreateFabric {
        warp_count: 8,
        weft_count: 8,
        weave: Some(pb::Weave {
            kind: pb::WeaveKind::Twill as i32,
            over: 2,
            under: 1,
            ..Default::default()
        }),
        ..Default::default()
    })))
    .unwrap();
    let Command::CreateFabric(c) = ok else {
        panic!()
    };
    assert_eq!(c.spec.draft.ends(), 3);
}

#[test]
fn malformed_bytes_are_malformed() {
    assert_eq!(
        decode(&[0xff, 0xff, 0xff]).unwrap_err().code,
        ErrorCode::Malformed
    );
}

proptest! {
    // Whatever bytes arrive, decoding and validation answer without
    // panicking, and every refusal carries a message.
    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        match decode(&bytes) {
            Ok(m) => { if let Err(e) = validate(&m) { prop_assert!(!e.message.is_empty()); } }
            Err(e) => prop_assert_eq!(e.code, ErrorCode::Malformed),
        }
    }

    // Well-formed messages with arbitrary field values: validation either
    // accepts or names a field.
    #[test]
    fn arbitrary_commands_validate_or_name_a_field(
        which in any::<i32>(), s in any::<u32>(), x in any::<f32>(), y in any::<f32>(), rate in any::<f32>(), ticks in any::<u32>(), kind in any::<i32>(), n in any::<u32>(),
    ) {
        let cmds = [
            Pb::Pin(pb::Pin { fabric_id: 1, s, t: s, which, target: Some(pb::Vec3 { x, y, z: 0.0 }), edge: which }),
            Pb::SetTickRate(pb::SetTickRate { rate_hz: rate }),
            Pb::Step(pb::Step { ticks }),
            Pb::CreateFabric(pb::CreateFabric { warp_count: n % 5000, weft_count: s % 5000, spacing_m: x, weave: Some(pb::Weave { kind, over: ticks % 70, under: s % 70, shafts: n % 70, r#move: ticks % 70, basket_size: n % 40, ..Default::default() }), ..Default::default() }),
            Pb::AddCollider(pb::AddCollider { collider: Some(pb::Collider { shape: Some(pb::collider::Shape::Sphere(pb::Sphere { center: Some(pb::Vec3 { x, y, z: x }), radius: y })), thickness_m: rate, friction: x }) }),
            Pb::Camera(pb::Camera { eye: Some(pb::Vec3 { x, y, z: 1.0 }), target: None, fov_y_rad: rate }),
        ];
        for c in cmds {
            let m = msg(c);
            let bytes = m.encode_to_vec();
            let back = decode(&bytes).unwrap();
            prop_assert_eq!(&back, &m);
            if let Err(e) = validate(&back) {
                prop_assert!(!e.field.is_empty(), "{}", e);
                prop_assert!(!e.message.is_empty());
            }
        }
    }
}
