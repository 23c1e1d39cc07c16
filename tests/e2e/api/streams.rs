//! The frame stream: a slow client loses frames and delays no one; the keyframe schedule.

use std::time::Duration;

use anyhow::{Context, Result};
use twill_client::{Body, Client, Command, cmd};
use twill_e2e::*;
use twill_proto::v1 as pb;

use super::*;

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

/// `twill_frames_dropped_total` in the server's metrics text.
fn dropped_frames(metrics: &str) -> Result<f64> {
    Ok(metrics
        .lines()
        .find_map(|l| l.strip_prefix("twill_frames_dropped_total "))
        .context("no twill_frames_dropped_total in the metrics")?
        .trim()
        .parse()?)
}

/// A keyframe pushed out of a slow client's full frame queue is queued
/// again, so the client can decode the deltas that follow. Keyframes here
/// come only when a fabric is created or reset (the interval is never
/// reached, and fabrics at rest in calm air code deltas far smaller than
/// their keyframes): a client that lost one has no other way back. The
/// broken variant (the lost key's id left in the client's `base`) fails
/// at the last step: every later delta of the reset fabric is undecodable.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_keyframe_lost_from_a_full_queue_is_sent_again() -> Result<()> {
    within(150, async {
        let mut config = config();
        config.keyframe_interval_ticks = u32::MAX;
        // `slow` reads nothing for a while, so answers no pings.
        config.limits.idle_timeout_s = 900.0;
        let server = start(config).await?;
        let mut ed = editor(&server, "editor").await?;
        ed.ok(calm()).await?;
        // 128² hanging at rest: each reset codes a keyframe of ~100 kB,
        // enough to fill the slow client's socket buffers in seconds.
        let big = ed
            .ok(Command::CreateFabric(cmd::hanging(128, [1.0, 1.5, 0.0])))
            .await?
            .outcome
            .context("no outcome")?
            .fabric_id;
        let small = ed
            .ok(curtain())
            .await?
            .outcome
            .context("no outcome")?
            .fabric_id;
        let mut slow = viewer(&server, "slow").await?;
        slow.ok(Command::Subscribe(pb::Subscribe {
            fabric_ids: vec![big, small],
            rate_hz: 0.0,
            ..Default::default()
        }))
        .await?;
        slow.next_frame(small).await?;
        let reset = |id| Command::Reset(pb::Reset { fabric_id: id });
        // Fill `slow`'s socket and queue with the big fabric's keyframes.
        let start = std::time::Instant::now();
        while dropped_frames(&server.metrics())? == 0.0 {
            anyhow::ensure!(
                start.elapsed() < Duration::from_secs(60),
                "no frame was dropped for the unread client in 60 s"
            );
            ed.ok(reset(big)).await?;
            tokio::time::sleep(Duration::from_millis(30)).await;
        }
        // The small fabric's new keyframe goes into the full queue, and out
        // of it within a few ticks while the queue keeps churning.
        let small_reset = ed.ok(reset(small)).await?;
        for _ in 0..60 {
            ed.ok(reset(big)).await?;
            tokio::time::sleep(Duration::from_millis(30)).await;
        }
        let tick = ed.ok(calm()).await?.tick;
        // Reading again, `slow` decodes the small fabric after its reset.
        let got = tokio::time::timeout(
            Duration::from_secs(60),
            slow.frame_at(small, tick.max(small_reset.tick + 1)),
        )
        .await
        .context(
            "no decodable frame of the reset fabric: its lost keyframe was not sent again",
        )??;
        assert!(got > small_reset.tick);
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
