//! The API end to end: the real server on 127.0.0.1:0, real WebSocket
//! clients, every command's ack and effect, events, late join, roles, the
//! handshake, and bad input.

use std::time::Duration;

use anyhow::{Context, Result, bail};
use twill_client::{Body, Client, Command, cmd};
use twill_e2e::*;
use twill_proto::v1 as pb;
use twill_proto::v1::ErrorCode;

/// Runs a test body with a deadline, so a hang fails instead of stalling CI.
async fn within<F: std::future::Future<Output = Result<()>>>(secs: u64, f: F) -> Result<()> {
    match tokio::time::timeout(Duration::from_secs(secs), f).await {
        Ok(r) => r,
        Err(_) => bail!("test timed out after {secs} s"),
    }
}

const M: u32 = 24;

/// A 24×24 hanging cotton curtain, 1 cm weave points, top edge pinned, its
/// top-left corner at (0, 1.5, 0): weave point (s, t) rests at
/// (s·0.01, 1.5 − t·0.01, 0).
fn curtain() -> Command {
    Command::CreateFabric(pb::CreateFabric {
        name: "curtain".into(),
        warp_count: M,
        weft_count: M,
        preset: "cotton-plain".into(),
        spacing_m: 0.01,
        placement: Some(pb::Placement {
            kind: pb::PlacementKind::Hanging as i32,
            origin: cmd::v3(0.0, 1.5, 0.0),
            rotation: None,
        }),
        pin_edge: pb::Edge::Top as i32,
        ..Default::default()
    })
}

fn calm() -> Command {
    Command::SetWind(pb::SetWind {
        wind: Some(pb::Wind::default()),
    })
}

fn code(e: &pb::Error) -> ErrorCode {
    ErrorCode::try_from(e.code).unwrap_or(ErrorCode::Unspecified)
}

/// The ticks of the frames of `fabric` that arrive within `span`.
async fn frame_ticks(c: &mut Client, fabric: u32, span: Duration) -> Result<Vec<u64>> {
    let end = tokio::time::Instant::now() + span;
    let mut ticks = Vec::new();
    while let Ok(m) = tokio::time::timeout_at(end, c.next()).await {
        if let Some(Body::Frame(f)) = m?.body
            && f.fabric_id == fabric
        {
            ticks.push(f.tick);
        }
    }
    Ok(ticks)
}

/// The error answering `seq`, failing on an ack.
async fn refused(c: &mut Client, command: Command) -> Result<pb::Error> {
    match c.request(command).await? {
        Ok(a) => bail!("expected a refusal, got {a:?}"),
        Err(e) => Ok(e),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn welcome_carries_the_demo_session_and_frames_decode() -> Result<()> {
    within(60, async {
        let server = start(config()).await?;
        let mut c = editor(&server, "alice").await?;
        let w = c.welcome.clone();
        assert_eq!(w.session, "demo");
        assert_eq!(w.role, pb::Role::Editor as i32);
        assert_eq!(w.tick_rate_hz, 60.0);
        assert_eq!(w.fabrics.len(), 1, "the demo fabric");
        let f = &w.fabrics[0];
        assert_eq!(
            (f.warp_count, f.weft_count, f.particles_per_point),
            (16, 16, 2)
        );
        assert_eq!(f.pins.len(), 16, "the top edge is pinned");
        assert!(
            w.wind
                .as_ref()
                .and_then(|w| w.velocity)
                .is_some_and(|v| v.z > 1.0),
            "the demo breeze"
        );
        assert!(w.clients.iter().any(|c| c.name == "alice"));
        let id = f.fabric_id;
        c.ok(cmd::subscribe_all(0.0)).await?;
        let t0 = c.next_frame(id).await?;
        let t1 = c.frame_at(id, t0 + 10).await?;
        assert!(t1 >= t0 + 10);
        let v = &c.fabrics[&id];
        assert_eq!(v.positions.len(), 2 * 16 * 16);
        // Top edge pinned at y = 1.5; the rest hangs below it.
        let top = v.point(8, 0).unwrap();
        assert!((top[1] - 1.5).abs() < 1e-3, "top {top:?}");
        assert!(
            dist(top, v.point(8, 15).unwrap()) > 0.05,
            "the rest hangs below the top edge"
        );
        server.shutdown().await
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pins_hold_move_and_release() -> Result<()> {
    within(90, async {
        let server = start(config()).await?;
        let mut c = editor(&server, "alice").await?;
        c.ok(calm()).await?;
        let ack = c.ok(curtain()).await?;
        let id = ack.outcome.as_ref().unwrap().fabric_id;
        assert!(ack.tick > 0);
        assert_eq!(c.fabrics[&id].info.pins.len(), M as usize);
        c.ok(Command::Subscribe(pb::Subscribe {
            fabric_ids: vec![id],
            rate_hz: 60.0,
            ..Default::default()
        }))
        .await?;

        let target = [-0.05, 1.35, 0.05];
        let ack = c
            .ok(cmd::pin(
                id,
                0,
                M - 1,
                cmd::v3(target[0], target[1], target[2]),
            ))
            .await?;
        let pin = ack.outcome.unwrap().pin_ids[0];
        c.frame_at(id, ack.tick + 30).await?;
        let p = c.fabrics[&id].point(0, M - 1).unwrap();
        assert!(
            dist(p, target) < 2e-3,
            "the pinned corner is at {p:?}, not {target:?}"
        );
        let frame = c.fabrics[&id].last_frame.clone().unwrap();
        assert!(
            frame
                .pins
                .iter()
                .any(|ps| ps.pin_id == pin && ps.s == 0 && ps.t == M - 1)
        );

        // A drag: the corner follows the pin.
        let moved = [0.02, 1.3, 0.08];
        let ack = c
            .ok(Command::MovePin(pb::MovePin {
                fabric_id: id,
                pin_id: pin,
                target: cmd::v3(moved[0], moved[1], moved[2]),
            }))
            .await?;
        c.frame_at(id, ack.tick + 30).await?;
        let p = c.fabrics[&id].point(0, M - 1).unwrap();
        assert!(
            dist(p, moved) < 2e-3,
            "the dragged corner is at {p:?}, not {moved:?}"
        );

        // Released, it falls back below the pin.
        let ack = c
            .ok(Command::Unpin(pb::Unpin {
                fabric_id: id,
                pin_ids: vec![pin],
            }))
            .await?;
        c.frame_at(id, ack.tick + 60).await?;
        let v = &c.fabrics[&id];
        assert!(
            v.last_frame
                .as_ref()
                .unwrap()
                .pins
                .iter()
                .all(|ps| ps.pin_id != pin)
        );
        assert!(
            v.point(0, M - 1).unwrap()[1] < 1.29,
            "the released corner fell"
        );
        let e = refused(
            &mut c,
            Command::Unpin(pb::Unpin {
                fabric_id: id,
                pin_ids: vec![pin],
            }),
        )
        .await?;
        assert_eq!(
            (code(&e), e.field.as_str()),
            (ErrorCode::NotFound, "unpin.pin_ids")
        );
        server.shutdown().await
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cut_tears_links_separates_the_fabric_and_reset_restores_it() -> Result<()> {
    cut_and_reset(config()).await
}

/// The same session on the GPU backend (Mesa's software Vulkan driver here
/// and in CI): fabrics created, streamed, cut, torn, mended and reset on the
/// GPU. Skips, saying why, only where Vulkan has no adapter at all and
/// `TWILL_REQUIRE_GPU` is unset.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cut_tears_links_and_reset_restores_it_on_the_gpu_backend() -> Result<()> {
    let mut c = config();
    c.backend = twill_server::backend::BackendKind::Gpu;
    if let Err(e) = twill_server::backend::Backend::select(c.backend) {
        if std::env::var_os("TWILL_REQUIRE_GPU").is_none() && e.to_string().contains("reports none")
        {
            eprintln!("skipped: {e}");
            return Ok(());
        }
        return Err(e);
    }
    cut_and_reset(c).await
}

async fn cut_and_reset(config: twill_server::config::Config) -> Result<()> {
    within(120, async {
        let server = start(config).await?;
        let mut c = editor(&server, "alice").await?;
        c.ok(calm()).await?;
        let id = c.ok(curtain()).await?.outcome.unwrap().fabric_id;
        c.ok(Command::Subscribe(pb::Subscribe {
            fabric_ids: vec![id],
            rate_hz: 0.0,
            ..Default::default()
        }))
        .await?;
        c.next_frame(id).await?;
        // A horizontal stroke between rows t = 11 and t = 12, across the width.
        let y = 1.5 - 0.115;
        let ack = c
            .ok(cmd::cut(id, &[[-0.05, y, 0.0], [0.3, y, 0.0]]))
            .await?;
        let torn = ack.outcome.unwrap().torn.unwrap();
        let want: Vec<u32> = (0..M).map(|s| 11 * M + s).collect();
        let mut got = torn.warp.clone();
        got.sort();
        assert_eq!(got, want, "every warp link between rows 11 and 12");
        assert!(torn.weft.is_empty());
        // The tear edits reach this client too, and its torn set follows them.
        c.frame_at(id, ack.tick + 30).await?;
        let v = &c.fabrics[&id];
        assert_eq!(v.torn_warp.iter().copied().collect::<Vec<_>>(), want);
        // Half a second later the lower half has fallen away.
        let gap = dist(v.point(12, 11).unwrap(), v.point(12, 12).unwrap());
        assert!(gap > 0.05, "the two sides of the cut are {gap} m apart");

        // Links by index, and mending.
        let ack = c
            .ok(Command::Tear(pb::Tear {
                fabric_id: id,
                how: Some(pb::tear::How::Links(pb::Links {
                    weft: vec![0, 1],
                    warp: vec![],
                })),
            }))
            .await?;
        assert_eq!(ack.outcome.unwrap().torn.unwrap().weft, vec![0, 1]);
        let ack = c
            .ok(Command::Mend(pb::Mend {
                fabric_id: id,
                links: Some(pb::Links {
                    weft: vec![1],
                    warp: vec![],
                }),
            }))
            .await?;
        assert_eq!(ack.outcome.unwrap().mended.unwrap().weft, vec![1]);

        // Reset: untorn, the creation pins only, back at rest.
        let ack = c.ok(Command::Reset(pb::Reset { fabric_id: id })).await?;
        let info = ack.outcome.unwrap().fabric.unwrap();
        assert_eq!(info.pins.len(), M as usize);
        assert!(
            info.torn
                .as_ref()
                .is_none_or(|t| t.weft.is_empty() && t.warp.is_empty())
        );
        c.frame_at(id, ack.tick + 2).await?;
        let v = &c.fabrics[&id];
        assert!(
            v.torn_warp.is_empty() && v.torn_weft.is_empty(),
            "LinkEdits{{reset}} cleared the torn set"
        );
        let p = v.point(12, 12).unwrap();
        assert!(
            dist(p, [0.12, 1.5 - 0.12, 0.0]) < 0.01,
            "back near rest: {p:?}"
        );
        server.shutdown().await
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scene_weave_and_clock_commands_take_effect() -> Result<()> {
    within(90, async {
        let server = start(config()).await?;
        let mut c = editor(&server, "alice").await?;
        let id = c.ok(curtain()).await?.outcome.unwrap().fabric_id;
        c.ok(Command::Subscribe(pb::Subscribe {
            fabric_ids: vec![id],
            rate_hz: 0.0,
            ..Default::default()
        }))
        .await?;

        // Wind.
        let wind = pb::Wind {
            velocity: cmd::v3(2.0, 0.0, -1.0),
            gust_amplitude: 0.2,
            gust_frequency_hz: 1.0,
            turbulence: 0.1,
            turbulence_scale_m: 0.3,
        };
        let ack = c
            .ok(Command::SetWind(pb::SetWind { wind: Some(wind) }))
            .await?;
        c.frame_at(id, ack.tick).await?;
        assert_eq!(
            c.fabrics[&id].last_frame.as_ref().unwrap().wind.as_ref(),
            Some(&wind)
        );

        // Colliders: add, move, remove, each visible in frames.
        let sphere = |x: f32| pb::Collider {
            shape: Some(pb::collider::Shape::Sphere(pb::Sphere {
                center: cmd::v3(x, 1.2, 0.1),
                radius: 0.05,
            })),
            thickness_m: 0.001,
            friction: 0.4,
        };
        let ack = c
            .ok(Command::AddCollider(pb::AddCollider {
                collider: Some(sphere(0.1)),
            }))
            .await?;
        let cid = ack.outcome.unwrap().collider_id;
        c.frame_at(id, ack.tick).await?;
        // The demo session's floor is collider 1; ours comes after it.
        let mine = |c: &twill_client::Client| {
            c.fabrics[&id]
                .last_frame
                .as_ref()
                .unwrap()
                .colliders
                .iter()
                .filter(|s| s.collider_id == cid)
                .map(|s| s.collider)
                .collect::<Vec<_>>()
        };
        assert_eq!(mine(&c), vec![Some(sphere(0.1))]);
        assert_eq!(
            c.fabrics[&id].last_frame.as_ref().unwrap().colliders[0].collider,
            Some(twill_server::demo::floor())
        );
        let ack = c
            .ok(Command::MoveCollider(pb::MoveCollider {
                collider_id: cid,
                collider: Some(sphere(0.2)),
            }))
            .await?;
        c.frame_at(id, ack.tick).await?;
        assert_eq!(mine(&c), vec![Some(sphere(0.2))]);
        let ack = c
            .ok(Command::RemoveCollider(pb::RemoveCollider {
                collider_id: cid,
            }))
            .await?;
        c.frame_at(id, ack.tick).await?;
        assert!(mine(&c).is_empty());
        assert_eq!(
            c.fabrics[&id].last_frame.as_ref().unwrap().colliders.len(),
            1,
            "the floor stays"
        );
        let e = refused(
            &mut c,
            Command::RemoveCollider(pb::RemoveCollider { collider_id: cid }),
        )
        .await?;
        assert_eq!(
            (code(&e), e.field.as_str()),
            (ErrorCode::NotFound, "remove_collider.collider_id")
        );

        // Weave: a whole new draft, then one crossing of its repeat, then a
        // region larger than the repeat (the draft unrolls to the fabric).
        let twill = pb::Weave {
            kind: pb::WeaveKind::Twill as i32,
            over: 2,
            under: 1,
            ..Default::default()
        };
        let ack = c
            .ok(Command::EditWeave(pb::EditWeave {
                fabric_id: id,
                edit: Some(pb::edit_weave::Edit::Weave(twill)),
            }))
            .await?;
        let d = ack.outcome.unwrap().fabric.unwrap().draft.unwrap();
        assert_eq!((d.ends, d.picks), (3, 3));
        let flipped = 1 - d.warp_up[0];
        let region = |s0, t0, w, h, bits: Vec<u8>| {
            Command::EditWeave(pb::EditWeave {
                fabric_id: id,
                edit: Some(pb::edit_weave::Edit::Region(pb::DraftRegion {
                    s0,
                    t0,
                    width: w,
                    height: h,
                    warp_up: bits,
                })),
            })
        };
        let d2 = c
            .ok(region(0, 0, 1, 1, vec![flipped]))
            .await?
            .outcome
            .unwrap()
            .fabric
            .unwrap()
            .draft
            .unwrap();
        assert_eq!((d2.ends, d2.warp_up[0]), (3, flipped));
        assert_eq!(d2.warp_up[1..], d.warp_up[1..]);
        let d3 = c
            .ok(region(10, 10, 4, 1, vec![1, 1, 1, 1]))
            .await?
            .outcome
            .unwrap()
            .fabric
            .unwrap()
            .draft
            .unwrap();
        assert_eq!((d3.ends, d3.picks), (M, M));
        assert_eq!(
            &d3.warp_up[(10 * M + 10) as usize..(10 * M + 14) as usize],
            &[1, 1, 1, 1]
        );
        let e = refused(&mut c, region(20, 20, 8, 1, vec![0; 8])).await?;
        assert_eq!(
            (code(&e), e.field.as_str()),
            (ErrorCode::OutOfRange, "edit_weave.region")
        );

        // Pause: frames keep coming, all of one tick; Step advances exactly.
        c.ok(Command::Pause(pb::Pause {})).await?;
        let ticks = frame_ticks(&mut c, id, Duration::from_millis(400)).await?;
        let still = *ticks.last().unwrap();
        assert!(
            ticks.len() >= 10 && ticks[ticks.len() - 8..].iter().all(|&t| t == still),
            "paused ticks {ticks:?}"
        );
        c.ok(Command::Step(pb::Step { ticks: 5 })).await?;
        let stepped = c.frame_at(id, still + 5).await?;
        assert_eq!(stepped, still + 5);
        let ticks = frame_ticks(&mut c, id, Duration::from_millis(300)).await?;
        assert!(
            ticks.iter().all(|&t| t == still + 5),
            "five ticks and no more: {ticks:?}"
        );
        c.ok(Command::Resume(pb::Resume {})).await?;
        let e = refused(&mut c, Command::Step(pb::Step { ticks: 1 })).await?;
        assert_eq!(code(&e), ErrorCode::FailedPrecondition);
        c.frame_at(id, still + 10).await?;

        // Tick rate: a joiner sees the new rate; frames come at it.
        c.ok(Command::SetTickRate(pb::SetTickRate { rate_hz: 30.0 }))
            .await?;
        let late = editor(&server, "late").await?;
        assert_eq!(late.welcome.tick_rate_hz, 30.0);
        let t0 = c.next_frame(id).await?;
        let start = std::time::Instant::now();
        c.frame_at(id, t0 + 30).await?;
        let secs = start.elapsed().as_secs_f64();
        assert!(secs > 0.8, "30 ticks at 30 Hz took {secs} s");
        c.ok(Command::SetTickRate(pb::SetTickRate { rate_hz: 60.0 }))
            .await?;

        // Camera, unsubscribe (frames stop), remove.
        c.ok(Command::Camera(pb::Camera {
            eye: cmd::v3(0.0, 1.5, 2.0),
            target: cmd::v3(0.0, 1.2, 0.0),
            fov_y_rad: 0.8,
        }))
        .await?;
        c.ok(Command::Unsubscribe(pb::Unsubscribe { fabric_ids: vec![] }))
            .await?;
        while c.next_within(Duration::from_millis(200)).await?.is_some() {}
        let mut frames = 0;
        while let Some(m) = c.next_within(Duration::from_millis(400)).await? {
            frames += matches!(m.body, Some(Body::Frame(_))) as u32;
        }
        assert_eq!(frames, 0, "no frames after unsubscribing");
        c.ok(Command::RemoveFabric(pb::RemoveFabric { fabric_id: id }))
            .await?;
        let e = refused(&mut c, cmd::pin(id, 0, 0, None)).await?;
        assert_eq!(
            (code(&e), e.field.as_str()),
            (ErrorCode::NotFound, "pin.fabric_id")
        );
        server.shutdown().await
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn other_clients_hear_each_command_and_late_joiners_get_the_state() -> Result<()> {
    within(60, async {
        let server = start(config()).await?;
        let mut alice = editor(&server, "alice").await?;
        let mut bob = viewer(&server, "bob").await?;
        let demo = alice.welcome.fabrics[0].fabric_id;
        // Alice hears Bob join.
        loop {
            if let Some(Body::Event(e)) = alice.next().await?.body
                && let Some(pb::event::What::Joined(who)) = e.what
            {
                assert_eq!(
                    (who.name.as_str(), who.role),
                    ("bob", pb::Role::Viewer as i32)
                );
                break;
            }
        }
        // Alice pins and cuts; Bob hears both, naming Alice.
        let pin_ack = alice.ok(cmd::pin(demo, 3, 15, None)).await?;
        // Across the top rows, where the pinned edge keeps the curtain still:
        // between rows t = 2 (y = 1.49) and t = 3 (y = 1.485), swept along z.
        let y = 1.4875;
        let stroke = pb::Cut {
            points: vec![
                pb::Vec3 { x: -0.1, y, z: 0.0 },
                pb::Vec3 { x: 0.1, y, z: 0.0 },
            ],
            direction: cmd::v3(0.0, 0.0, 1.0),
        };
        let cut_ack = alice
            .ok(Command::Tear(pb::Tear {
                fabric_id: demo,
                how: Some(pb::tear::How::Cut(stroke)),
            }))
            .await?;
        let torn = cut_ack.outcome.clone().unwrap().torn.unwrap();
        let mut heard = Vec::new();
        while heard.len() < 2 {
            if let Some(Body::Event(e)) = bob.next().await?.body
                && let Some(pb::event::What::Command(c)) = e.what
            {
                assert_eq!((e.client_id, e.client_name.as_str()), (alice.id(), "alice"));
                heard.push((c.command.clone(), e.tick, e.outcome.clone()));
            }
        }
        assert!(matches!(heard[0].0, Some(Command::Pin(_))));
        assert_eq!(heard[0].1, pin_ack.tick);
        assert_eq!(
            heard[0].2.as_ref().unwrap().pin_ids,
            pin_ack.outcome.unwrap().pin_ids
        );
        assert!(matches!(heard[1].0, Some(Command::Tear(_))));
        assert_eq!(heard[1].2.as_ref().unwrap().torn.as_ref(), Some(&torn));

        // Carol joins late: her Welcome already holds the tear and the pin,
        // and her first frame is a keyframe she can decode.
        let mut carol = viewer(&server, "carol").await?;
        let f = carol
            .welcome
            .fabrics
            .iter()
            .find(|f| f.fabric_id == demo)
            .unwrap();
        let mut want = torn.warp.clone();
        want.sort();
        let mut got = f.torn.clone().unwrap().warp;
        got.sort();
        assert!(!want.is_empty());
        assert_eq!(got, want);
        assert_eq!(f.pins.len(), 17);
        assert_eq!(carol.welcome.clients.len(), 3);
        carol.ok(cmd::subscribe_all(30.0)).await?;
        let first = loop {
            if let Some(Body::Frame(fr)) = carol.next().await?.body {
                break fr;
            }
        };
        assert_eq!(first.kind, pb::FrameKind::Key as i32);
        assert_eq!(carol.fabrics[&demo].positions.len(), 2 * 16 * 16);
        // Alice leaves; the others hear it.
        let alice_id = alice.id();
        alice.close().await?;
        loop {
            if let Some(Body::Event(e)) = bob.next().await?.body
                && let Some(pb::event::What::Left(who)) = e.what
            {
                assert_eq!(who.client_id, alice_id);
                break;
            }
        }
        server.shutdown().await
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_handshake_checks_token_session_and_origin_and_viewers_cannot_edit() -> Result<()> {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    use tokio_tungstenite::tungstenite::{Error as WsError, http::HeaderValue};
    within(60, async {
        let server = start(config()).await?;
        let status = |r: Result<_, WsError>| match r {
            Err(WsError::Http(resp)) => resp.status().as_u16(),
            Err(e) => panic!("expected an HTTP refusal, got {e}"),
            Ok(_) => 101,
        };
        let connect = |url: String, origin: Option<&'static str>| async move {
            let mut req = url.into_client_request().unwrap();
            if let Some(o) = origin {
                req.headers_mut()
                    .insert("origin", HeaderValue::from_static(o));
            }
            tokio_tungstenite::connect_async(req).await.map(|_| ())
        };
        assert_eq!(status(connect(url(&server, "wrong", "x"), None).await), 401);
        let no_token = format!("ws://{}/v1/sessions/demo/ws", server.addr);
        assert_eq!(status(connect(no_token, None).await), 401);
        let no_session = format!("ws://{}/v1/sessions/nope/ws?token={EDITOR}", server.addr);
        assert_eq!(status(connect(no_session, None).await), 404);
        assert_eq!(
            status(connect(url(&server, EDITOR, "x"), Some("http://evil.example")).await),
            403
        );
        let own: &'static str = Box::leak(format!("http://{}", server.addr).into_boxed_str());
        assert_eq!(
            status(connect(url(&server, EDITOR, "x"), Some(own)).await),
            101,
            "same origin is allowed"
        );
        let metrics = server.metrics();
        assert!(
            metrics.contains("twill_connections_refused_total 4"),
            "{metrics}"
        );

        // A viewer may subscribe and set its camera, and nothing else.
        let mut v = viewer(&server, "v").await?;
        assert_eq!(v.welcome.role, pb::Role::Viewer as i32);
        v.ok(cmd::subscribe_all(10.0)).await?;
        v.ok(Command::Camera(pb::Camera {
            eye: cmd::v3(0.0, 1.0, 2.0),
            target: cmd::v3(0.0, 1.0, 0.0),
            fov_y_rad: 1.0,
        }))
        .await?;
        let demo = v.welcome.fabrics[0].fabric_id;
        for c in [
            cmd::pin(demo, 0, 0, None),
            calm(),
            Command::Reset(pb::Reset { fabric_id: 0 }),
            curtain(),
        ] {
            let e = refused(&mut v, c).await?;
            assert_eq!(code(&e), ErrorCode::PermissionDenied, "{e:?}");
            assert!(e.message.contains("viewer"));
        }
        server.shutdown().await
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_is_answered_and_harms_no_one() -> Result<()> {
    within(90, async {
        let mut config = config();
        config.limits.max_message_bytes = 4096;
        config.limits.commands_per_second = 20;
        config.limits.command_burst = 20;
        let server = start(config).await?;
        let mut watcher = viewer(&server, "watcher").await?;
        let demo = watcher.welcome.fabrics[0].fabric_id;
        watcher.ok(cmd::subscribe_all(0.0)).await?;
        let before = watcher.next_frame(demo).await?;

        let mut c = editor(&server, "mallory").await?;
        let mut answers = Vec::new();
        // Random bytes (a fixed xorshift stream, after a tag byte of the
        // invalid wire type 7 so that no blob happens to be a real command),
        // a truncated message, a text frame.
        let mut x: u64 = 0x9e3779b97f4a7c15;
        for len in [1usize, 7, 64, 300] {
            let bytes: Vec<u8> = std::iter::once(0x0f)
                .chain((0..len).map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                }))
                .collect();
            c.send_raw(bytes).await?;
        }
        let whole = prost::Message::encode_to_vec(&pb::ClientMessage {
            seq: 77,
            command: Some(curtain()),
        });
        c.send_raw(whole[..whole.len() - 3].to_vec()).await?;
        c.send_text("{\"pin\": 1}").await?;
        for _ in 0..6 {
            loop {
                if let Some(Body::Error(e)) = c.next().await?.body {
                    answers.push(e);
                    break;
                }
            }
        }
        assert!(answers.iter().all(|e| !e.message.is_empty()));
        assert_eq!(
            code(&answers[4]),
            ErrorCode::Malformed,
            "truncated: {:?}",
            answers[4]
        );
        assert_eq!(
            code(&answers[5]),
            ErrorCode::Malformed,
            "text frame: {:?}",
            answers[5]
        );

        // Oversized: refused by size, connection kept.
        c.send_raw(vec![0u8; 6000]).await?;
        let e = loop {
            if let Some(Body::Error(e)) = c.next().await?.body {
                break e;
            }
        };
        assert_eq!(code(&e), ErrorCode::TooLarge);
        assert!(e.message.contains("6000"), "{}", e.message);

        // Unknown enum, NaN, infinity, indices out of range.
        let e = refused(
            &mut c,
            Command::Pin(pb::Pin {
                fabric_id: demo,
                which: 42,
                ..Default::default()
            }),
        )
        .await?;
        assert_eq!(
            (code(&e), e.field.as_str()),
            (ErrorCode::InvalidArgument, "pin.which")
        );
        let e = refused(&mut c, cmd::pin(demo, 0, 0, cmd::v3(f32::NAN, 0.0, 0.0))).await?;
        assert_eq!(
            (code(&e), e.field.as_str()),
            (ErrorCode::InvalidArgument, "pin.target")
        );
        let e = refused(
            &mut c,
            Command::SetWind(pb::SetWind {
                wind: Some(pb::Wind {
                    velocity: cmd::v3(0.0, f32::INFINITY, 0.0),
                    ..Default::default()
                }),
            }),
        )
        .await?;
        assert_eq!(e.field, "set_wind.wind.velocity");
        let e = refused(&mut c, cmd::pin(demo, 16, 3, None)).await?;
        assert_eq!(
            (code(&e), e.field.as_str()),
            (ErrorCode::OutOfRange, "pin.s")
        );
        let e = refused(
            &mut c,
            Command::Tear(pb::Tear {
                fabric_id: demo,
                how: Some(pb::tear::How::Links(pb::Links {
                    weft: vec![15 * 16],
                    warp: vec![],
                })),
            }),
        )
        .await?;
        assert_eq!(
            (code(&e), e.field.as_str()),
            (ErrorCode::OutOfRange, "tear.links.weft")
        );
        let e = refused(
            &mut c,
            Command::MovePin(pb::MovePin {
                fabric_id: demo,
                pin_id: 9999,
                target: cmd::v3(0.0, 0.0, 0.0),
            }),
        )
        .await?;
        assert_eq!(
            (code(&e), e.field.as_str()),
            (ErrorCode::NotFound, "move_pin.pin_id")
        );
        let e = refused(
            &mut c,
            Command::CreateFabric(pb::CreateFabric {
                warp_count: 4096,
                weft_count: 4096,
                ..Default::default()
            }),
        )
        .await?;
        assert_eq!(code(&e), ErrorCode::LimitExceeded, "{e:?}");
        let e = refused(&mut c, Command::Step(pb::Step { ticks: 0 })).await?;
        assert_eq!(
            (code(&e), e.field.as_str()),
            (ErrorCode::OutOfRange, "step.ticks")
        );

        // A flood over the rate limit: some dropped with RATE_LIMITED, each answered.
        tokio::time::sleep(Duration::from_millis(1100)).await;
        let mut seqs = Vec::new();
        for _ in 0..60 {
            seqs.push(
                c.send(Command::Camera(pb::Camera {
                    eye: cmd::v3(0.0, 1.0, 1.0),
                    target: cmd::v3(0.0, 1.0, 0.0),
                    fov_y_rad: 1.0,
                }))
                .await?,
            );
        }
        let (mut acked, mut limited) = (0, 0);
        for s in seqs {
            match c.answer(s).await? {
                Ok(_) => acked += 1,
                Err(e) if code(&e) == ErrorCode::RateLimited => limited += 1,
                Err(e) => bail!("unexpected {e:?}"),
            }
        }
        assert!(
            acked >= 20 && limited >= 20 && acked + limited == 60,
            "acked {acked}, rate limited {limited}"
        );

        // Past the transport's hard cap: closed with a reason.
        let mut big = editor(&server, "big").await?;
        big.send_raw(vec![1u8; 64 * 1024]).await?;
        let (code_, reason) = big.closed().await?;
        assert_eq!(code_, 1009, "{reason}");

        // The session kept ticking for everyone.
        let after = watcher.frame_at(demo, before + 60).await?;
        assert!(after >= before + 60);
        tokio::time::sleep(Duration::from_millis(1100)).await;
        c.ok(cmd::pin(demo, 0, 15, None)).await?;
        assert_eq!(watcher.undecodable_frames, 0);
        server.shutdown().await
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_closes_clients_with_a_reason() -> Result<()> {
    within(30, async {
        let server = start(config()).await?;
        let mut c = viewer(&server, "v").await?;
        let stop = tokio::spawn(server.shutdown());
        let mut saw_closing = false;
        let text = loop {
            match c.next_within(Duration::from_secs(5)).await {
                Ok(Some(m)) => saw_closing |= matches!(m.body, Some(Body::Closing(_))),
                Ok(None) => bail!("no close within 5 s"),
                Err(e) => break format!("{e:#}"),
            }
        };
        assert!(saw_closing, "a Closing message came first");
        // Close code 1001 is "going away".
        assert!(
            text.contains("closed by server")
                && text.contains("Away")
                && text.contains("shutting down"),
            "{text}"
        );
        stop.await??;
        Ok(())
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_client_loses_frames_and_delays_no_one() -> Result<()> {
    within(150, async {
        let server = start(config()).await?;
        let mut fast = editor(&server, "fast").await?;
        // A 96² fabric: ~50 kB frames, so an unread socket fills in a second or two.
        let big = Command::CreateFabric(pb::CreateFabric {
            warp_count: 96,
            weft_count: 96,
            pin_edge: pb::Edge::Top as i32,
            ..Default::default()
        });
        let id = fast.ok(big).await?.outcome.unwrap().fabric_id;
        let mut slow = viewer(&server, "slow").await?;
        slow.ok(Command::Subscribe(pb::Subscribe {
            fabric_ids: vec![id],
            rate_hz: 0.0,
            ..Default::default()
        }))
        .await?;
        fast.ok(Command::Subscribe(pb::Subscribe {
            fabric_ids: vec![id],
            rate_hz: 0.0,
            ..Default::default()
        }))
        .await?;
        // `slow` reads nothing until the server drops frames for it (at
        // least 5 s; on a busy machine the session ticks slower, and the
        // socket buffers, megabytes on loopback, take longer to fill);
        // `fast` keeps up meanwhile.
        let dropped_frames = |metrics: &str| -> Result<f64> {
            Ok(metrics
                .lines()
                .find_map(|l| l.strip_prefix("twill_frames_dropped_total "))
                .context("no twill_frames_dropped_total in the metrics")?
                .trim()
                .parse()?)
        };
        let t0 = fast.next_frame(id).await?;
        let start = std::time::Instant::now();
        let mut frames = 0;
        while start.elapsed() < Duration::from_secs(60) {
            fast.next_frame(id).await?;
            frames += 1;
            if start.elapsed() >= Duration::from_secs(5)
                && frames % 10 == 0
                && dropped_frames(&server.metrics())? > 0.0
            {
                break;
            }
        }
        let waited = start.elapsed();
        let t1 = fast.fabrics[&id].last_frame.as_ref().unwrap().tick;
        // Measured against the session's own ticks, not the wall clock (the
        // machine may be busy): the reading client got (nearly) every tick.
        let ticks = t1 - t0;
        assert!(
            frames as f64 >= 0.9 * ticks as f64,
            "the reading client got {frames} frames over {ticks} ticks"
        );
        assert!(
            ticks >= 50,
            "the session kept ticking: {ticks} ticks in {waited:?}"
        );
        let metrics = server.metrics();
        assert!(
            dropped_frames(&metrics)? > 0.0,
            "the slow client's frames were dropped within {waited:?}:\n{metrics}"
        );
        // Reading again, the slow client gets its ack and a frame it can decode.
        let ack = slow
            .ok(Command::Camera(pb::Camera {
                eye: cmd::v3(0.0, 1.0, 2.0),
                target: cmd::v3(0.0, 1.0, 0.0),
                fov_y_rad: 1.0,
            }))
            .await?;
        let t = slow.frame_at(id, ack.tick).await?;
        assert!(t >= ack.tick);
        assert_eq!(slow.fabrics[&id].positions.len(), 2 * 96 * 96);
        server.shutdown().await
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_session_refuses_the_next_client() -> Result<()> {
    within(30, async {
        let mut config = config();
        config.limits.max_clients_per_session = 2;
        let server = start(config).await?;
        let _a = viewer(&server, "a").await?;
        let _b = viewer(&server, "b").await?;
        let refused = tokio_tungstenite::connect_async(url(&server, VIEWER, "c")).await;
        match refused {
            Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => {
                assert_eq!(resp.status().as_u16(), 503)
            }
            other => bail!("expected 503, got {:?}", other.map(|_| ())),
        }
        drop(_a);
        // Once one leaves, there is room again.
        tokio::time::sleep(Duration::from_millis(300)).await;
        viewer(&server, "d").await?;
        server.shutdown().await
    })
    .await
}

/// The next `count` particle frames of `fabric`.
async fn frames_of(c: &mut Client, fabric: u32, count: usize) -> Result<Vec<pb::Frame>> {
    let mut frames = Vec::new();
    while frames.len() < count {
        if let Some(Body::Frame(f)) = c.next().await?.body
            && f.fabric_id == fabric
        {
            frames.push(f);
        }
    }
    Ok(frames)
}

/// The keyframe schedule. In the demo breeze a delta that codes larger
/// than its keyframe is followed by a new keyframe (and there are such
/// deltas: the curtain moves at the scale of the weave); no delta is sent
/// against a keyframe older than the interval; a paused fabric gets a new
/// keyframe within the interval and then deltas of a few bytes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keyframes_come_when_deltas_stop_saving_bytes() -> Result<()> {
    within(60, async {
        let mut config = config();
        config.demo.size = 64;
        let interval = config.keyframe_interval_ticks as u64;
        let server = start(config).await?;
        let mut c = editor(&server, "keys").await?;
        let id = c.welcome.fabrics[0].fabric_id;
        c.ok(cmd::subscribe_all(60.0)).await?;
        let frames = frames_of(&mut c, id, 150).await?;
        let is_key = |f: &pb::Frame| f.kind == pb::FrameKind::Key as i32;
        // key id → (its tick, its data length)
        let mut keys = std::collections::HashMap::new();
        let (mut outgrown, mut deltas) = (0, 0);
        for (i, f) in frames.iter().enumerate() {
            if is_key(f) {
                keys.insert(f.key_id, (f.tick, f.data.len()));
                continue;
            }
            let Some(&(key_tick, key_len)) = keys.get(&f.key_id) else {
                continue; // against a keyframe sent before the subscription
            };
            deltas += 1;
            assert!(
                f.tick - key_tick < interval,
                "a delta at tick {} against the keyframe of tick {key_tick}",
                f.tick
            );
            let next = frames.get(i + 1).filter(|n| n.tick == f.tick + 1);
            if f.data.len() > key_len
                && let Some(next) = next
            {
                outgrown += 1;
                assert!(
                    is_key(next),
                    "tick {}: a delta of {} bytes against a keyframe of {key_len}, then a delta again",
                    f.tick,
                    f.data.len()
                );
            }
        }
        assert!(
            outgrown >= 1 && deltas >= 20,
            "{outgrown} deltas outgrew their keyframe, of {deltas} deltas in {} frames",
            frames.len()
        );

        // Paused: within the interval a keyframe of the resting fabric
        // comes, and the deltas after it are a few bytes (against the
        // keyframe of before the pause they stay as large as they were).
        c.ok(Command::Pause(pb::Pause {})).await?;
        let paused = frames_of(&mut c, id, interval as usize + 30).await?;
        let particles = (2 * 64 * 64) as f64;
        // The first few may predate the pause.
        let k = 5 + paused[5..]
            .iter()
            .position(is_key)
            .context("no keyframe in the interval while paused")?;
        for f in &paused[k + 1..k + 21] {
            assert!(!is_key(f), "another keyframe of a fabric at rest, tick {}", f.tick);
            assert!(
                (f.data.len() as f64) < 0.05 * particles,
                "a delta of a fabric at rest took {} bytes",
                f.data.len()
            );
        }
        server.shutdown().await
    })
    .await
}
