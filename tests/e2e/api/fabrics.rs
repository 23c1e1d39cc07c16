//! Fabrics end to end: the welcome and its frames, pins, cuts and reset (on both backends).

use anyhow::Result;
use twill_client::{Command, cmd};
use twill_e2e::*;
use twill_proto::v1 as pb;
use twill_proto::v1::ErrorCode;

use super::*;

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

/// How far a pinned point may read from its target in the last frame: the
/// frame's quantization error (half a grid step per axis, the proto's
/// bound) plus what the solver's pin holds to (1e-5 m) and f32 rounding
/// (1e-6 m). A pin that slipped a tenth of a millimetre fails it.
fn pin_bound(c: &twill_client::Client, fabric: u32) -> f32 {
    let f = c.fabrics[&fabric].last_frame.as_ref().expect("a frame");
    let (lo, hi) = (
        f.grid_min.unwrap_or_default(),
        f.grid_max.unwrap_or_default(),
    );
    let half = |a: f32, b: f32| (b - a) / 131_070.0;
    let q = (half(lo.x, hi.x).powi(2) + half(lo.y, hi.y).powi(2) + half(lo.z, hi.z).powi(2)).sqrt();
    q + 1e-5 + 1e-6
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
        let bound = pin_bound(&c, id);
        assert!(
            dist(p, target) <= bound,
            "the pinned corner is at {p:?}, not {target:?} (bound {bound:e} m)"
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
        let bound = pin_bound(&c, id);
        assert!(
            dist(p, moved) <= bound,
            "the dragged corner is at {p:?}, not {moved:?} (bound {bound:e} m)"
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
                    seam: vec![],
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
                    seam: vec![],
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

/// Every weave kind through the API, each drawdown against one written out
/// here by hand (rows are picks, `1` warp up).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_weave_kind_reaches_the_fabric() -> Result<()> {
    within(60, async {
        let server = start(config()).await?;
        let mut c = editor(&server, "weaver").await?;
        let wif = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../server/sim/tests/data/wif/over-counts.wif"
        ))?;
        let cases: Vec<(&str, pb::Weave, Vec<&str>)> = vec![
            (
                "satin, 5 shafts, move 2",
                pb::Weave {
                    kind: pb::WeaveKind::Satin as i32,
                    shafts: 5,
                    r#move: 2,
                    ..Default::default()
                },
                vec!["10000", "00100", "00001", "01000", "00010"],
            ),
            (
                "basket 2",
                pb::Weave {
                    kind: pb::WeaveKind::Basket as i32,
                    basket_size: 2,
                    ..Default::default()
                },
                vec!["0011", "0011", "1100", "1100"],
            ),
            (
                "custom 3×2",
                pb::Weave {
                    kind: pb::WeaveKind::Custom as i32,
                    custom: Some(pb::Draft {
                        ends: 3,
                        picks: 2,
                        warp_up: vec![1, 1, 0, 0, 1, 0],
                        ..Default::default()
                    }),
                    ..Default::default()
                },
                vec!["110", "010"],
            ),
            (
                "ASCII",
                pb::Weave {
                    kind: pb::WeaveKind::Ascii as i32,
                    ascii: "#..\n.#.\n..#\n".into(),
                    ..Default::default()
                },
                vec!["100", "010", "001"],
            ),
            (
                "WIF, a 3/3 twill on six shafts",
                pb::Weave {
                    kind: pb::WeaveKind::Wif as i32,
                    wif,
                    ..Default::default()
                },
                vec!["111000", "011100", "001110", "000111", "100011", "110001"],
            ),
        ];
        for (what, weave, rows) in cases {
            let ack = c
                .ok(Command::CreateFabric(pb::CreateFabric {
                    name: what.into(),
                    warp_count: 12,
                    weft_count: 12,
                    weave: Some(weave),
                    ..Default::default()
                }))
                .await?;
            let d = ack.outcome.unwrap().fabric.unwrap().draft.unwrap();
            let got: Vec<String> = d
                .warp_up
                .chunks(d.ends as usize)
                .map(|r| r.iter().map(|&b| if b != 0 { '1' } else { '0' }).collect())
                .collect();
            assert_eq!(got, rows, "{what}");
            let id = ack_fabric(&c, what);
            c.ok(Command::RemoveFabric(pb::RemoveFabric { fabric_id: id }))
                .await?;
        }
        server.shutdown().await
    })
    .await
}

/// The id of the fabric named `name` this client knows.
fn ack_fabric(c: &twill_client::Client, name: &str) -> u32 {
    c.fabrics
        .values()
        .find(|f| f.info.name == name)
        .map(|f| f.info.fabric_id)
        .expect("the new fabric")
}
