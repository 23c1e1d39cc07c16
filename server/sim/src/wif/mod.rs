//! WIF import: the Weaving Information File format (WIF 1.1), an INI file that
//! describes a loom setup. We compute the drawdown `W(s,t)` from it:
//!
//! - `[THREADING]` `end=shaft[,shaft…]`: which shafts carry each warp end;
//! - `[TIEUP]` `treadle=shaft[,…]` with `[TREADLING]` `pick=treadle[,…]`, or
//!   `[LIFTPLAN]` `pick=shaft[,…]` directly (a dobby): which shafts each pick
//!   activates. With both, the tie-up and treadling are used (they are the
//!   loom's own; programs add a liftplan for readers that know no other)
//!   and the two are compared;
//! - `[WEAVING]` `Rising Shed`: with a rising shed the activated shafts go
//!   up; with a sinking shed they go down and the others are up;
//! - a warp end is on top (`W = 1`) at a pick when any of its shafts is up;
//! - `[COLOR TABLE]` with `[COLOR PALETTE]` `Range`, `[WARP COLORS]`,
//!   `[WEFT COLORS]` and the default `Color` of `[WARP]`/`[WEFT]`: yarn colours.
//!
//! Ends and picks are numbered from 1 in the file; end 1 becomes `s = 0`,
//! pick 1 becomes `t = 0`.
//!
//! Files are read as weaving programs write them (`ini.rs`), and what is
//! unambiguous is accepted with a [`WifWarning`] for each liberty: no
//! `[WIF]` header, `[CONTENTS]` naming absent sections, shafts, treadles,
//! ends or picks beyond the declared counts (the counts grow to what is
//! used), `0` or empty entries (none), unreadable colours (the defaults).
//! Refused, naming section and key: no threading, no drive (neither a
//! liftplan nor a tie-up with a treadling), a shaft or treadle that is not
//! a number, sizes past the limits.

mod colours;
mod ini;

use std::collections::BTreeMap;

use crate::draft::{Draft, MAX_DRAFT_REPEAT, Rgb};
use crate::error::{WifError, WifResult};
use ini::{Ini, Section, list, strip_comment};

/// Most shafts or treadles a loom in a WIF may have.
pub const MAX_SHAFTS: usize = 256;

/// Something a WIF file does that the format does not say, and how it was
/// read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WifWarning {
    pub section: String,
    pub key: String,
    pub message: String,
}

impl WifWarning {
    pub(crate) fn new(section: &str, key: &str, message: impl Into<String>) -> WifWarning {
        WifWarning {
            section: section.to_owned(),
            key: key.to_owned(),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for WifWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.section.is_empty(), self.key.is_empty()) {
            (true, _) => write!(f, "{}", self.message),
            (false, true) => write!(f, "[{}] {}", self.section, self.message),
            (false, false) => write!(f, "[{}] {}: {}", self.section, self.key, self.message),
        }
    }
}

/// How the picks were read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Drive {
    /// `[TIEUP]` and `[TREADLING]`.
    Treadling,
    /// `[LIFTPLAN]`.
    Liftplan,
}

/// A WIF file read: its draft, how its picks were driven, and the
/// liberties taken reading it.
#[derive(Clone, Debug, PartialEq)]
pub struct WifImport {
    pub draft: Draft,
    pub drive: Drive,
    pub warnings: Vec<WifWarning>,
}

/// Parse a WIF file's text into a draft: one repeat of its full drawdown,
/// with its yarn colours (see [`import_wif`] for the warnings).
pub fn parse_wif(text: &str) -> WifResult<Draft> {
    import_wif(text).map(|i| i.draft)
}

/// Rows of a section: `index=a,b,…` by index, `0` and empty items read as
/// none. What was lenient goes to `warnings`.
struct Rows {
    rows: BTreeMap<usize, Vec<usize>>,
}

impl Rows {
    fn read(section: &Section, warnings: &mut Vec<WifWarning>) -> WifResult<Rows> {
        let name = section.name.as_str();
        let mut rows = BTreeMap::new();
        let (mut nones, mut bad_keys) = (Vec::new(), Vec::new());
        for e in section.entries() {
            let Ok(index) = e.key.trim().parse::<usize>() else {
                bad_keys.push(e.key.clone());
                continue;
            };
            if index == 0 {
                bad_keys.push(e.key.clone());
                continue;
            }
            let mut items = Vec::new();
            let value = strip_comment(&e.value);
            for item in value.split(',').map(str::trim) {
                match item.parse::<usize>() {
                    Ok(0) => nones.push(index),
                    Ok(v) => items.push(v),
                    Err(_) if item.is_empty() => nones.push(index),
                    Err(_) => {
                        return Err(WifError::bad(
                            name,
                            &e.key,
                            format!("{item:?} is not a number"),
                        ));
                    }
                }
            }
            rows.insert(index, items);
        }
        if !bad_keys.is_empty() {
            warnings.push(WifWarning::new(
                name,
                &bad_keys[0],
                format!(
                    "keys that are not numbers from 1 ignored ({})",
                    list(&bad_keys)
                ),
            ));
        }
        nones.dedup();
        if !nones.is_empty() {
            warnings.push(WifWarning::new(
                name,
                &nones[0].to_string(),
                format!("0 or empty entries read as none ({})", list(&nones)),
            ));
        }
        Ok(Rows { rows })
    }

    /// The largest index, and the largest value.
    fn extent(&self) -> (usize, usize) {
        let keys = self.rows.keys().next_back().copied().unwrap_or(0);
        let values = self.rows.values().flatten().copied().max().unwrap_or(0);
        (keys, values)
    }

    fn get(&self, index: usize) -> &[usize] {
        self.rows.get(&index).map_or(&[], Vec::as_slice)
    }
}

/// A declared count (`[WEAVING] Shafts`, `[WARP] Threads`…), grown to what
/// the file uses, at most `max`.
fn count(
    ini: &Ini,
    (section, key): (&str, &str),
    used: usize,
    max: usize,
    warnings: &mut Vec<WifWarning>,
) -> WifResult<usize> {
    let declared = ini.section(section).and_then(|s| s.get(key));
    let n = match declared.map(|v| v.parse::<usize>()) {
        Some(Ok(n)) if n >= used => n,
        Some(Ok(n)) => {
            warnings.push(WifWarning::new(
                section,
                key,
                format!("{n}, but the file uses {used}: read as {used}"),
            ));
            used
        }
        Some(Err(_)) => {
            warnings.push(WifWarning::new(
                section,
                key,
                format!(
                    "{:?} is not a number: read as {used}, what the file uses",
                    declared.unwrap_or("")
                ),
            ));
            used
        }
        None => {
            warnings.push(WifWarning::new(
                section,
                key,
                format!("missing: read as {used}, what the file uses"),
            ));
            used
        }
    };
    if n == 0 || n > max {
        return Err(WifError::bad(
            section,
            key,
            format!("{n} is outside 1..={max}"),
        ));
    }
    Ok(n)
}

fn parse_bool(value: &str) -> Option<bool> {
    match value.trim().to_ascii_lowercase().as_str() {
        "true" | "yes" | "on" | "1" => Some(true),
        "false" | "no" | "off" | "0" => Some(false),
        _ => None,
    }
}

/// Shafts each pick activates, by pick `1..=picks`.
fn through_tieup(tieup: &Rows, treadling: &Rows, picks: usize) -> Vec<Vec<usize>> {
    (1..=picks)
        .map(|t| {
            let mut shafts: Vec<usize> = treadling
                .get(t)
                .iter()
                .flat_map(|&tr| tieup.get(tr).iter().copied())
                .collect();
            shafts.sort_unstable();
            shafts.dedup();
            shafts
        })
        .collect()
}

fn direct(liftplan: &Rows, picks: usize) -> Vec<Vec<usize>> {
    (1..=picks)
        .map(|t| {
            let mut shafts = liftplan.get(t).to_vec();
            shafts.sort_unstable();
            shafts.dedup();
            shafts
        })
        .collect()
}

/// `[CONTENTS]` is a hint: sections it names that are absent are a warning.
fn note_contents(ini: &Ini, w: &mut Vec<WifWarning>) {
    let Some(contents) = ini.section("CONTENTS") else {
        return;
    };
    let absent: Vec<String> = contents
        .entries()
        .filter(|e| parse_bool(strip_comment(&e.value)) == Some(true))
        .filter(|e| ini.section(&e.key).is_none())
        .map(|e| e.key.to_ascii_uppercase())
        .collect();
    if !absent.is_empty() {
        w.push(WifWarning::new(
            "CONTENTS",
            &absent[0],
            format!("names sections the file lacks ({}): ignored", list(&absent)),
        ));
    }
}

/// The loom's sections as rows, and which of them drive the picks.
struct Loom {
    threading: Rows,
    tieup: Option<Rows>,
    treadling: Option<Rows>,
    liftplan: Option<Rows>,
    drive: Drive,
}

/// How big the draft is: shafts, ends, picks (each grown to what is used).
struct Sizes {
    shafts: usize,
    ends: usize,
    picks: usize,
}

impl Loom {
    fn read(ini: &Ini, w: &mut Vec<WifWarning>) -> WifResult<Loom> {
        let mut rows = |name: &str| ini.section(name).map(|s| Rows::read(s, w)).transpose();
        let threading = rows("THREADING")?.ok_or_else(|| {
            WifError::unreadable(
                "THREADING",
                "missing: nothing says which shafts carry each end",
            )
        })?;
        let (tieup, treadling, liftplan) = (rows("TIEUP")?, rows("TREADLING")?, rows("LIFTPLAN")?);
        let drive = match (&tieup, &treadling, &liftplan) {
            (Some(_), Some(_), _) => Drive::Treadling,
            (_, _, Some(_)) => Drive::Liftplan,
            (None, Some(_), None) => {
                return Err(WifError::unreadable(
                    "TIEUP",
                    "missing, and there is no [LIFTPLAN]: the [TREADLING] names treadles tied to nothing",
                ));
            }
            _ => {
                return Err(WifError::unreadable(
                    "TREADLING",
                    "missing, and there is no [LIFTPLAN]: nothing says which shafts each pick lifts",
                ));
            }
        };
        Ok(Loom {
            threading,
            tieup,
            treadling,
            liftplan,
            drive,
        })
    }

    /// The declared counts, grown to what the rows use (a warning each).
    fn sizes(&self, ini: &Ini, w: &mut Vec<WifWarning>) -> WifResult<Sizes> {
        let (ends_used, mut shafts_used) = self.threading.extent();
        let (mut picks_used, mut treadles_used) = (0, 0);
        if let (Some(tu), Some(tr)) = (&self.tieup, &self.treadling) {
            let (treadles_tied, shafts_tied) = tu.extent();
            let (picks, treadles_pressed) = tr.extent();
            shafts_used = shafts_used.max(shafts_tied);
            treadles_used = treadles_tied.max(treadles_pressed);
            picks_used = picks;
        }
        if let Some(lp) = &self.liftplan {
            let (picks, shafts) = lp.extent();
            shafts_used = shafts_used.max(shafts);
            if self.drive == Drive::Liftplan {
                picks_used = picks;
            }
        }
        let coloured = |name: &str| {
            ini.section(name).map_or(0, |s| {
                s.entries()
                    .filter_map(|e| e.key.trim().parse::<usize>().ok())
                    .max()
                    .unwrap_or(0)
            })
        };
        let shafts = count(
            ini,
            ("WEAVING", "Shafts"),
            shafts_used.max(1),
            MAX_SHAFTS,
            w,
        )?;
        if self.drive == Drive::Treadling {
            count(
                ini,
                ("WEAVING", "Treadles"),
                treadles_used.max(1),
                MAX_SHAFTS,
                w,
            )?;
        }
        let ends_used = ends_used.max(coloured("WARP COLORS")).max(1);
        let ends = count(ini, ("WARP", "Threads"), ends_used, MAX_DRAFT_REPEAT, w)?;
        let picks_used = picks_used.max(coloured("WEFT COLORS")).max(1);
        let picks = count(ini, ("WEFT", "Threads"), picks_used, MAX_DRAFT_REPEAT, w)?;
        Ok(Sizes {
            shafts,
            ends,
            picks,
        })
    }

    /// The shafts each pick activates, by the drive; with both drives,
    /// the liftplan is compared with the tie-up and treadling.
    fn activated(&self, picks: usize, w: &mut Vec<WifWarning>) -> Vec<Vec<usize>> {
        let (Some(tu), Some(tr)) = (&self.tieup, &self.treadling) else {
            if self.tieup.is_some() || self.treadling.is_some() {
                w.push(WifWarning::new(
                    if self.tieup.is_some() {
                        "TIEUP"
                    } else {
                        "TREADLING"
                    },
                    "",
                    "present without its partner: the [LIFTPLAN] is used",
                ));
            }
            let lp = self.liftplan.as_ref().expect("a drive, or refused in read");
            return direct(lp, picks);
        };
        let by_treadles = through_tieup(tu, tr, picks);
        if let Some(lp) = &self.liftplan {
            let lifted = direct(lp, picks);
            let differ: Vec<usize> = (0..picks)
                .filter(|&t| lifted[t] != by_treadles[t])
                .map(|t| t + 1)
                .collect();
            let message = if differ.is_empty() {
                "present with [TIEUP] and [TREADLING], which are used; the two agree".to_owned()
            } else {
                format!(
                    "disagrees with [TIEUP] × [TREADLING] at {} of {picks} picks ({}): the tie-up and treadling are used",
                    differ.len(),
                    list(&differ)
                )
            };
            w.push(WifWarning::new("LIFTPLAN", "", message));
        }
        by_treadles
    }
}

/// Read a WIF file's text (see the module's documentation for what is
/// accepted with a warning and what is refused).
pub fn import_wif(text: &str) -> WifResult<WifImport> {
    let mut warnings = Vec::new();
    let w = &mut warnings;
    let ini = ini::read(text, w);
    if ini.section("WIF").is_none() {
        w.push(WifWarning::new(
            "WIF",
            "",
            "missing: read as a WIF file all the same",
        ));
    }
    note_contents(&ini, w);
    let loom = Loom::read(&ini, w)?;
    let Sizes {
        shafts,
        ends,
        picks,
    } = loom.sizes(&ini, w)?;
    let rising = match ini.section("WEAVING").and_then(|s| s.get("Rising Shed")) {
        None => true,
        Some(v) => parse_bool(v).unwrap_or_else(|| {
            w.push(WifWarning::new(
                "WEAVING",
                "Rising Shed",
                format!("{v:?} is not a boolean: read as a rising shed"),
            ));
            true
        }),
    };
    let activated = loom.activated(picks, w);
    let mut bits = vec![0u8; ends * picks];
    for (t, active) in activated.iter().enumerate() {
        let mut up = vec![!rising; shafts + 1];
        for &shaft in active {
            up[shaft] = rising;
        }
        for s in 0..ends {
            bits[t * ends + s] = u8::from(loom.threading.get(s + 1).iter().any(|&shaft| up[shaft]));
        }
    }
    let mut draft = Draft::custom(ends, picks, &bits)?;
    let table = colours::table(&ini, w);
    draft.warp_colours =
        colours::threads(&ini, ("WARP", "WARP COLORS"), ends, &table, Rgb::INDIGO, w);
    draft.weft_colours =
        colours::threads(&ini, ("WEFT", "WEFT COLORS"), picks, &table, Rgb::WHITE, w);
    Ok(WifImport {
        draft,
        drive: loom.drive,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::draft::TwillDirection;

    const TWILL: &str = include_str!("../../tests/data/twill-2-2-treadled.wif");
    const LIFTPLAN: &str = include_str!("../../tests/data/twill-3-1-liftplan.wif");
    const SINKING: &str = include_str!("../../tests/data/plain-sinking-shed.wif");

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

    fn file(name: &str) -> String {
        let path = format!("{}/tests/data/wif/{name}.wif", env!("CARGO_MANIFEST_DIR"));
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
    }

    /// Imports `name`, which must be accepted with a warning naming
    /// `section` and containing `says`.
    fn lenient(name: &str, section: &str, says: &str) -> WifImport {
        let got = import_wif(&file(name)).unwrap_or_else(|e| panic!("{name} refused: {e}"));
        assert!(
            got.warnings
                .iter()
                .any(|w| w.section == section && w.to_string().contains(says)),
            "{name}: no warning on [{section}] saying {says:?} in {:#?}",
            got.warnings
        );
        got
    }

    fn twill(over: usize) -> String {
        Draft::twill(over, over, TwillDirection::Right)
            .unwrap()
            .to_ascii()
    }

    fn plain_two_shafts() -> String {
        parse_wif("[WIF]\n[WEAVING]\nShafts=2\nTreadles=2\n[WARP]\nThreads=2\n[WEFT]\nThreads=2\n[THREADING]\n1=1\n2=2\n[TIEUP]\n1=1\n2=2\n[TREADLING]\n1=1\n2=2\n")
            .unwrap()
            .to_ascii()
    }

    #[test]
    fn what_weaving_programs_write_is_read_with_a_warning_each() {
        let d = lenient("no-header", "WIF", "missing").draft;
        assert_eq!(d.to_ascii(), twill(2));
        let d = lenient("junk-before-header", "", "2 lines before the first section").draft;
        assert_eq!(d.to_ascii(), twill(2), "CRLF and LF mixed");
        let got = lenient("contents-absent", "CONTENTS", "TIEUP, TREADLING");
        assert_eq!(
            (got.drive, got.draft.to_ascii()),
            (Drive::Liftplan, twill(2))
        );

        let got = lenient("over-counts", "WEAVING", "Shafts");
        for (section, key) in [("WEAVING", "Treadles"), ("WARP", "Threads")] {
            assert!(
                got.warnings.iter().any(|w| w.section == section
                    && w.key == key
                    && w.message.contains("read as 6")),
                "[{section}] {key}: {:#?}",
                got.warnings
            );
        }
        assert_eq!(got.draft.to_ascii(), twill(3), "a 3/3 twill on six shafts");

        let got = lenient(
            "zero-and-empty",
            "THREADING",
            "0 or empty entries read as none (3, 4)",
        );
        assert!(
            got.warnings
                .iter()
                .any(|w| w.section == "TREADLING" && w.message.contains("(3)"))
        );
        assert!(
            got.warnings
                .iter()
                .any(|w| w.section == "TIEUP" && w.message.contains("(3)"))
        );
        let d = got.draft;
        let rows: Vec<Vec<bool>> = (0..4)
            .map(|t| (0..4).map(|s| d.get(s, t)).collect())
            .collect();
        let (x, o) = (true, false);
        assert_eq!(
            rows,
            vec![vec![x, o, o, o], vec![o, x, o, o], vec![o; 4], vec![o; 4]]
        );

        let got = lenient("duplicates", "THREADING", "the last is used");
        assert!(
            got.warnings
                .iter()
                .any(|w| w.section == "WEAVING" && w.message.contains("more than once"))
        );
        assert_eq!(got.draft.to_ascii(), plain_two_shafts());
        let d = lenient("no-equals", "THREADING", "1 lines without `=` ignored").draft;
        assert_eq!(d.to_ascii(), plain_two_shafts());
        let got = lenient("case-and-spacing", "TIE UP", "not a WIF 1.1 section");
        assert_eq!(got.draft.to_ascii(), plain_two_shafts());
        assert_eq!(
            got.warnings.len(),
            1,
            "names in any case are not leniencies: {:#?}",
            got.warnings
        );
        let got = lenient(
            "vendor-sections",
            "WEAVEDESIGN DATA",
            "not a WIF 1.1 section",
        );
        assert!(
            !got.warnings
                .iter()
                .any(|w| w.section.starts_with("PRIVATE")),
            "a PRIVATE section may hold anything: {:#?}",
            got.warnings
        );
        assert_eq!(got.draft.to_ascii(), plain_two_shafts());
    }

    #[test]
    fn both_drives_are_compared_and_the_tieup_is_used() {
        let got = lenient("both-drives-agree", "LIFTPLAN", "the two agree");
        assert_eq!(
            (got.drive, got.draft.to_ascii()),
            (Drive::Treadling, twill(2))
        );
        let got = lenient(
            "both-drives-disagree",
            "LIFTPLAN",
            "disagrees with [TIEUP] × [TREADLING] at 2 of 4 picks (2, 4)",
        );
        assert_eq!(
            (got.drive, got.draft.to_ascii()),
            (Drive::Treadling, twill(2))
        );
    }

    #[test]
    fn what_has_no_reading_is_refused_by_section_and_key() {
        for (name, expected) in [
            ("no-threading", "WIF [THREADING]: missing"),
            (
                "no-drive",
                "WIF [TREADLING]: missing, and there is no [LIFTPLAN]",
            ),
            (
                "treadling-without-tieup",
                "WIF [TIEUP]: missing, and there is no [LIFTPLAN]",
            ),
            ("bad-shaft", "WIF [THREADING] 2: \"two\" is not a number"),
        ] {
            let err = import_wif(&file(name)).unwrap_err().to_string();
            assert!(
                err.contains(expected),
                "{name}: expected {expected:?} in {err:?}"
            );
        }
        let err = parse_wif(&TWILL.replace("Threads=8\nColor=2", "Threads=5000\nColor=2"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("[WARP] Threads: 5000 is outside 1..=4096"),
            "{err}"
        );
        assert!(
            parse_wif("not ini at all [")
                .unwrap_err()
                .to_string()
                .contains("[THREADING]")
        );
    }

    #[test]
    fn the_projects_own_files_read_without_warnings() {
        for text in [TWILL, LIFTPLAN, SINKING] {
            let got = import_wif(text).unwrap();
            assert_eq!(got.warnings, vec![], "{}", got.draft.to_ascii());
        }
    }
}
