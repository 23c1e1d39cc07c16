//! The quantization bound, end to end: a fabric draped over a sphere and
//! torn by a cut runs on the server and, in lockstep, in a local solver (the
//! solver is deterministic); every frame the client decodes lies within the
//! bound the proto documents of the local solver's true positions.

use std::time::Duration;

use anyhow::Result;
use twill_client::{Body, Command, cmd};
use twill_e2e::*;
use twill_proto::codec::Grid;
use twill_proto::v1 as pb;
use twill_server::api;
use twill_sim::{CpuSolver, Scene, SimParams, Solver};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn decoded_positions_stay_within_the_documented_bound() -> Result<()> {
    tokio::time::timeout(Duration::from_secs(120), async {
        let server = start(config()).await?;
        let mut c = editor(&server, "q").await?;
        c.ok(Command::Pause(pb::Pause {})).await?;
        let calm = Command::SetWind(pb::SetWind { wind: Some(pb::Wind::default()) });
        c.ok(calm).await?;
        // 32×32 denim, 1 cm weave points, flat at y = 1 over a sphere.
        let create = pb::ClientMessage {
            seq: 0,
            command: Some(Command::CreateFabric(pb::CreateFabric {
                warp_count: 32,
                weft_count: 32,
                preset: "denim-twill".into(),
                spacing_m: 0.01,
                placement: Some(pb::Placement { kind: pb::PlacementKind::Flat as i32, origin: cmd::v3(-0.155, 1.0, 0.155), rotation: None }),
                ..Default::default()
            })),
        };
        let sphere = pb::Collider { shape: Some(pb::collider::Shape::Sphere(pb::Sphere { center: cmd::v3(0.0, 0.8, 0.0), radius: 0.15 })), thickness_m: 0.002, friction: 0.5 };
        // Half way across, between rows t = 15 and 16 (z = 0).
        let cut = cmd::cut(0, &[[-0.3, 1.0, 0.0], [0.0, 1.0, 0.0]]);

        let ack = c.ok(create.command.clone().unwrap()).await?;
        let id = ack.outcome.unwrap().fabric_id;
        let created_at = ack.tick - 1;
        c.ok(Command::AddCollider(pb::AddCollider { collider: Some(sphere.clone()) })).await?;
        let Command::Tear(mut tear) = cut.clone() else { unreachable!() };
        tear.fabric_id = id;
        let torn = c.ok(Command::Tear(tear.clone())).await?.outcome.unwrap().torn.unwrap();
        assert_eq!(torn.warp.len(), 16, "the cut tears half the row: {torn:?}");

        // The same fabric, scene and cut, locally, through the same validation.
        let api::Command::CreateFabric(spec) = api::validate(&create)? else { unreachable!() };
        let mut local = CpuSolver::new(spec.spec, spec.model, SimParams::default())?;
        // The session's colliders in its order: the demo's floor, then the sphere.
        let scene = Scene { wind: Default::default(), colliders: vec![api::collider(&twill_server::demo::floor(), "f")?, api::collider(&sphere, "c")?], motions: Vec::new(), poses: Vec::new() };
        let api::Command::Cut { cut, .. } = api::validate(&pb::ClientMessage { seq: 0, command: Some(Command::Tear(tear)) })? else { unreachable!() };
        assert_eq!(local.cut(&cut)?.len(), 16);
        let rest = local.particles().point(0, 0);

        c.ok(Command::Subscribe(pb::Subscribe { fabric_ids: vec![id], rate_hz: 0.0, ..Default::default() })).await?;
        c.ok(Command::Step(pb::Step { ticks: 90 })).await?;
        let (mut checked, mut worst, mut keys, mut deltas) = (0, 0.0f32, 0, 0);
        let mut delta_bytes = 0usize;
        while local.tick_count() < 90 {
            let Some(Body::Frame(frame)) = c.next().await?.body else { continue };
            if frame.fabric_id != id {
                continue;
            }
            let k = frame.tick - created_at;
            while local.tick_count() < k {
                local.tick(&scene);
            }
            if frame.kind == pb::FrameKind::Key as i32 {
                keys += 1;
            } else {
                deltas += 1;
                delta_bytes += frame.data.len();
            }
            let v3 = |v: &Option<pb::Vec3>| v.as_ref().map_or([0.0; 3], |v| [v.x, v.y, v.z]);
            let grid = Grid { min: v3(&frame.grid_min), max: v3(&frame.grid_max) };
            let bound = grid.error_bound();
            let view = &c.fabrics[&id];
            assert_eq!(view.last_frame.as_ref().map(|f| f.tick), Some(frame.tick), "frame {} decoded", frame.tick);
            let truth = local.particles();
            for (p, q) in truth.weft.iter().chain(truth.warp.iter()).zip(&view.positions) {
                for a in 0..3 {
                    let err = (p[a] - q[a]).abs();
                    // Half a grid step, plus f32 rounding (the proto's 1e-6 m).
                    let tol = bound[a] + 1e-6;
                    assert!(err <= tol, "tick {}: axis {a} error {err} over bound {}", frame.tick, bound[a]);
                    worst = worst.max(err / bound[a]);
                }
            }
            checked += 1;
        }
        let draped = local.particles().point(0, 0);
        assert!((rest - draped).length() > 0.1, "the corner draped: {rest} → {draped}");
        assert!(checked >= 60 && keys >= 1 && deltas >= 30, "{checked} frames checked, {keys} keys, {deltas} deltas");
        eprintln!("{checked} frames within the bound (worst {worst:.3} of it); delta data {:.2} bytes/particle", delta_bytes as f64 / (deltas as f64 * 2.0 * 32.0 * 32.0));
        server.shutdown().await
    })
    .await?
}
