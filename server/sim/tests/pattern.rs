//! Sewing patterns in the GarmentCode JSON format: every field read, the
//! curved edges' areas against their closed forms, the 3D placement, both
//! units, and each kind of bad input refused by the path of its field.

use twill_sim::pattern::{Curve, Pattern, PatternError, parse_pattern};

const SKIRT: &str = include_str!("data/patterns/skirt.json");

fn area_cm2(p: &Pattern, panel: &str) -> f64 {
    p.panel(panel)
        .unwrap()
        .outline(p.units_in_meter)
        .signed_area()
        * 1e4
}

#[test]
fn a_two_panel_skirt_reads_with_every_field() {
    let p = parse_pattern(SKIRT).unwrap();
    assert_eq!(p.units_in_meter, 100.0);
    assert_eq!(p.panels.len(), 2);
    // In the file's panel_order, not by name.
    assert_eq!(p.panels[0].name, "front");
    let (front, back) = (p.panel("front").unwrap(), p.panel("back").unwrap());
    assert_eq!(front.edges.len(), 4);
    assert_eq!(front.edges[0].label.as_deref(), Some("hem"));
    assert_eq!(back.label.as_deref(), Some("back of the skirt"));
    // The older [cx, cy] curvature and the typed quadratic are one curve.
    assert_eq!(front.edges[2].curve, Curve::Quadratic([0.5, 0.05]));
    assert_eq!(back.edges[2].curve, front.edges[2].curve);
    assert_eq!(back.rotation_deg, [0.0, 180.0, 0.0]);
    // A trapezoid (50 and 40 cm, 60 high) less the waist's parabolic
    // segment, which bulges inward: cy·L²/3 = 0.05·40²/3.
    let expect = 0.5 * (50.0 + 40.0) * 60.0 - 0.05 * 1600.0 / 3.0;
    for name in ["front", "back"] {
        let a = area_cm2(&p, name);
        assert!(
            (a / expect - 1.0).abs() < 1e-4,
            "{name}: {a} cm² against {expect}"
        );
    }
    // Stitches, in order, the second start to start.
    assert_eq!(p.stitches.len(), 2);
    assert_eq!(
        (p.stitches[0].a.panel.as_str(), p.stitches[0].a.edge),
        ("front", 1)
    );
    assert_eq!(
        (p.stitches[0].b.panel.as_str(), p.stitches[0].b.edge),
        ("back", 3)
    );
    assert!(!p.stitches[0].right_wrong && p.stitches[1].right_wrong);
    // Placement: the back turned half about y, both 40 cm up.
    let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9);
    let corner = [0.25, 0.0];
    assert!(close(front.to_world(corner, 100.0), [0.25, 0.4, 0.15]));
    assert!(close(back.to_world(corner, 100.0), [-0.25, 0.4, -0.15]));
    // The side seams are as long as each other.
    let o = front.outline(100.0);
    assert!((o.edge_length(1) - back.outline(100.0).edge_length(3)).abs() < 1e-12);
    assert!((o.edge_length(1) - (0.05f64.powi(2) + 0.6f64.powi(2)).sqrt()).abs() < 1e-12);
}

#[test]
fn rotations_apply_as_rz_ry_rx() {
    let p =
        parse_pattern(&SKIRT.replacen("\"rotation\": [0, 0, 0]", "\"rotation\": [90, 90, 0]", 1))
            .unwrap();
    let front = p.panel("front").unwrap();
    let moved = |q: [f64; 2]| {
        let w = front.to_world(q, 100.0);
        [w[0], w[1] - 0.4, w[2] - 0.15]
    };
    let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
    // x stays under Rx, then Ry turns it to −z; y goes to z under Rx, then
    // to x under Ry. (Rx·Ry·Rz would send x to y.)
    assert!(
        close(moved([0.01, 0.0]), [0.0, 0.0, -0.01]),
        "{:?}",
        moved([0.01, 0.0])
    );
    assert!(
        close(moved([0.0, 0.01]), [0.01, 0.0, 0.0]),
        "{:?}",
        moved([0.0, 0.01])
    );
}

#[test]
fn units_in_meter_scale_every_length() {
    let p = parse_pattern(&SKIRT.replace("\"units_in_meter\": 100", "\"units_in_meter\": 300"))
        .unwrap();
    let q = parse_pattern(SKIRT).unwrap();
    let (a, b) = (area_cm2(&p, "front"), area_cm2(&q, "front"));
    // The flattening tolerance is in metres, so a third of the size is
    // flattened a little less finely (relative error ~1.5e-4 here).
    assert!((a * 9.0 / b - 1.0).abs() < 5e-4, "{a} × 9 against {b}");
    let t = p
        .panel("front")
        .unwrap()
        .to_world([0.0, 0.0], p.units_in_meter);
    assert!((t[1] - 0.4 / 3.0).abs() < 1e-12 && (t[2] - 0.05).abs() < 1e-12);
}

/// A 20 × 20 square whose edge `edge` has `curvature`.
fn square(edge: usize, curvature: &str) -> String {
    let edges: Vec<String> = [[0, 1], [1, 2], [2, 3], [3, 0]]
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let c = if i == edge {
                format!(", \"curvature\": {curvature}")
            } else {
                String::new()
            };
            format!("{{\"endpoints\": [{}, {}]{c}}}", e[0], e[1])
        })
        .collect();
    format!(
        r#"{{"pattern": {{"panels": {{"p": {{"vertices": [[0, 0], [20, 0], [20, 20], [0, 20]], "edges": [{}]}}}}, "stitches": []}}, "properties": {{"units_in_meter": 100}}}}"#,
        edges.join(", ")
    )
}

#[test]
fn arcs_bulge_to_the_side_they_name_and_cubics_enclose_their_closed_form() {
    let half_disc = std::f64::consts::PI * 100.0 / 2.0;
    // The top edge runs from (20, 20) to (0, 20): its right is outward.
    for (params, expect) in [
        ("[10, 0, 1]", 400.0 + half_disc),
        ("[10, false, false]", 400.0 - half_disc),
    ] {
        let p = parse_pattern(&square(
            2,
            &format!(r#"{{"type": "circle", "params": {params}}}"#),
        ))
        .unwrap();
        let a = area_cm2(&p, "p");
        assert!(
            (a / expect - 1.0).abs() < 1e-3,
            "arc {params}: {a} cm² against {expect}"
        );
    }
    // Control points 2 cm into the square at a third and two thirds: the
    // curve y = 3H·t(1 − t) cuts H·L/2 = 20 cm² off.
    let p = parse_pattern(&square(
        0,
        r#"{"type": "cubic", "params": [[0.3333333333, 0.1], [0.6666666667, 0.1]]}"#,
    ))
    .unwrap();
    let a = area_cm2(&p, "p");
    assert!((a / 380.0 - 1.0).abs() < 3e-4, "cubic: {a} cm²");
}

fn refused(text: &str) -> PatternError {
    parse_pattern(text).expect_err("refused")
}

#[test]
fn bad_patterns_are_refused_naming_the_field() {
    let open = SKIRT.replacen(
        "{\"endpoints\": [3, 0], \"label\": \"left_side\"}",
        "{\"endpoints\": [3, 1]}",
        1,
    );
    let e = refused(&open);
    assert_eq!(e.at, "panels.front.edges[3]", "{e}");
    assert!(
        e.message
            .contains("open: it ends at vertex 1 and edge 0 starts at vertex 0"),
        "{e}"
    );

    let bow_tie = SKIRT.replacen(
        "[[-25, 0], [25, 0], [20, 60], [-20, 60]]",
        "[[-25, 0], [25, 60], [20, 0], [-20, 60]]",
        1,
    );
    let e = refused(&bow_tie);
    assert_eq!(e.at, "panels.front", "{e}");
    assert!(e.message.contains("not a simple polygon"), "{e}");

    let e = refused(&SKIRT.replacen(
        "\"panel\": \"back\", \"edge\": 3",
        "\"panel\": \"sleeve\", \"edge\": 3",
        1,
    ));
    assert_eq!(
        (e.at.as_str(), e.message.as_str()),
        ("stitches[0][1].panel", "no panel \"sleeve\"")
    );
    let e = refused(&SKIRT.replacen(
        "\"panel\": \"back\", \"edge\": 3",
        "\"panel\": \"back\", \"edge\": 9",
        1,
    ));
    assert_eq!(e.at, "stitches[0][1].edge", "{e}");

    let e = refused(&SKIRT.replacen("[-25, 0]", "[\"NaN\", 0]", 1));
    assert_eq!(e.at, "panels.front.vertices[0][0]", "{e}");
    let e = refused(&SKIRT.replacen("[-25, 0]", "[-25, 1e999]", 1));
    assert_eq!(e.at, "(file)", "an unreadable number is not JSON: {e}");

    let e = refused(&SKIRT.replacen("\"type\": \"quadratic\"", "\"type\": \"spline\"", 1));
    assert_eq!(e.at, "panels.front.edges[2].curvature.type", "{e}");
    let e = refused(&SKIRT.replacen("\"units_in_meter\": 100", "\"units_in_meter\": 0", 1));
    assert_eq!(e.at, "properties.units_in_meter", "{e}");

    // A 60 cm side sewn to a 20 cm square's edge: refused, with both lengths.
    let mut v: serde_json::Value = serde_json::from_str(SKIRT).unwrap();
    let square: serde_json::Value = serde_json::from_str(&square(9, "null")).unwrap();
    v["pattern"]["panels"]["pocket"] = square["pattern"]["panels"]["p"].clone();
    v["pattern"]["stitches"][0][1] = serde_json::json!({"panel": "pocket", "edge": 0});
    let e = refused(&v.to_string());
    assert_eq!(e.at, "stitches[0]", "{e}");
    assert!(e.message.contains("60.2 and 20.0 cm"), "{e}");
}

/// Exporters that write `"curvature_coords": "absolute"` give control
/// points in panel coordinates: the same waist, written that way, is the
/// same outline; `properties` inside `pattern` is read too.
#[test]
fn absolute_curvature_coordinates_are_the_same_curve() {
    // The waist runs (20, 60) → (−20, 60); relative (0.5, 0.05) is the
    // point (0, 58) of the panel.
    let absolute = SKIRT
        .replace("\"params\": [[0.5, 0.05]]", "\"params\": [[0, 58]]")
        .replace("\"curvature\": [0.5, 0.05]", "\"curvature\": [0, 58]")
        .replace(
            "\"curvature_coords\": \"relative\"",
            "\"curvature_coords\": \"absolute\"",
        );
    let (a, r) = (
        parse_pattern(&absolute).unwrap(),
        parse_pattern(SKIRT).unwrap(),
    );
    for name in ["front", "back"] {
        let (ca, cr) = (
            a.panel(name).unwrap().edges[2].curve,
            r.panel(name).unwrap().edges[2].curve,
        );
        let (Curve::Quadratic(pa), Curve::Quadratic(pr)) = (ca, cr) else {
            panic!("{ca:?} {cr:?}")
        };
        assert!(
            (pa[0] - pr[0]).abs() < 1e-12 && (pa[1] - pr[1]).abs() < 1e-12,
            "{pa:?} {pr:?}"
        );
    }
    let mut v: serde_json::Value = serde_json::from_str(SKIRT).unwrap();
    let props = v["properties"].take();
    v.as_object_mut().unwrap().remove("properties");
    v["pattern"]["properties"] = props;
    v["pattern"]["properties"]["units_in_meter"] = 300.into();
    assert_eq!(parse_pattern(&v.to_string()).unwrap().units_in_meter, 300.0);
    let e = parse_pattern(&SKIRT.replace(
        "\"curvature_coords\": \"relative\"",
        "\"curvature_coords\": \"polar\"",
    ))
    .unwrap_err();
    assert_eq!(e.at, "properties.curvature_coords", "{e}");
}
