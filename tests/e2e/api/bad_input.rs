//! Bad input: every kind answered, naming the problem, harming no one.

use std::time::Duration;

use anyhow::{Result, bail};
use twill_client::{Body, Client, Command, cmd};
use twill_e2e::*;
use twill_proto::v1 as pb;
use twill_proto::v1::ErrorCode;
use twill_server::serve::Running;

use super::*;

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

        oversized_messages_are_refused_by_size(&mut c).await?;
        bad_fields_are_refused_by_name(&mut c, demo).await?;
        a_flood_is_rate_limited_and_each_answered(&mut c).await?;
        past_the_hard_cap_the_connection_closes(&server).await?;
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

/// Oversized: refused by size, connection kept.
async fn oversized_messages_are_refused_by_size(c: &mut Client) -> Result<()> {
    c.send_raw(vec![0u8; 6000]).await?;
    let e = loop {
        if let Some(Body::Error(e)) = c.next().await?.body {
            break e;
        }
    };
    assert_eq!(code(&e), ErrorCode::TooLarge);
    assert!(e.message.contains("6000"), "{}", e.message);
    Ok(())
}

/// Unknown enums, NaN, infinity, indices out of range: each refused naming its field.
async fn bad_fields_are_refused_by_name(c: &mut Client, demo: u32) -> Result<()> {
    let e = refused(
        c,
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
    let e = refused(c, cmd::pin(demo, 0, 0, cmd::v3(f32::NAN, 0.0, 0.0))).await?;
    assert_eq!(
        (code(&e), e.field.as_str()),
        (ErrorCode::InvalidArgument, "pin.target")
    );
    let e = refused(
        c,
        Command::SetWind(pb::SetWind {
            wind: Some(pb::Wind {
                velocity: cmd::v3(0.0, f32::INFINITY, 0.0),
                ..Default::default()
            }),
        }),
    )
    .await?;
    assert_eq!(e.field, "set_wind.wind.velocity");
    let e = refused(c, cmd::pin(demo, 16, 3, None)).await?;
    assert_eq!(
        (code(&e), e.field.as_str()),
        (ErrorCode::OutOfRange, "pin.s")
    );
    let e = refused(
        c,
        Command::Tear(pb::Tear {
            fabric_id: demo,
            how: Some(pb::tear::How::Links(pb::Links {
                weft: vec![15 * 16],
                warp: vec![],
                seam: vec![],
            })),
        }),
    )
    .await?;
    assert_eq!(
        (code(&e), e.field.as_str()),
        (ErrorCode::OutOfRange, "tear.links.weft")
    );
    let e = refused(
        c,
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
        c,
        Command::CreateFabric(pb::CreateFabric {
            warp_count: 4096,
            weft_count: 4096,
            ..Default::default()
        }),
    )
    .await?;
    assert_eq!(code(&e), ErrorCode::LimitExceeded, "{e:?}");
    let e = refused(c, Command::Step(pb::Step { ticks: 0 })).await?;
    assert_eq!(
        (code(&e), e.field.as_str()),
        (ErrorCode::OutOfRange, "step.ticks")
    );
    Ok(())
}

/// A flood over the rate limit: some dropped with RATE_LIMITED, each answered.
async fn a_flood_is_rate_limited_and_each_answered(c: &mut Client) -> Result<()> {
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
    Ok(())
}

/// Past the transport's hard cap: closed with a reason.
async fn past_the_hard_cap_the_connection_closes(server: &Running) -> Result<()> {
    let mut big = editor(server, "big").await?;
    big.send_raw(vec![1u8; 64 * 1024]).await?;
    let (code_, reason) = big.closed().await?;
    assert_eq!(code_, 1009, "{reason}");
    Ok(())
}
