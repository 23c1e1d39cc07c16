//! A garment over the wire (`CreateGarment`): the authored skirt pattern
//! sewn in a live session, its panels and seams in `FabricInfo.garment`,
//! its stitches closing in the frames, torn and mended by seam link number
//! (`Links.seam`) with `LinkEdits` to everyone; bad patterns refused naming
//! the field.

use anyhow::Result;
use twill_client::Command;
use twill_e2e::*;
use twill_proto::v1 as pb;
use twill_proto::v1::ErrorCode;

use super::*;

fn skirt_json() -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../clients/patterns/skirt-2panel.json");
    std::fs::read_to_string(path).unwrap()
}

/// The skirt at 2 cm weave points: a live garment runs the faithful
/// solver, and these tests share two cores with the rest of the suite.
fn garment(pattern_json: String) -> Command {
    Command::CreateGarment(pb::CreateGarment {
        name: "skirt".into(),
        pattern_json,
        spacing_m: 0.02,
        ..Default::default()
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_garment_is_sewn_live_and_its_stitches_tear_and_mend_by_number() -> Result<()> {
    within(240, async {
        let server = start(config()).await?;
        let mut c = editor(&server, "tailor").await?;
        let mut other = viewer(&server, "onlooker").await?;
        let ack = c.ok(garment(skirt_json())).await?;
        let outcome = ack.outcome.unwrap();
        let id = outcome.fabric_id;
        let info = outcome.fabric.expect("the garment's info");
        let g = info.garment.clone().expect("FabricInfo.garment");
        let names: Vec<&str> = g.panels.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["front", "back"]);
        assert_eq!(g.seams.len(), 4);
        assert_eq!(g.sew_seconds, 1.0);
        let stitches: Vec<[u32; 2]> = (g.seams.iter())
            .flat_map(|s| s.ends.chunks_exact(2).map(|e| [e[0], e[1]]))
            .collect();
        assert!(stitches.len() > 50, "{} stitches", stitches.len());
        assert!(info.torn.unwrap_or_default().seam.is_empty());
        // The stitches close in the frames, from ~20 cm apart.
        c.ok(cmd::subscribe_all(0.0)).await?;
        let m = info.warp_count;
        let gap = |c: &Client| {
            let v = &c.fabrics[&id];
            (stitches.iter())
                .map(|&[a, b]| {
                    dist(
                        v.point(a % m, a / m).unwrap(),
                        v.point(b % m, b / m).unwrap(),
                    )
                })
                .fold(0.0f32, f32::max)
        };
        let t0 = c.next_frame(id).await?;
        let open = gap(&c);
        c.frame_at(id, t0.max(72) + 6).await?;
        let sewn = gap(&c);
        assert!(open > 0.1 && sewn < 3e-3, "open {open} m, sewn {sewn} m");
        // Torn by number: the ack and everyone's LinkEdits name them.
        let tear = Command::Tear(pb::Tear {
            fabric_id: id,
            how: Some(pb::tear::How::Links(pb::Links {
                seam: vec![0, 1, 2],
                ..Default::default()
            })),
        });
        let torn = c.ok(tear).await?.outcome.unwrap().torn.unwrap();
        assert_eq!(torn.seam, [0, 1, 2]);
        assert!(torn.weft.is_empty() && torn.warp.is_empty());
        let deadline = tokio::time::Instant::now() + std::time::Duration::from_secs(30);
        while other.fabrics.get(&id).is_none_or(|v| v.torn_seam.len() < 3) {
            tokio::time::timeout_at(deadline, other.next()).await??;
        }
        let mend = Command::Mend(pb::Mend {
            fabric_id: id,
            links: Some(pb::Links {
                seam: vec![1],
                ..Default::default()
            }),
        });
        assert_eq!(c.ok(mend).await?.outcome.unwrap().mended.unwrap().seam, [1]);
        // A stitch past the last is refused, naming the field.
        let e = refused(
            &mut c,
            Command::Tear(pb::Tear {
                fabric_id: id,
                how: Some(pb::tear::How::Links(pb::Links {
                    seam: vec![stitches.len() as u32],
                    ..Default::default()
                })),
            }),
        )
        .await?;
        assert_eq!(
            (code(&e), e.field.as_str()),
            (ErrorCode::OutOfRange, "tear.links.seam"),
            "{e:?}"
        );
        Ok(())
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_patterns_are_refused_naming_the_panel_edge_or_stitch() -> Result<()> {
    within(60, async {
        let server = start(config()).await?;
        let mut c = editor(&server, "tailor").await?;
        let skirt: serde_json::Value = serde_json::from_str(&skirt_json())?;
        let edited = |edit: &dyn Fn(&mut serde_json::Value)| {
            let mut v = skirt.clone();
            edit(&mut v);
            garment(v.to_string())
        };
        let cases: Vec<(Command, &str)> = vec![
            (
                garment("{ not json".into()),
                "create_garment.pattern_json.(file)",
            ),
            (
                edited(&|v| v["pattern"]["stitches"][0][1]["panel"] = "sleeve".into()),
                "create_garment.pattern_json.stitches[0][1].panel",
            ),
            (
                edited(&|v| v["pattern"]["stitches"][1][0]["edge"] = 9.into()),
                "create_garment.pattern_json.stitches[1][0].edge",
            ),
            (
                // An open outline: the last edge does not come back to the first vertex.
                edited(&|v| v["pattern"]["panels"]["front"]["edges"][5]["endpoints"][1] = 1.into()),
                "create_garment.pattern_json.panels.front.edges[5]",
            ),
            (
                // A bow tie: two vertices swapped cross the outline.
                edited(&|v| {
                    let p = &mut v["pattern"]["panels"]["back"]["vertices"];
                    let a = p[0].clone();
                    p[0] = p[1].clone();
                    p[1] = a;
                }),
                "create_garment.pattern_json.panels.back",
            ),
            (
                // The hem far wider than the edge it is sewn to.
                edited(&|v| {
                    v["pattern"]["panels"]["front"]["vertices"][1] = serde_json::json!([25, -80])
                }),
                "create_garment.pattern_json.stitches[0]",
            ),
        ];
        for (command, field) in cases {
            let e = refused(&mut c, command).await?;
            assert_eq!(
                (code(&e), e.field.as_str()),
                (ErrorCode::InvalidArgument, field),
                "{e:?}"
            );
        }
        // The session goes on: a good one after them is acked.
        c.ok(garment(skirt_json())).await?;
        Ok(())
    })
    .await
}

/// A subscriber asking for fit maps gets one after each of the garment's
/// frames (and none of another fabric): five planes of a value per weave
/// point, whose weft strain is what the client measures itself from the
/// frame's decoded positions of the same tick.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_garments_fit_map_streams_with_its_frames() -> Result<()> {
    within(240, async {
        let server = start(config()).await?;
        let mut c = editor(&server, "tailor").await?;
        let outcome = c.ok(garment(skirt_json())).await?.outcome.unwrap();
        let id = outcome.fabric_id;
        let m = outcome.fabric.as_ref().unwrap().warp_count;
        let spacing = outcome.fabric.as_ref().unwrap().warp_spacing_m;
        c.ok(Command::Subscribe(pb::Subscribe {
            rate_hz: 10.0,
            fit_map: true,
            ..Default::default()
        }))
        .await?;
        // Sewn, then a fit map of the same tick as the last frame.
        let t0 = c.next_frame(id).await?;
        c.frame_at(id, t0.max(70)).await?;
        let deadline = tokio::time::Instant::now() + std::time::Duration::from_secs(60);
        let (tick, planes) = loop {
            tokio::time::timeout_at(deadline, c.next()).await??;
            let v = &c.fabrics[&id];
            if let (Some((tick, planes)), Some(f)) = (&v.fit, &v.last_frame)
                && *tick == f.tick
                && *tick > 70
            {
                break (*tick, planes.clone());
            }
        };
        let v = &c.fabrics[&id];
        let n = v.info.weft_count;
        assert_eq!(planes.len(), 5);
        assert!(planes.iter().all(|p| p.len() == (m * n) as usize));
        // At each weave point with both its weft links intact, the mean of
        // their strains as the client measures them from the frame.
        let weft = |s: u32, t: u32| !v.torn_weft.contains(&(t * (m - 1) + s));
        let strain = |s: u32, t: u32| {
            dist(v.point(s, t).unwrap(), v.point(s + 1, t).unwrap()) / spacing - 1.0
        };
        let (mut off, mut count) = (0.0f64, 0u32);
        for t in 0..n {
            for s in 1..m - 1 {
                if weft(s - 1, t) && weft(s, t) {
                    let own = 0.5 * (strain(s - 1, t) + strain(s, t));
                    off += (own - planes[1][(t * m + s) as usize]).abs() as f64;
                    count += 1;
                }
            }
        }
        let off = off / count as f64;
        // Positions come quantized (16 bits over the frame's box): a 1 cm
        // link's strain reads to about 0.1 %.
        assert!(
            count > 300 && off < 2e-3,
            "tick {tick}: the map's weft strain is {off} off the client's own over {count} points"
        );
        // Only garments have fit maps: the demo curtain never gets one.
        assert!(c.fabrics.values().filter(|f| f.fit.is_some()).count() == 1);
        Ok(())
    })
    .await
}
