//! WIF import: the Weaving Information File format (WIF 1.1), an INI file that
//! describes a loom setup. We compute the drawdown `W(s,t)` from it:
//!
//! - `[THREADING]` `end=shaft[,shaft…]`: which shafts carry each warp end;
//! - `[TIEUP]` `treadle=shaft[,…]` with `[TREADLING]` `pick=treadle[,…]`, or
//!   `[LIFTPLAN]` `pick=shaft[,…]` directly (a dobby): which shafts each pick
//!   activates;
//! - `[WEAVING]` `Rising Shed`: with a rising shed the activated shafts go
//!   up; with a sinking shed they go down and the others are up;
//! - a warp end is on top (`W = 1`) at a pick when any of its shafts is up;
//! - `[COLOR TABLE]` with `[COLOR PALETTE]` `Range`, `[WARP COLORS]`,
//!   `[WEFT COLORS]` and the default `Color` of `[WARP]`/`[WEFT]`: yarn colours.
//!
//! Ends and picks are numbered from 1 in the file; end 1 becomes `s = 0`,
//! pick 1 becomes `t = 0`. The INI syntax is rust-ini's; the meaning of every
//! section is ours, since no crate implements WIF.

use ini::{Ini, Properties};

use crate::draft::{Draft, MAX_DRAFT_REPEAT, Rgb};
use crate::error::{WifError, WifResult};

/// Most shafts or treadles a loom in a WIF may have.
pub const MAX_SHAFTS: usize = 256;

/// Parse a WIF file's text into a draft: one repeat of its full drawdown,
/// `WARP Threads` ends by `WEFT Threads` picks, with its yarn colours.
pub fn parse_wif(text: &str) -> WifResult<Draft> {
    let ini = Ini::load_from_str(text).map_err(|e| WifError::Syntax(e.to_string()))?;
    let section = |name: &str| ini.section(Some(name));
    let require = |name: &str| {
        section(name).ok_or_else(|| WifError::MissingSection {
            section: name.to_owned(),
        })
    };

    require("WIF")?;
    if let Some(contents) = section("CONTENTS") {
        for (key, value) in contents.iter() {
            if parse_bool("CONTENTS", key, value)? && section(key).is_none() {
                return Err(WifError::MissingSection {
                    section: key.to_uppercase(),
                });
            }
        }
    }

    let weaving = require("WEAVING")?;
    let shafts = get_count(weaving, "WEAVING", "Shafts", MAX_SHAFTS)?;
    let rising = match weaving.get("Rising Shed") {
        Some(v) => parse_bool("WEAVING", "Rising Shed", v)?,
        None => true,
    };
    let warp = require("WARP")?;
    let weft = require("WEFT")?;
    let ends = get_count(warp, "WARP", "Threads", MAX_DRAFT_REPEAT)?;
    let picks = get_count(weft, "WEFT", "Threads", MAX_DRAFT_REPEAT)?;

    let threading = index_lists(require("THREADING")?, "THREADING", ends, shafts)?;

    // Shafts activated per pick, from a liftplan or from tie-up + treadling.
    let activated: Vec<Vec<usize>> = if let Some(liftplan) = section("LIFTPLAN") {
        index_lists(liftplan, "LIFTPLAN", picks, shafts)?
    } else {
        let treadles = get_count(weaving, "WEAVING", "Treadles", MAX_SHAFTS)?;
        let tieup = index_lists(require("TIEUP")?, "TIEUP", treadles, shafts)?;
        let treadling = index_lists(require("TREADLING")?, "TREADLING", picks, treadles)?;
        treadling
            .iter()
            .map(|pressed| {
                let mut shafts: Vec<usize> = pressed
                    .iter()
                    .flat_map(|&tr| tieup[tr - 1].iter().copied())
                    .collect();
                shafts.sort_unstable();
                shafts.dedup();
                shafts
            })
            .collect()
    };

    let mut bits = vec![0u8; ends * picks];
    for (t, active) in activated.iter().enumerate() {
        let mut up = vec![!rising; shafts + 1];
        for &shaft in active {
            up[shaft] = rising;
        }
        for (s, on) in threading.iter().enumerate() {
            bits[t * ends + s] = u8::from(on.iter().any(|&shaft| up[shaft]));
        }
    }
    let mut draft = Draft::custom(ends, picks, &bits)?;

    let table = colour_table(&ini)?;
    draft.warp_colours = thread_colours(&ini, "WARP", "WARP COLORS", ends, &table, Rgb::INDIGO)?;
    draft.weft_colours = thread_colours(&ini, "WEFT", "WEFT COLORS", picks, &table, Rgb::WHITE)?;
    Ok(draft)
}

fn parse_bool(section: &str, key: &str, value: &str) -> WifResult<bool> {
    match value.trim().to_ascii_lowercase().as_str() {
        "true" | "yes" | "on" | "1" => Ok(true),
        "false" | "no" | "off" | "0" => Ok(false),
        other => Err(WifError::bad(
            section,
            key,
            format!("{other:?} is not a boolean (true/false, yes/no, on/off, 1/0)"),
        )),
    }
}

fn parse_uint(section: &str, key: &str, value: &str) -> WifResult<usize> {
    value.trim().parse::<usize>().map_err(|_| {
        WifError::bad(
            section,
            key,
            format!("{:?} is not a whole number", value.trim()),
        )
    })
}

fn get_count(props: &Properties, section: &str, key: &str, max: usize) -> WifResult<usize> {
    let value = props
        .get(key)
        .ok_or_else(|| WifError::bad(section, key, "is missing"))?;
    let n = parse_uint(section, key, value)?;
    if n == 0 || n > max {
        return Err(WifError::bad(
            section,
            key,
            format!("{n} is outside 1..={max}"),
        ));
    }
    Ok(n)
}

/// A section of `index=a,b,c` lines (1-based indices on both sides) as a list
/// per index `1..=count`, each value checked against `1..=max_value`.
/// Missing lines mean an empty list (an unthreaded end, a pick with no treadle).
fn index_lists(
    props: &Properties,
    section: &str,
    count: usize,
    max_value: usize,
) -> WifResult<Vec<Vec<usize>>> {
    let mut lists = vec![Vec::new(); count];
    for (key, value) in props.iter() {
        let index = parse_uint(section, key, key)?;
        if index == 0 || index > count {
            return Err(WifError::bad(
                section,
                key,
                format!("index {index} is outside 1..={count}"),
            ));
        }
        for item in value.split(',').map(str::trim).filter(|v| !v.is_empty()) {
            let v = parse_uint(section, key, item)?;
            if v == 0 || v > max_value {
                return Err(WifError::bad(
                    section,
                    key,
                    format!("{v} is outside 1..={max_value}"),
                ));
            }
            lists[index - 1].push(v);
        }
    }
    Ok(lists)
}

fn colour_table(ini: &Ini) -> WifResult<Vec<Option<Rgb>>> {
    let Some(table) = ini.section(Some("COLOR TABLE")) else {
        return Ok(Vec::new());
    };
    let (lo, hi) = match ini
        .section(Some("COLOR PALETTE"))
        .and_then(|p| p.get("Range"))
    {
        Some(range) => {
            let parts: Vec<&str> = range.split(',').map(str::trim).collect();
            if parts.len() != 2 {
                return Err(WifError::bad(
                    "COLOR PALETTE",
                    "Range",
                    "expected two numbers, lo,hi",
                ));
            }
            let lo = parse_uint("COLOR PALETTE", "Range", parts[0])?;
            let hi = parse_uint("COLOR PALETTE", "Range", parts[1])?;
            if hi <= lo {
                return Err(WifError::bad("COLOR PALETTE", "Range", "hi must exceed lo"));
            }
            (lo, hi)
        }
        None => (0, 255),
    };
    let mut colours: Vec<Option<Rgb>> = Vec::new();
    for (key, value) in table.iter() {
        let index = parse_uint("COLOR TABLE", key, key)?;
        if index == 0 || index > 65_536 {
            return Err(WifError::bad(
                "COLOR TABLE",
                key,
                "colour index outside 1..=65536",
            ));
        }
        let parts: Vec<&str> = value.split(',').map(str::trim).collect();
        if parts.len() != 3 {
            return Err(WifError::bad("COLOR TABLE", key, "expected r,g,b"));
        }
        let mut rgb = [0u8; 3];
        for (c, part) in rgb.iter_mut().zip(&parts) {
            let v = parse_uint("COLOR TABLE", key, part)?;
            if v < lo || v > hi {
                return Err(WifError::bad(
                    "COLOR TABLE",
                    key,
                    format!("{v} is outside the palette range {lo}..={hi}"),
                ));
            }
            *c = (((v - lo) as f32 / (hi - lo) as f32) * 255.0).round() as u8;
        }
        if colours.len() < index {
            colours.resize(index, None);
        }
        colours[index - 1] = Some(Rgb(rgb));
    }
    Ok(colours)
}

fn lookup_colour(table: &[Option<Rgb>], section: &str, key: &str, value: &str) -> WifResult<Rgb> {
    let index = parse_uint(section, key, value)?;
    table
        .get(index.wrapping_sub(1))
        .copied()
        .flatten()
        .ok_or_else(|| {
            WifError::bad(
                section,
                key,
                format!("colour {index} is not in the COLOR TABLE"),
            )
        })
}

fn thread_colours(
    ini: &Ini,
    threads_section: &str,
    colours_section: &str,
    count: usize,
    table: &[Option<Rgb>],
    fallback: Rgb,
) -> WifResult<Vec<Rgb>> {
    let default = match ini
        .section(Some(threads_section))
        .and_then(|p| p.get("Color"))
    {
        Some(v) => lookup_colour(table, threads_section, "Color", v)?,
        None => fallback,
    };
    let mut colours = vec![default; count];
    if let Some(props) = ini.section(Some(colours_section)) {
        for (key, value) in props.iter() {
            let index = parse_uint(colours_section, key, key)?;
            if index == 0 || index > count {
                return Err(WifError::bad(
                    colours_section,
                    key,
                    format!("thread {index} is outside 1..={count}"),
                ));
            }
            colours[index - 1] = lookup_colour(table, colours_section, key, value)?;
        }
    }
    Ok(colours)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::draft::TwillDirection;

    const TWILL: &str = include_str!("../tests/data/twill-2-2-treadled.wif");
    const LIFTPLAN: &str = include_str!("../tests/data/twill-3-1-liftplan.wif");
    const SINKING: &str = include_str!("../tests/data/plain-sinking-shed.wif");

    #[test]
    fn treadled_two_two_twill_gives_the_twill_drawdown() {
        let d = parse_wif(TWILL).unwrap();
        assert_eq!((d.ends(), d.picks()), (8, 8));
        let expected = Draft::twill(2, 2, TwillDirection::Right).unwrap();
        for t in 0..8 {
            for s in 0..8 {
                assert_eq!(
                    d.get(s, t),
                    expected.get(s, t),
                    "at ({s},{t})\n{}",
                    d.to_ascii()
                );
            }
        }
        // Colours: warp alternates navy/white by the WARP COLORS section,
        // weft uses the default colour of [WEFT]; range 0..999 scaled to 0..255.
        assert_eq!(d.warp_colours[0], Rgb([0, 0, 128]));
        assert_eq!(d.warp_colours[1], Rgb([255, 255, 255]));
        assert_eq!(d.weft_colours, vec![Rgb([255, 255, 255]); 8]);
    }

    #[test]
    fn liftplan_gives_denim_twill() {
        let d = parse_wif(LIFTPLAN).unwrap();
        assert_eq!(
            d.to_ascii(),
            Draft::twill(3, 1, TwillDirection::Right)
                .unwrap()
                .to_ascii()
        );
    }

    #[test]
    fn sinking_shed_inverts_the_tieup() {
        let d = parse_wif(SINKING).unwrap();
        assert_eq!(d.to_ascii(), Draft::plain().to_ascii());
    }

    fn check_err(text: &str, expected: &str) {
        let err = parse_wif(text).unwrap_err().to_string();
        assert!(err.contains(expected), "expected {expected:?} in {err:?}");
    }

    #[test]
    fn malformed_files_name_section_and_key() {
        check_err("[WIF]\nVersion=1.1\n", "[WEAVING] is missing");
        check_err(
            &TWILL.replace("Shafts=4", "Shafts=four"),
            "[WEAVING] Shafts",
        );
        check_err(
            &TWILL.replace("Threads=8\nColor=2", "Threads=0\nColor=2"),
            "[WARP] Threads",
        );
        check_err(
            &TWILL.replace("[THREADING]\n1=1", "[THREADING]\n1=9"),
            "[THREADING] 1: 9 is outside 1..=4",
        );
        check_err(
            &TWILL.replace("[THREADING]\n1=1", "[THREADING]\n99=1"),
            "[THREADING] 99",
        );
        check_err(
            &TWILL.replace("Rising Shed=true", "Rising Shed=maybe"),
            "[WEAVING] Rising Shed",
        );
        check_err(
            &TWILL.replace("[TREADLING]\n1=1", "[TREADLING]\n1=7"),
            "[TREADLING] 1",
        );
        check_err(&TWILL.replace("1=0,0,500", "1=0,0,5000"), "[COLOR TABLE] 1");
        check_err(
            &TWILL.replace("[WARP COLORS]\n1=1", "[WARP COLORS]\n1=42"),
            "[WARP COLORS] 1: colour 42",
        );
        check_err(&TWILL.replace("[TIEUP]", "[TIE UP]"), "TIEUP");
        check_err("not ini at all [", "not valid INI");
    }
}
