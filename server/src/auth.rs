//! Tokens: how they are made and compared.

use std::hash::{BuildHasher, Hasher};
use std::time::Instant;

/// A random token: 128 bits from two of std's randomly seeded hashers (each
/// `RandomState` draws its keys from the OS), so no RNG crate is needed for
/// the only random thing the server makes.
pub fn random_token() -> String {
    let mut out = String::new();
    for _ in 0..2 {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u128(Instant::now().elapsed().as_nanos());
        out.push_str(&format!("{:016x}", h.finish()));
    }
    out
}

/// Whether `given` is `expected`, compared without an early exit, so the
/// time taken tells nothing about how much of a token was right.
pub fn tokens_match(given: &str, expected: &str) -> bool {
    given.len() == expected.len()
        && given
            .bytes()
            .zip(expected.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}
