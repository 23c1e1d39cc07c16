//! Yarn colours of a WIF file: `[COLOR PALETTE]` `Range`, `[COLOR TABLE]`,
//! the default `Color` of `[WARP]`/`[WEFT]` and `[WARP COLORS]`/`[WEFT
//! COLORS]`. Colours only colour the fabric, so nothing here refuses a
//! file: what does not read is a warning and a default colour.

use super::WifWarning;
use super::ini::{Ini, list, strip_comment};
use crate::draft::Rgb;

/// The first number of a value (`2`, or an older `2,R,G,B`).
fn first_number(value: &str) -> Option<usize> {
    strip_comment(value).split(',').next()?.trim().parse().ok()
}

/// The colour table, by index from 1 (`None`: not given or unreadable).
pub(super) fn table(ini: &Ini, w: &mut Vec<WifWarning>) -> Vec<Option<Rgb>> {
    let Some(table) = ini.section("COLOR TABLE") else {
        return Vec::new();
    };
    let mut entries: Vec<(usize, String, [usize; 3])> = Vec::new();
    let mut unreadable = Vec::new();
    for e in table.entries() {
        let index = e
            .key
            .trim()
            .parse::<usize>()
            .ok()
            .filter(|i| (1..=65_536).contains(i));
        let rgb: Vec<usize> = strip_comment(&e.value)
            .split(',')
            .filter_map(|p| p.trim().parse().ok())
            .collect();
        match (index, rgb.as_slice()) {
            (Some(i), &[r, g, b]) => entries.push((i, e.key.clone(), [r, g, b])),
            _ => unreadable.push(e.key.clone()),
        }
    }
    if !unreadable.is_empty() {
        w.push(WifWarning::new(
            "COLOR TABLE",
            &unreadable[0],
            format!(
                "entries that are not index=r,g,b ignored ({})",
                list(&unreadable)
            ),
        ));
    }
    let top = entries.iter().flat_map(|e| e.2).max().unwrap_or(0);
    let range = ini.section("COLOR PALETTE").and_then(|p| p.get("Range"));
    let (lo, hi) = match range.map(|r| {
        let parts: Vec<usize> = r.split(',').filter_map(|p| p.trim().parse().ok()).collect();
        parts
    }) {
        Some(p) if p.len() == 2 && p[1] > p[0] => (p[0], p[1]),
        Some(_) => {
            w.push(WifWarning::new(
                "COLOR PALETTE",
                "Range",
                format!(
                    "{:?} is not lo,hi: read as 0,{}",
                    range.unwrap_or(""),
                    top.max(255)
                ),
            ));
            (0, top.max(255))
        }
        None if top > 255 => {
            w.push(WifWarning::new(
                "COLOR PALETTE",
                "Range",
                format!("missing, and the table goes to {top}: read as 0,{top}"),
            ));
            (0, top)
        }
        None => (0, 255),
    };
    let mut colours: Vec<Option<Rgb>> = Vec::new();
    let mut outside = Vec::new();
    for (index, key, rgb) in entries {
        if rgb.iter().any(|&v| v < lo || v > hi) {
            outside.push(key);
            continue;
        }
        let scale = |v: usize| (((v - lo) as f32 / (hi - lo) as f32) * 255.0).round() as u8;
        if colours.len() < index {
            colours.resize(index, None);
        }
        colours[index - 1] = Some(Rgb([scale(rgb[0]), scale(rgb[1]), scale(rgb[2])]));
    }
    if !outside.is_empty() {
        w.push(WifWarning::new(
            "COLOR TABLE",
            &outside[0],
            format!(
                "outside the palette range {lo}..={hi}: ignored ({})",
                list(&outside)
            ),
        ));
    }
    colours
}

/// The colour of each of `count` ends (or picks): the default of
/// `threads_section`, then `colours_section`'s entries over it.
pub(super) fn threads(
    ini: &Ini,
    (threads_section, colours_section): (&str, &str),
    count: usize,
    table: &[Option<Rgb>],
    fallback: Rgb,
    w: &mut Vec<WifWarning>,
) -> Vec<Rgb> {
    let lookup = |value: &str| {
        first_number(value).and_then(|i| table.get(i.wrapping_sub(1)).copied().flatten())
    };
    let default = match ini.section(threads_section).and_then(|p| p.get("Color")) {
        Some(v) => lookup(v).unwrap_or_else(|| {
            w.push(WifWarning::new(
                threads_section,
                "Color",
                format!("{v:?} is not a colour of the COLOR TABLE: the default colour is used"),
            ));
            fallback
        }),
        None => fallback,
    };
    let mut colours = vec![default; count];
    let Some(props) = ini.section(colours_section) else {
        return colours;
    };
    let mut unreadable = Vec::new();
    for e in props.entries() {
        let index = e
            .key
            .trim()
            .parse::<usize>()
            .ok()
            .filter(|i| (1..=count).contains(i));
        match (index, lookup(&e.value)) {
            (Some(i), Some(rgb)) => colours[i - 1] = rgb,
            _ => unreadable.push(e.key.clone()),
        }
    }
    if !unreadable.is_empty() {
        w.push(WifWarning::new(
            colours_section,
            &unreadable[0],
            format!(
                "entries with no thread or no colour of the COLOR TABLE ignored ({})",
                list(&unreadable)
            ),
        ));
    }
    colours
}
