//! Clients: events and late joiners, the handshake and roles, shutdown, a full session.

use std::time::Duration;

use anyhow::{Result, bail};
use twill_client::{Body, Command, cmd};
use twill_e2e::*;
use twill_proto::v1 as pb;
use twill_proto::v1::ErrorCode;

use super::*;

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
