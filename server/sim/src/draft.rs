//! Weave drafts: the binary drawdown `W(s,t)`, periodic over the fabric.
//!
//! `W(s,t) = 1` where warp end `s` lies on top at pick `t` (the warp is
//! raised), `0` where the weft lies on top. A draft is one repeat of the weave;
//! the fabric tiles it, so `get` wraps both indices.

use serde::{Deserialize, Serialize};

use crate::error::{SpecError, SpecResult};

/// Largest repeat accepted in either direction. Real dobby and jacquard
/// repeats stay well below this; the bound keeps a hostile WIF or API call
/// from allocating without limit.
pub const MAX_DRAFT_REPEAT: usize = 4096;

/// An sRGB colour, 8 bits a channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rgb(pub [u8; 3]);

impl Rgb {
    pub const WHITE: Rgb = Rgb([245, 243, 236]);
    pub const INDIGO: Rgb = Rgb([38, 58, 110]);
}

/// Which way a twill line climbs as picks advance.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum TwillDirection {
    /// The diagonal rises to the right (warp-face "Z" twill, e.g. denim).
    Right,
    /// The diagonal rises to the left ("S" twill).
    Left,
}

/// One repeat of a weave: `ends` warp threads by `picks` weft threads, with
/// yarn colours per end and per pick (repeating too).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Draft {
    ends: usize,
    picks: usize,
    /// Row-major by pick: `bits[t * ends + s]`.
    bits: Vec<u8>,
    /// Colour of each warp end in the repeat (may differ in length from `ends`; it repeats).
    pub warp_colours: Vec<Rgb>,
    /// Colour of each pick in the repeat (repeats likewise).
    pub weft_colours: Vec<Rgb>,
}

impl Draft {
    /// A draft from a bitmap, row-major by pick (`bits[t * ends + s]`), any
    /// non-zero value meaning "warp on top".
    pub fn custom(ends: usize, picks: usize, bits: &[u8]) -> SpecResult<Draft> {
        if ends == 0 || picks == 0 {
            return Err(SpecError::field(
                "draft",
                "a draft needs at least one end and one pick",
            ));
        }
        if ends > MAX_DRAFT_REPEAT || picks > MAX_DRAFT_REPEAT {
            return Err(SpecError::field(
                "draft",
                format!("repeat {ends}×{picks} exceeds {MAX_DRAFT_REPEAT} in a direction"),
            ));
        }
        if bits.len() != ends * picks {
            return Err(SpecError::field(
                "draft.bits",
                format!(
                    "expected {} cells for {ends}×{picks}, got {}",
                    ends * picks,
                    bits.len()
                ),
            ));
        }
        Ok(Draft {
            ends,
            picks,
            bits: bits.iter().map(|&b| u8::from(b != 0)).collect(),
            warp_colours: vec![Rgb::INDIGO],
            weft_colours: vec![Rgb::WHITE],
        })
    }

    fn from_fn(ends: usize, picks: usize, f: impl Fn(usize, usize) -> bool) -> Draft {
        let mut bits = Vec::with_capacity(ends * picks);
        for t in 0..picks {
            for s in 0..ends {
                bits.push(u8::from(f(s, t)));
            }
        }
        Draft {
            ends,
            picks,
            bits,
            warp_colours: vec![Rgb::INDIGO],
            weft_colours: vec![Rgb::WHITE],
        }
    }

    /// Plain (tabby) weave: over one, under one.
    pub fn plain() -> Draft {
        Draft::from_fn(2, 2, |s, t| (s + t) % 2 == 1)
    }

    /// A `over`/`under` twill: each warp end floats over `over` picks and under
    /// `under`, the pattern stepping one end per pick. 3/1 right twill is denim.
    pub fn twill(over: usize, under: usize, direction: TwillDirection) -> SpecResult<Draft> {
        if over == 0 || under == 0 {
            return Err(SpecError::field(
                "draft.twill",
                "over and under must both be at least 1",
            ));
        }
        let repeat = over + under;
        if repeat > MAX_DRAFT_REPEAT {
            return Err(SpecError::field("draft.twill", "repeat too long"));
        }
        Ok(Draft::from_fn(repeat, repeat, |s, t| {
            let phase = match direction {
                TwillDirection::Right => (s + repeat - t) % repeat,
                TwillDirection::Left => (t + s) % repeat,
            };
            phase < over
        }))
    }

    /// A weft-faced satin (sateen when warp-faced is wanted, use [`Draft::inverted`])
    /// on `shafts` shafts with counter `step` (the move number): one warp end
    /// raised per pick, advancing `step` ends each pick. The move must be
    /// coprime with `shafts` and neither 1 nor `shafts − 1`, or binding points
    /// would touch and form a twill line.
    pub fn satin(shafts: usize, step: usize) -> SpecResult<Draft> {
        if shafts < 5 {
            return Err(SpecError::field(
                "draft.satin.shafts",
                "a satin needs at least 5 shafts",
            ));
        }
        if shafts > MAX_DRAFT_REPEAT {
            return Err(SpecError::field("draft.satin.shafts", "repeat too long"));
        }
        if step <= 1 || step >= shafts - 1 || gcd(step, shafts) != 1 {
            return Err(SpecError::field(
                "draft.satin.step",
                format!(
                    "move {step} is not valid for {shafts} shafts (needs 1 < move < shafts−1, coprime)"
                ),
            ));
        }
        // Weft-faced: W = 1 only at the single binding point of each pick.
        Ok(Draft::from_fn(shafts, shafts, |s, t| {
            s == (t * step) % shafts
        }))
    }

    /// The default satin move for a shaft count: the smallest valid one.
    pub fn satin_default(shafts: usize) -> SpecResult<Draft> {
        let step = (2..shafts.saturating_sub(1))
            .find(|&m| gcd(m, shafts) == 1)
            .unwrap_or(0);
        Draft::satin(shafts, step)
    }

    /// Basket (hopsack) weave: plain weave with every thread doubled `k` times
    /// (`k = 2` is the 2/2 basket of canvas and oxford).
    pub fn basket(k: usize) -> SpecResult<Draft> {
        if k == 0 || 2 * k > MAX_DRAFT_REPEAT {
            return Err(SpecError::field(
                "draft.basket",
                "group size must be 1..=2048",
            ));
        }
        Ok(Draft::from_fn(2 * k, 2 * k, |s, t| {
            (s / k + t / k) % 2 == 1
        }))
    }

    /// The same weave seen from the back: every crossing flipped.
    pub fn inverted(&self) -> Draft {
        let mut d = self.clone();
        for b in &mut d.bits {
            *b ^= 1;
        }
        d
    }

    pub fn ends(&self) -> usize {
        self.ends
    }

    pub fn picks(&self) -> usize {
        self.picks
    }

    /// `W(s,t)`, wrapping both indices (the fabric repeats the draft). Signed
    /// so that neighbours `s − 1` at the edge wrap too.
    #[inline]
    pub fn get(&self, s: i64, t: i64) -> bool {
        let s = s.rem_euclid(self.ends as i64) as usize;
        let t = t.rem_euclid(self.picks as i64) as usize;
        self.bits[t * self.ends + s] != 0
    }

    /// Set one cell of the repeat (indices wrap).
    pub fn set(&mut self, s: i64, t: i64, warp_up: bool) {
        let s = s.rem_euclid(self.ends as i64) as usize;
        let t = t.rem_euclid(self.picks as i64) as usize;
        self.bits[t * self.ends + s] = u8::from(warp_up);
    }

    /// Colour of the warp end at fabric index `s`.
    pub fn warp_colour(&self, s: usize) -> Rgb {
        self.warp_colours
            .get(s % self.warp_colours.len().max(1))
            .copied()
            .unwrap_or(Rgb::INDIGO)
    }

    /// Colour of the pick at fabric index `t`.
    pub fn weft_colour(&self, t: usize) -> Rgb {
        self.weft_colours
            .get(t % self.weft_colours.len().max(1))
            .copied()
            .unwrap_or(Rgb::WHITE)
    }

    /// The repeat as text, one line per pick, `#` where the warp is on top:
    /// how weavers read a drawdown (used in tests and error messages).
    pub fn to_ascii(&self) -> String {
        let mut out = String::new();
        for t in 0..self.picks {
            for s in 0..self.ends {
                out.push(if self.bits[t * self.ends + s] != 0 {
                    '#'
                } else {
                    '.'
                });
            }
            out.push('\n');
        }
        out
    }

    /// Parse the `to_ascii` form back (`#`/`X`/`1` = warp up, `.`/`-`/`0` = weft up).
    pub fn from_ascii(text: &str) -> SpecResult<Draft> {
        let rows: Vec<&str> = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect();
        let ends = rows.first().map_or(0, |r| r.chars().count());
        let mut bits = Vec::new();
        for (t, row) in rows.iter().enumerate() {
            if row.chars().count() != ends {
                return Err(SpecError::field(
                    "draft",
                    format!("row {t} has a different length"),
                ));
            }
            for c in row.chars() {
                bits.push(match c {
                    '#' | 'X' | 'x' | '1' => 1,
                    '.' | '-' | '0' => 0,
                    other => {
                        return Err(SpecError::field(
                            "draft",
                            format!("unexpected character {other:?}"),
                        ));
                    }
                });
            }
        }
        Draft::custom(ends, rows.len(), &bits)
    }
}

pub(crate) fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a } else { gcd(b, a % b) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(draft: &Draft, expected: &str) {
        let expected: String = expected
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .map(|l| format!("{l}\n"))
            .collect();
        assert_eq!(draft.to_ascii(), expected, "\n{}", draft.to_ascii());
    }

    #[test]
    fn plain_weave_alternates_both_ways() {
        check(&Draft::plain(), ".#\n#.");
        let d = Draft::plain();
        for t in 0..6 {
            for s in 0..6 {
                assert_ne!(d.get(s, t), d.get(s + 1, t));
                assert_ne!(d.get(s, t), d.get(s, t + 1));
            }
        }
    }

    #[test]
    fn denim_three_one_twill_steps_one_end_per_pick() {
        let d = Draft::twill(3, 1, TwillDirection::Right).unwrap();
        check(
            &d,
            "###.
             .###
             #.##
             ##.#",
        );
        // Each end floats over 3 picks and under 1; each pick shows 3 warp ends.
        for s in 0..4 {
            assert_eq!((0..4).filter(|&t| d.get(s, t)).count(), 3);
        }
        // The diagonal: the weft-up cell moves one end right per pick.
        for t in 0..4 {
            assert!(!d.get(3 + t, t));
        }
        let left = Draft::twill(2, 2, TwillDirection::Left).unwrap();
        for t in 0..4 {
            for s in 0..4 {
                assert_eq!(left.get(s, t), left.get(s + 1, t - 1));
            }
        }
    }

    #[test]
    fn satin_binding_points_never_touch() {
        for (shafts, step) in [(5, 2), (5, 3), (8, 3), (8, 5), (7, 2), (7, 3), (12, 5)] {
            let d = Draft::satin(shafts, step).unwrap();
            for t in 0..shafts as i64 {
                let ups: Vec<i64> = (0..shafts as i64).filter(|&s| d.get(s, t)).collect();
                assert_eq!(ups.len(), 1, "one binding point per pick");
                let s = ups[0];
                for (ds, dt) in [
                    (1, 0),
                    (-1, 0),
                    (0, 1),
                    (0, -1),
                    (1, 1),
                    (1, -1),
                    (-1, 1),
                    (-1, -1),
                ] {
                    assert!(
                        !d.get(s + ds, t + dt),
                        "{shafts}/{step}: binding points touch at ({s},{t})"
                    );
                }
            }
            // Every end is bound exactly once per repeat.
            for s in 0..shafts as i64 {
                assert_eq!((0..shafts as i64).filter(|&t| d.get(s, t)).count(), 1);
            }
        }
        assert!(Draft::satin(5, 1).is_err());
        assert!(Draft::satin(8, 2).is_err()); // not coprime
        assert!(Draft::satin(6, 5).is_err());
        assert!(Draft::satin(4, 2).is_err());
        assert!(
            Draft::satin_default(6).is_err(),
            "no valid 6-shaft satin exists"
        );
        assert!(Draft::satin_default(8).is_ok());
    }

    #[test]
    fn basket_doubles_plain_weave() {
        check(
            &Draft::basket(2).unwrap(),
            "..##
             ..##
             ##..
             ##..",
        );
    }

    #[test]
    fn ascii_round_trip_and_bad_input() {
        let d = Draft::twill(2, 1, TwillDirection::Left).unwrap();
        assert_eq!(Draft::from_ascii(&d.to_ascii()).unwrap(), d);
        assert!(Draft::from_ascii("#.\n#").is_err());
        assert!(Draft::from_ascii("#?").is_err());
        assert!(Draft::custom(0, 3, &[]).is_err());
        assert!(Draft::custom(2, 2, &[1, 0, 1]).is_err());
    }
}
