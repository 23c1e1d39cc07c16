//! The scene, the weave and the clock: wind, colliders, weave edits, pause and step, the tick rate, camera and unsubscribe.

use std::time::Duration;

use anyhow::Result;
use twill_client::{Body, Client, Command, cmd};
use twill_e2e::*;
use twill_proto::v1 as pb;
use twill_proto::v1::ErrorCode;
use twill_server::serve::Running;

use super::*;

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

        wind_reaches_the_frames(&mut c, id).await?;
        colliders_are_added_moved_and_removed(&mut c, id).await?;
        weave_edits_replace_and_patch_the_draft(&mut c, id).await?;
        pause_and_step_hold_the_clock(&mut c, id).await?;
        the_tick_rate_changes_for_everyone(&mut c, &server, id).await?;
        camera_unsubscribe_and_remove(&mut c, id).await?;
        server.shutdown().await
    })
    .await
}

/// Wind: the frames carry it from the tick its ack names.
async fn wind_reaches_the_frames(c: &mut Client, id: u32) -> Result<()> {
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
    Ok(())
}

/// Colliders: add, move, remove, each visible in frames.
async fn colliders_are_added_moved_and_removed(c: &mut Client, id: u32) -> Result<()> {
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
            .map(|s| s.collider.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(mine(c), vec![Some(sphere(0.1))]);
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
    assert_eq!(mine(c), vec![Some(sphere(0.2))]);
    let ack = c
        .ok(Command::RemoveCollider(pb::RemoveCollider {
            collider_id: cid,
        }))
        .await?;
    c.frame_at(id, ack.tick).await?;
    assert!(mine(c).is_empty());
    assert_eq!(
        c.fabrics[&id].last_frame.as_ref().unwrap().colliders.len(),
        1,
        "the floor stays"
    );
    let e = refused(
        c,
        Command::RemoveCollider(pb::RemoveCollider { collider_id: cid }),
    )
    .await?;
    assert_eq!(
        (code(&e), e.field.as_str()),
        (ErrorCode::NotFound, "remove_collider.collider_id")
    );
    Ok(())
}

/// Weave: a whole new draft, then one crossing of its repeat, then a region larger than the repeat (the draft unrolls to the fabric).
async fn weave_edits_replace_and_patch_the_draft(c: &mut Client, id: u32) -> Result<()> {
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
    let e = refused(c, region(20, 20, 8, 1, vec![0; 8])).await?;
    assert_eq!(
        (code(&e), e.field.as_str()),
        (ErrorCode::OutOfRange, "edit_weave.region")
    );
    wif_files_are_read_leniently_and_say_so(c, id).await
}

/// A WIF file weaving programs write (more shafts, treadles and ends than
/// it declares): accepted, the Ack listing each liberty; one with no
/// reading refused by section.
async fn wif_files_are_read_leniently_and_say_so(c: &mut Client, id: u32) -> Result<()> {
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/../server/sim/tests/data/wif");
    let wif = |name: &str| -> Result<Command> {
        Ok(Command::EditWeave(pb::EditWeave {
            fabric_id: id,
            edit: Some(pb::edit_weave::Edit::Weave(pb::Weave {
                kind: pb::WeaveKind::Wif as i32,
                wif: std::fs::read_to_string(format!("{data}/{name}.wif"))?,
                ..Default::default()
            })),
        }))
    };
    let ack = c.ok(wif("over-counts")?).await?;
    let d = ack.outcome.unwrap().fabric.unwrap().draft.unwrap();
    assert_eq!((d.ends, d.picks), (6, 6));
    assert_eq!(
        ack.warnings,
        vec![
            "edit_weave.weave.wif: [WEAVING] Shafts: 4, but the file uses 6: read as 6",
            "edit_weave.weave.wif: [WEAVING] Treadles: 4, but the file uses 6: read as 6",
            "edit_weave.weave.wif: [WARP] Threads: 4, but the file uses 6: read as 6",
        ]
    );
    let plain = c
        .ok(Command::EditWeave(pb::EditWeave {
            fabric_id: id,
            edit: Some(pb::edit_weave::Edit::Weave(pb::Weave {
                kind: pb::WeaveKind::Plain as i32,
                ..Default::default()
            })),
        }))
        .await?;
    assert!(plain.warnings.is_empty(), "{:?}", plain.warnings);
    let e = refused(c, wif("treadling-without-tieup")?).await?;
    assert_eq!(
        (code(&e), e.field.as_str()),
        (ErrorCode::InvalidArgument, "edit_weave.weave.wif")
    );
    assert!(e.message.contains("[TIEUP]: missing"), "{e:?}");
    Ok(())
}

/// Pause: frames keep coming, all of one tick; Step advances exactly.
async fn pause_and_step_hold_the_clock(c: &mut Client, id: u32) -> Result<()> {
    c.ok(Command::Pause(pb::Pause {})).await?;
    let ticks = frame_ticks(c, id, Duration::from_millis(400)).await?;
    let still = *ticks.last().unwrap();
    assert!(
        ticks.len() >= 10 && ticks[ticks.len() - 8..].iter().all(|&t| t == still),
        "paused ticks {ticks:?}"
    );
    c.ok(Command::Step(pb::Step { ticks: 5 })).await?;
    let stepped = c.frame_at(id, still + 5).await?;
    assert_eq!(stepped, still + 5);
    let ticks = frame_ticks(c, id, Duration::from_millis(300)).await?;
    assert!(
        ticks.iter().all(|&t| t == still + 5),
        "five ticks and no more: {ticks:?}"
    );
    c.ok(Command::Resume(pb::Resume {})).await?;
    let e = refused(c, Command::Step(pb::Step { ticks: 1 })).await?;
    assert_eq!(code(&e), ErrorCode::FailedPrecondition);
    c.frame_at(id, still + 10).await?;
    Ok(())
}

/// Tick rate: a joiner sees the new rate; frames come at it.
async fn the_tick_rate_changes_for_everyone(
    c: &mut Client,
    server: &Running,
    id: u32,
) -> Result<()> {
    c.ok(Command::SetTickRate(pb::SetTickRate { rate_hz: 30.0 }))
        .await?;
    let late = editor(server, "late").await?;
    assert_eq!(late.welcome.tick_rate_hz, 30.0);
    let t0 = c.next_frame(id).await?;
    let start = std::time::Instant::now();
    c.frame_at(id, t0 + 30).await?;
    let secs = start.elapsed().as_secs_f64();
    assert!(secs > 0.8, "30 ticks at 30 Hz took {secs} s");
    c.ok(Command::SetTickRate(pb::SetTickRate { rate_hz: 60.0 }))
        .await?;
    Ok(())
}

/// Camera, unsubscribe (frames stop), remove.
async fn camera_unsubscribe_and_remove(c: &mut Client, id: u32) -> Result<()> {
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
    let e = refused(c, cmd::pin(id, 0, 0, None)).await?;
    assert_eq!(
        (code(&e), e.field.as_str()),
        (ErrorCode::NotFound, "pin.fabric_id")
    );
    Ok(())
}
