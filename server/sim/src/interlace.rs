//! The interlace rule: a 5-bit code of the draft around a weave point picks
//! one of six coefficient classes for the spring between its weft and warp
//! particles (docs/model.md, "Interlacing").

use serde::{Deserialize, Serialize};

use crate::draft::Draft;

/// The 5-bit code `[W(s,t), W(s−1,t), W(s+1,t), W(s,t−1), W(s,t+1)]`, the
/// centre in the most significant bit, so `0b10000` reads as the string
/// "10000". Neighbours wrap periodically through the draft.
pub fn code(draft: &Draft, s: i64, t: i64) -> u8 {
    let bit = |s, t| u8::from(draft.get(s, t));
    (bit(s, t) << 4)
        | (bit(s - 1, t) << 3)
        | (bit(s + 1, t) << 2)
        | (bit(s, t - 1) << 1)
        | bit(s, t + 1)
}

/// One of the six interlace classes, loosest (a float) first, tightest (plain
/// weave) last: `{0,0} < {0,1} < {1,1} < {0,2} < {1,2} < {2,2}`, where the
/// pair counts how many weft-wise and how many warp-wise neighbours differ
/// from the centre.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct InterlaceClass(pub u8);

impl InterlaceClass {
    pub const COUNT: usize = 6;
    pub const LOOSEST: InterlaceClass = InterlaceClass(0);
    pub const TIGHTEST: InterlaceClass = InterlaceClass(5);
}

/// The class of a 5-bit code (only the low five bits are read).
pub fn class_of_code(code: u8) -> InterlaceClass {
    let centre = (code >> 4) & 1;
    let differs = |bit: u8| u8::from((code >> bit) & 1 != centre);
    let a = differs(3) + differs(2); // weft-wise: s−1, s+1
    let b = differs(1) + differs(0); // warp-wise: t−1, t+1
    let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
    InterlaceClass(match (lo, hi) {
        (0, 0) => 0,
        (0, 1) => 1,
        (1, 1) => 2,
        (0, 2) => 3,
        (1, 2) => 4,
        _ => 5, // (2, 2)
    })
}

/// Multipliers of the base interlace stiffness `α0` and damping `β0`, one per
/// class, loosest first. Configuration; the defaults are those of docs/model.md, "Interlacing".
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct InterlaceMultipliers(pub [f32; InterlaceClass::COUNT]);

impl Default for InterlaceMultipliers {
    fn default() -> Self {
        InterlaceMultipliers([0.10, 0.25, 0.45, 0.50, 0.75, 1.00])
    }
}

impl InterlaceMultipliers {
    pub fn of(&self, class: InterlaceClass) -> f32 {
        self.0[class.0 as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn check(code_text: &str, expected: u8) {
        let code = u8::from_str_radix(code_text, 2).unwrap();
        assert_eq!(
            class_of_code(code),
            InterlaceClass(expected),
            "code {code_text}"
        );
    }

    #[test]
    fn all_32_codes() {
        // Written out by hand from the rule, so the table is the spec.
        let table: [(&str, u8); 32] = [
            ("00000", 0),
            ("00001", 1),
            ("00010", 1),
            ("00011", 3),
            ("00100", 1),
            ("00101", 2),
            ("00110", 2),
            ("00111", 4),
            ("01000", 1),
            ("01001", 2),
            ("01010", 2),
            ("01011", 4),
            ("01100", 3),
            ("01101", 4),
            ("01110", 4),
            ("01111", 5),
            ("10000", 5),
            ("10001", 4),
            ("10010", 4),
            ("10011", 3),
            ("10100", 4),
            ("10101", 2),
            ("10110", 2),
            ("10111", 1),
            ("11000", 4),
            ("11001", 2),
            ("11010", 2),
            ("11011", 1),
            ("11100", 3),
            ("11101", 1),
            ("11110", 1),
            ("11111", 0),
        ];
        for (code, class) in table {
            check(code, class);
        }
        // The seed's two statements.
        check("10000", 5);
        check("01111", 5);
        check("00000", 0);
        check("11111", 0);
        assert_eq!(class_of_code(0b10000), InterlaceClass::TIGHTEST);
        assert_eq!(class_of_code(0b11111), InterlaceClass::LOOSEST);
    }

    #[test]
    fn plain_weave_is_tightest_everywhere_and_satin_floats_are_loose() {
        let plain = Draft::plain();
        for t in 0..4 {
            for s in 0..4 {
                assert_eq!(class_of_code(code(&plain, s, t)), InterlaceClass::TIGHTEST);
            }
        }
        let satin = Draft::satin(8, 3).unwrap();
        let loose = (0..8)
            .flat_map(|t| (0..8).map(move |s| (s, t)))
            .filter(|&(s, t)| class_of_code(code(&satin, s, t)) == InterlaceClass::LOOSEST)
            .count();
        assert!(
            loose > 16,
            "an 8-shaft satin is mostly floats, found {loose} loose points"
        );
    }

    #[test]
    fn default_multipliers_increase_with_class() {
        let m = InterlaceMultipliers::default();
        assert!(m.0.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(m.of(InterlaceClass::TIGHTEST), 1.0);
    }

    proptest! {
        // Flipping every bit (seeing the fabric from the back) keeps the class.
        #[test]
        fn class_is_symmetric_under_inversion(code in 0u8..32) {
            prop_assert_eq!(class_of_code(code), class_of_code(!code & 0x1f));
        }

        // Swapping the weft-wise and warp-wise neighbour pairs keeps the class
        // (the pair {a,b} is unordered).
        #[test]
        fn class_ignores_direction(code in 0u8..32) {
            let swapped = (code & 0x10) | ((code & 0b11) << 2) | ((code >> 2) & 0b11);
            prop_assert_eq!(class_of_code(code), class_of_code(swapped));
        }
    }
}
