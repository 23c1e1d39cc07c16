//! A fuzzer over the whole path a message takes: bytes → decode →
//! validate → apply, on a live session over a real WebSocket. Messages are
//! every command with hostile values (NaN, ±∞, subnormals, extremes, ids
//! that exist and ids that do not, odd strings), and valid messages with
//! bytes overwritten or cut. After each batch the session must still
//! answer; at the end no session has failed and the server is healthy.
//! Bounded: a fixed seed and case count (about 15 s here).

use anyhow::ensure;
use proptest::prelude::*;
use proptest::test_runner::{Config as RunConfig, RngAlgorithm, TestRng, TestRunner};
use prost::Message;
use twill_client::Client;
use twill_e2e::{config, editor, start};

use super::*;

/// Floats that break code which assumes finite, normal, modest values.
fn hostile_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(f32::MIN_POSITIVE / 4.0),
        Just(-f32::MIN_POSITIVE / 4.0),
        Just(-0.0f32),
        Just(0.0f32),
        Just(f32::MAX),
        Just(f32::MIN),
        Just(1e30f32),
        -2.0f32..2.0,
        any::<f32>(),
    ]
}

fn v3() -> impl Strategy<Value = Option<pb::Vec3>> {
    prop::option::weighted(
        0.9,
        (hostile_f32(), hostile_f32(), hostile_f32()).prop_map(|(x, y, z)| pb::Vec3 { x, y, z }),
    )
}

fn quat() -> impl Strategy<Value = Option<pb::Quat>> {
    prop::option::of(
        (hostile_f32(), hostile_f32(), hostile_f32(), hostile_f32())
            .prop_map(|(x, y, z, w)| pb::Quat { x, y, z, w }),
    )
}

/// Ids: mostly ones that may exist (small), sometimes any.
fn id() -> impl Strategy<Value = u32> {
    prop_oneof![4 => 0u32..6, 1 => any::<u32>()]
}

fn index() -> impl Strategy<Value = u32> {
    prop_oneof![4 => 0u32..40, 1 => any::<u32>()]
}

fn links() -> impl Strategy<Value = Option<pb::Links>> {
    prop::option::of(
        (
            prop::collection::vec(index(), 0..8),
            prop::collection::vec(index(), 0..8),
        )
            .prop_map(|(weft, warp)| pb::Links {
                weft,
                warp,
                seam: vec![],
            }),
    )
}

fn collider() -> impl Strategy<Value = Option<pb::Collider>> {
    use pb::collider::Shape;
    let shape = prop_oneof![
        (v3(), v3()).prop_map(|(point, normal)| Shape::Plane(pb::Plane { point, normal })),
        (v3(), hostile_f32())
            .prop_map(|(center, radius)| Shape::Sphere(pb::Sphere { center, radius })),
        (v3(), v3(), hostile_f32()).prop_map(|(a, b, radius)| Shape::Capsule(pb::Capsule {
            a,
            b,
            radius
        })),
        (v3(), v3(), quat()).prop_map(|(center, half_extents, rotation)| Shape::Box(pb::Box {
            center,
            half_extents,
            rotation
        })),
    ];
    prop::option::of(
        (prop::option::of(shape), hostile_f32(), hostile_f32()).prop_map(
            |(shape, thickness_m, friction)| pb::Collider {
                shape,
                thickness_m,
                friction,
            },
        ),
    )
}

fn weave() -> impl Strategy<Value = Option<pb::Weave>> {
    let text = prop_oneof![
        Just(String::new()),
        Just("[WIF]\nVersion=1.1\n[WEAVING]\nShafts=2\nTreadles=2\n".to_owned()),
        "[ -~\n]{0,200}",
        "[x.#\n]{0,120}",
    ];
    prop::option::of(
        (
            0i32..8,
            0u32..12,
            0u32..12,
            0i32..4,
            0u32..20,
            0u32..20,
            text.clone(),
            text,
            prop::option::of(
                (
                    0u32..10,
                    0u32..10,
                    prop::collection::vec(any::<u8>(), 0..100),
                )
                    .prop_map(|(ends, picks, warp_up)| pb::Draft {
                        ends,
                        picks,
                        warp_up,
                        ..Default::default()
                    }),
            ),
        )
            .prop_map(
                |(kind, over, under, direction, shafts, basket, wif, ascii, custom)| pb::Weave {
                    kind,
                    over,
                    under,
                    direction,
                    shafts,
                    r#move: over,
                    basket_size: basket,
                    custom,
                    wif,
                    ascii,
                },
            ),
    )
}

fn create_command() -> impl Strategy<Value = Command> {
    (
        "[a-z ]{0,8}",
        0u32..40,
        0u32..40,
        prop_oneof![
            Just("cotton-plain".to_owned()),
            Just("silk-satin".to_owned()),
            "[a-z-]{0,12}"
        ],
        weave(),
        hostile_f32(),
        prop::option::of(
            (0i32..6, v3(), quat()).prop_map(|(kind, origin, rotation)| pb::Placement {
                kind,
                origin,
                rotation,
            }),
        ),
        0i32..4,
        0i32..6,
        // An outline: none, a triangle, or hostile values.
        prop_oneof![
            Just(Vec::new()),
            Just(vec![0.0, 0.0, 0.05, 0.0, 0.0, 0.05]),
            prop::collection::vec(hostile_f32(), 0..9),
        ],
    )
        .prop_map(
            |(name, m, n, preset, weave, spacing_m, placement, model, pin_edge, outline)| {
                Command::CreateFabric(pb::CreateFabric {
                    name,
                    warp_count: m,
                    weft_count: n,
                    preset,
                    weave,
                    material: None,
                    spacing_m,
                    placement,
                    model,
                    pin_edge,
                    contact: None,
                    outline,
                })
            },
        )
}

fn wind_command() -> impl Strategy<Value = Command> {
    (
        v3(),
        hostile_f32(),
        hostile_f32(),
        hostile_f32(),
        hostile_f32(),
    )
        .prop_map(
            |(velocity, gust_amplitude, gust_frequency_hz, turbulence, turbulence_scale_m)| {
                Command::SetWind(pb::SetWind {
                    wind: Some(pb::Wind {
                        velocity,
                        gust_amplitude,
                        gust_frequency_hz,
                        turbulence,
                        turbulence_scale_m,
                    }),
                })
            },
        )
}

fn pin_command() -> impl Strategy<Value = Command> {
    (id(), index(), index(), 0i32..5, v3(), 0i32..6).prop_map(
        |(fabric_id, s, t, which, target, edge)| {
            Command::Pin(pb::Pin {
                fabric_id,
                s,
                t,
                which,
                target,
                edge,
            })
        },
    )
}

fn cut_command() -> impl Strategy<Value = Command> {
    (id(), prop::collection::vec(v3(), 0..12), v3()).prop_map(|(fabric_id, points, direction)| {
        Command::Tear(pb::Tear {
            fabric_id,
            how: Some(pb::tear::How::Cut(pb::Cut {
                points: points.into_iter().map(|p| p.unwrap_or_default()).collect(),
                direction,
            })),
        })
    })
}

fn region_command() -> impl Strategy<Value = Command> {
    (
        id(),
        index(),
        index(),
        0u32..6,
        0u32..6,
        prop::collection::vec(any::<u8>(), 0..40),
    )
        .prop_map(|(fabric_id, s0, t0, width, height, warp_up)| {
            Command::EditWeave(pb::EditWeave {
                fabric_id,
                edit: Some(pb::edit_weave::Edit::Region(pb::DraftRegion {
                    s0,
                    t0,
                    width,
                    height,
                    warp_up,
                })),
            })
        })
}

fn subscribe_command() -> impl Strategy<Value = Command> {
    (
        prop::collection::vec(id(), 0..4),
        hostile_f32(),
        0i32..4,
        prop::option::of(
            (
                0u32..300,
                hostile_f32(),
                hostile_f32(),
                0u32..100_000,
                any::<bool>(),
            )
                .prop_map(|(patch, d_micro, d_meso, vertex_budget, ribbons)| {
                    pb::GeometryOptions {
                        patch,
                        d_micro,
                        d_meso,
                        vertex_budget,
                        ribbons,
                    }
                }),
        ),
        any::<bool>(),
    )
        .prop_map(|(fabric_ids, rate_hz, kind, geometry, fit_map)| {
            Command::Subscribe(pb::Subscribe {
                fabric_ids,
                rate_hz,
                kind,
                geometry,
                fit_map,
            })
        })
}

fn rerun_command() -> impl Strategy<Value = Command> {
    (
        0u32..3,
        "[a-z./]{0,12}",
        any::<u32>(),
        0i32..5,
        any::<u32>(),
    )
        .prop_map(|(which, text, port, scale, every)| {
            use pb::attach_rerun::Target;
            let target = match which {
                0 => Target::ConnectUrl(text),
                1 => Target::ServePort(port),
                _ => Target::SaveFile(text),
            };
            Command::AttachRerun(pb::AttachRerun {
                target: Some(target),
                scale,
                every,
                ..Default::default()
            })
        })
}

/// Every command, its fields drawn from the hostile strategies.
fn command() -> impl Strategy<Value = Command> {
    prop_oneof![
        create_command(),
        id().prop_map(|fabric_id| Command::RemoveFabric(pb::RemoveFabric { fabric_id })),
        wind_command(),
        pin_command(),
        (id(), id(), v3()).prop_map(|(fabric_id, pin_id, target)| Command::MovePin(pb::MovePin {
            fabric_id,
            pin_id,
            target
        })),
        (id(), prop::collection::vec(id(), 0..4))
            .prop_map(|(fabric_id, pin_ids)| Command::Unpin(pb::Unpin { fabric_id, pin_ids })),
        cut_command(),
        (id(), links()).prop_map(|(fabric_id, l)| Command::Tear(pb::Tear {
            fabric_id,
            how: l.map(pb::tear::How::Links)
        })),
        (id(), links()).prop_map(|(fabric_id, links)| Command::Mend(pb::Mend { fabric_id, links })),
        (id(), weave()).prop_map(|(fabric_id, w)| Command::EditWeave(pb::EditWeave {
            fabric_id,
            edit: w.map(pb::edit_weave::Edit::Weave)
        })),
        region_command(),
        collider().prop_map(|collider| Command::AddCollider(pb::AddCollider { collider })),
        (id(), collider()).prop_map(|(collider_id, collider)| Command::MoveCollider(
            pb::MoveCollider {
                collider_id,
                collider
            }
        )),
        id().prop_map(|collider_id| Command::RemoveCollider(pb::RemoveCollider { collider_id })),
        id().prop_map(|fabric_id| Command::Reset(pb::Reset { fabric_id })),
        Just(Command::Pause(pb::Pause {})),
        Just(Command::Resume(pb::Resume {})),
        (0u32..200).prop_map(|ticks| Command::Step(pb::Step { ticks })),
        // Slow valid rates are lifted: at 1 Hz every probe would wait a
        // second for its tick, and the run would be mostly waiting.
        hostile_f32().prop_map(|r| Command::SetTickRate(pb::SetTickRate {
            rate_hz: if (0.5..30.0).contains(&r) {
                r + 30.0
            } else {
                r
            }
        })),
        (v3(), v3(), hostile_f32()).prop_map(|(eye, target, fov_y_rad)| Command::Camera(
            pb::Camera {
                eye,
                target,
                fov_y_rad
            }
        )),
        subscribe_command(),
        prop::collection::vec(id(), 0..4)
            .prop_map(|fabric_ids| Command::Unsubscribe(pb::Unsubscribe { fabric_ids })),
        rerun_command(),
        Just(Command::DetachRerun(pb::DetachRerun {})),
        (
            id(),
            any::<bool>(),
            any::<bool>(),
            hostile_f32(),
            prop::option::of(hostile_f32())
        )
            .prop_map(
                |(fabric_id, enabled, self_contact, thickness_m, friction)| {
                    Command::SetContact(pb::SetContact {
                        fabric_id,
                        contact: Some(pb::ContactSettings {
                            enabled,
                            self_contact,
                            thickness_m,
                            friction,
                        }),
                    })
                }
            ),
        "[a-z.]{0,8}".prop_map(|name| Command::RemoveBody(pb::RemoveBody { name })),
    ]
}

/// A message as bytes: whole, or with bytes overwritten and its tail cut.
fn message() -> impl Strategy<Value = Vec<u8>> {
    let whole = (any::<u32>(), prop::option::weighted(0.95, command()))
        .prop_map(|(seq, command)| pb::ClientMessage { seq, command }.encode_to_vec())
        .boxed();
    prop_oneof![
        3 => whole.clone(),
        1 => (whole, prop::collection::vec((any::<usize>(), any::<u8>()), 1..6), any::<usize>())
            .prop_map(|(mut bytes, edits, cut)| {
                if !bytes.is_empty() {
                    for (at, b) in edits {
                        let i = at % bytes.len();
                        bytes[i] = b;
                    }
                    bytes.truncate(1 + cut % bytes.len());
                }
                bytes
            }),
        1 => prop::collection::vec(any::<u8>(), 0..64),
    ]
}

/// The session answers a command on this connection (or a new one, if
/// the fuzz got this one closed, e.g. by the refusal limit). A fuzzed
/// message may carry the very seq the probe gets next, and its late Error
/// then reads as the probe's answer: a refusal counts only when three
/// probes in a row (three seqs) are refused.
async fn still_answers(client: &mut Option<Client>, url: &str) -> Result<()> {
    let mut refused = Vec::new();
    for _ in 0..4 {
        if client.is_none() {
            *client = Some(Client::connect(url).await?);
        }
        let c = client.as_mut().expect("connected above");
        let probe = Command::Camera(pb::Camera {
            eye: cmd::v3(0.0, 1.0, 2.0),
            target: cmd::v3(0.0, 1.0, 0.0),
            fov_y_rad: 0.8,
        });
        match tokio::time::timeout(Duration::from_secs(10), c.request(probe)).await {
            Ok(Ok(Ok(_))) => return Ok(()),
            Ok(Ok(Err(e))) => {
                refused.push(e);
                if refused.len() == 3 {
                    bail!("the probe was refused three times: {refused:?}");
                }
            }
            // Closed by the server (too many refusals): reconnect.
            Ok(Err(_)) => *client = None,
            Err(_) => bail!("the session did not answer within 10 s"),
        }
    }
    bail!("the session did not answer on a new connection")
}

#[test]
fn fuzzed_messages_never_stop_the_session() -> Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let mut config = config();
    // Few fabrics, so that what the fuzz creates stays cheap to tick.
    config.limits.max_fabrics_per_session = 4;
    config.limits.max_particles_per_session = 4 * 2 * 40 * 40;
    let server = rt.block_on(start(config))?;
    let url = twill_e2e::url(&server, twill_e2e::EDITOR, "fuzz");
    let client = std::cell::RefCell::new(Some(rt.block_on(editor(&server, "fuzz"))?));
    let mut runner = TestRunner::new_with_rng(
        RunConfig {
            cases: 400,
            failure_persistence: None,
            ..RunConfig::default()
        },
        TestRng::deterministic_rng(RngAlgorithm::ChaCha),
    );
    let sent = std::cell::Cell::new(0usize);
    let outcome = runner.run(&prop::collection::vec(message(), 1..8), |batch| {
        let mut client = client.borrow_mut();
        rt.block_on(async {
            for bytes in &batch {
                if let Some(c) = client.as_mut()
                    && c.send_raw(bytes.clone()).await.is_err()
                {
                    *client = None;
                }
                sent.set(sent.get() + 1);
            }
            still_answers(&mut client, &url).await
        })
        .map_err(|e| TestCaseError::fail(format!("{e:#}")))
    });
    if let Err(e) = outcome {
        bail!("after {} fuzzed messages: {e}", sent.get());
    }
    let m = server.metrics();
    let failures = m
        .lines()
        .find_map(|l| l.strip_prefix("twill_session_failures_total "))
        .unwrap_or("?");
    eprintln!(
        "{} fuzzed messages; session failures {failures}",
        sent.get()
    );
    ensure!(failures == "0", "a session failed:\n{m}");
    rt.block_on(async {
        let mut fresh = editor(&server, "after").await?;
        fresh.ok(Command::Resume(pb::Resume {})).await?;
        server.shutdown().await
    })
}
