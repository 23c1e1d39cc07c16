//! A panel cut to an outline over the wire (`CreateFabric.outline`): what
//! lies outside it reads as torn, takes no pin and no mend, and stays put
//! while the rest flutters; a reset keeps the cut; bad outlines are
//! refused naming the field.

use anyhow::Result;
use twill_client::Command;
use twill_e2e::*;
use twill_proto::v1 as pb;
use twill_proto::v1::ErrorCode;

use super::*;

/// A house upside down in the curtain's plane (x along s, y along t, m):
/// the rectangle of rows 0..=12 and a gable down to (0.115, 0.23).
const HOUSE: [f32; 10] = [0.0, 0.0, 0.23, 0.0, 0.23, 0.12, 0.115, 0.23, 0.0, 0.12];

fn panel(outline: &[f32]) -> Command {
    let Command::CreateFabric(c) = curtain() else {
        unreachable!()
    };
    Command::CreateFabric(pb::CreateFabric {
        name: "panel".into(),
        outline: outline.to_vec(),
        ..c
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panel_cut_to_an_outline_keeps_only_what_is_inside() -> Result<()> {
    within(120, async {
        let mut config = config();
        // On the GPU where one is found (llvmpipe counts where allowed).
        config.backend = twill_server::backend::BackendKind::Auto;
        let server = start(config).await?;
        let mut c = editor(&server, "cutter").await?;
        let ack = c.ok(panel(&HOUSE)).await?;
        let outcome = ack.outcome.unwrap();
        let id = outcome.fabric_id;
        let info = outcome.fabric.expect("the new fabric's info");
        assert_eq!(info.outline, HOUSE.to_vec());
        // The top edge pinned: all of row 0 lies on the outline.
        assert_eq!(info.pins.len(), M as usize);
        let torn = info.torn.clone().unwrap_or_default();
        // Wire link indices: weft t·(m − 1) + s, warp t·m + s.
        let weft = |s: u32, t: u32| t * (M - 1) + s;
        let warp = |s: u32, t: u32| t * M + s;
        // The rectangle's links stand; the gable's lower corners have none.
        for t in 0..=12 {
            for s in 0..M {
                assert!(
                    s + 1 == M || !torn.weft.contains(&weft(s, t)),
                    "weft ({s},{t}) torn"
                );
                if t < 12 {
                    assert!(!torn.warp.contains(&warp(s, t)), "warp ({s},{t}) torn");
                }
            }
        }
        for s in [0, M - 2] {
            assert!(
                torn.weft.contains(&weft(s, M - 1)),
                "weft ({s},{}) stands",
                M - 1
            );
        }
        assert!(torn.warp.contains(&warp(0, M - 2)) && torn.warp.contains(&warp(M - 1, M - 2)));
        // Nothing outside takes a pin or a mend.
        let e = refused(
            &mut c,
            Command::Pin(pb::Pin {
                fabric_id: id,
                s: 0,
                t: M - 1,
                ..Default::default()
            }),
        )
        .await?;
        assert_eq!(
            (code(&e), e.field.as_str()),
            (ErrorCode::OutOfRange, "s,t"),
            "{e:?}"
        );
        assert!(
            e.message.contains("outside the panel's outline"),
            "{}",
            e.message
        );
        let e = refused(
            &mut c,
            Command::Mend(pb::Mend {
                fabric_id: id,
                links: Some(pb::Links {
                    weft: vec![weft(0, M - 1)],
                    warp: vec![],
                    seam: vec![],
                }),
            }),
        )
        .await?;
        assert!(
            e.message.contains("outside the panel's outline"),
            "{}",
            e.message
        );
        // In a breeze the panel flutters; its missing corner does not move.
        c.ok(Command::SetWind(pb::SetWind {
            wind: Some(pb::Wind {
                velocity: cmd::v3(0.0, 0.0, 4.0),
                ..Default::default()
            }),
        }))
        .await?;
        c.ok(cmd::subscribe_all(0.0)).await?;
        let t0 = c.next_frame(id).await?;
        c.frame_at(id, t0 + 60).await?;
        let v = &c.fabrics[&id];
        let corner = v.point(0, M - 1).unwrap();
        assert!(
            dist(corner, [0.0, 1.5 - 0.23, 0.0]) < 2e-3,
            "the absent corner at {corner:?}"
        );
        let tip = v.point(11, M - 1).unwrap();
        assert!(
            dist(tip, [0.11, 1.5 - 0.23, 0.0]) > 0.01,
            "the gable's tip did not flutter: {tip:?}"
        );
        // A reset cuts it again.
        let ack = c.ok(Command::Reset(pb::Reset { fabric_id: id })).await?;
        let again = ack.outcome.unwrap().fabric.unwrap();
        assert_eq!(again.torn, info.torn);
        // Bad outlines, by field.
        let self_crossing = [0.0, 0.0, 0.2, 0.2, 0.2, 0.0, 0.0, 0.2];
        let nan = [0.0, 0.0, f32::NAN, 0.0, 0.1, 0.1];
        for bad in [
            &HOUSE[..9],
            &self_crossing[..],
            &nan[..],
            &[0.0, 0.0, 0.1, 0.0][..],
        ] {
            let e = refused(&mut c, panel(bad)).await?;
            assert_eq!(e.field, "create_fabric.outline", "{bad:?}: {e:?}");
        }
        server.shutdown().await
    })
    .await
}
