//! Rows into SIMD lanes and back, for the weft sweeps (8×8 AVX tiles where the CPU has them).

use super::*;

/// Each row's block of each species in `buf` (`[sp][t]`: the `x, y, z`
/// runs of `m` of species `sp` in row `t`), as disjoint slices, so passes
/// over different species may run at once.
pub(super) fn species_rows(buf: &mut [f32], dims: Dims) -> Vec<Vec<&mut [f32]>> {
    let mut rows: Vec<Vec<&mut [f32]>> = (0..dims.species)
        .map(|_| Vec::with_capacity(dims.n))
        .collect();
    for row in buf.chunks_mut(dims.row_len()) {
        for (sp, block) in row.chunks_mut(3 * dims.m).enumerate() {
            rows[sp].push(block);
        }
    }
    rows
}

/// Rows (one species' blocks: x, y, z of `m` each, at most [`SWEEP_ROWS`])
/// into lanes: lane `k` is row `k`.
pub(super) fn transpose_in(rows: &[&mut [f32]], lanes: &mut Lanes, m: usize) {
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if rows.len() == SWEEP_ROWS
        && crate::simd::allows(crate::simd::Simd::Avx2)
        && std::arch::is_x86_feature_detected!("avx")
    {
        // SAFETY: the CPU has AVX, checked just above.
        done = unsafe { simd_transpose::rows_to_lanes(rows, lanes, m) };
    }
    // Scalar for what is left, in blocks of columns so the lanes being
    // written stay in L1.
    for block in (done..m).step_by(TRANSPOSE_BLOCK) {
        let cols = block..(block + TRANSPOSE_BLOCK).min(m);
        for (k, row) in rows.iter().enumerate() {
            for s in cols.clone() {
                lanes.x[s][k] = row[s];
                lanes.y[s][k] = row[m + s];
                lanes.z[s][k] = row[2 * m + s];
            }
        }
    }
}

/// [`transpose_in`] backwards.
pub(super) fn transpose_out(rows: &mut [&mut [f32]], lanes: &Lanes, m: usize) {
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if rows.len() == SWEEP_ROWS
        && crate::simd::allows(crate::simd::Simd::Avx2)
        && std::arch::is_x86_feature_detected!("avx")
    {
        // SAFETY: the CPU has AVX, checked just above.
        done = unsafe { simd_transpose::lanes_to_rows(lanes, rows, m) };
    }
    for block in (done..m).step_by(TRANSPOSE_BLOCK) {
        let cols = block..(block + TRANSPOSE_BLOCK).min(m);
        for (k, row) in rows.iter_mut().enumerate() {
            for s in cols.clone() {
                row[s] = lanes.x[s][k];
                row[m + s] = lanes.y[s][k];
                row[2 * m + s] = lanes.z[s][k];
            }
        }
    }
}

/// The weft sweeps' transposition as 8×8 tiles of AVX shuffles, written by
/// hand: the compiler leaves a transposition scalar (one load and one store
/// per float, with bounds checks), and that cost as much as the sweeps
/// themselves. Moves bits, so the result is that of the scalar loops.
#[cfg(target_arch = "x86_64")]
mod simd_transpose {
    use super::{Lanes, SWEEP_ROWS};
    use std::arch::x86_64::*;

    const _: () = assert!(SWEEP_ROWS.is_multiple_of(8));

    /// Transpose an 8×8 tile: `r[k]` lane `j` becomes `out[j]` lane `k`.
    #[inline]
    #[target_feature(enable = "avx")]
    fn tile(r: [__m256; 8]) -> [__m256; 8] {
        let t0 = _mm256_unpacklo_ps(r[0], r[1]);
        let t1 = _mm256_unpackhi_ps(r[0], r[1]);
        let t2 = _mm256_unpacklo_ps(r[2], r[3]);
        let t3 = _mm256_unpackhi_ps(r[2], r[3]);
        let t4 = _mm256_unpacklo_ps(r[4], r[5]);
        let t5 = _mm256_unpackhi_ps(r[4], r[5]);
        let t6 = _mm256_unpacklo_ps(r[6], r[7]);
        let t7 = _mm256_unpackhi_ps(r[6], r[7]);
        let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
        let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
        let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
        let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
        let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
        let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
        let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
        let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
        [
            _mm256_permute2f128_ps::<0x20>(u0, u4),
            _mm256_permute2f128_ps::<0x20>(u1, u5),
            _mm256_permute2f128_ps::<0x20>(u2, u6),
            _mm256_permute2f128_ps::<0x20>(u3, u7),
            _mm256_permute2f128_ps::<0x31>(u0, u4),
            _mm256_permute2f128_ps::<0x31>(u1, u5),
            _mm256_permute2f128_ps::<0x31>(u2, u6),
            _mm256_permute2f128_ps::<0x31>(u3, u7),
        ]
    }

    /// The columns `0..8·⌊m/8⌋` of [`super::transpose_in`]; returns where
    /// it stopped.
    #[target_feature(enable = "avx")]
    pub(super) fn rows_to_lanes(rows: &[&mut [f32]], lanes: &mut Lanes, m: usize) -> usize {
        assert!(rows.len() == SWEEP_ROWS && rows.iter().all(|r| r.len() >= 3 * m));
        let full = m / 8 * 8;
        for (c, dst) in [&mut lanes.x, &mut lanes.y, &mut lanes.z]
            .into_iter()
            .enumerate()
        {
            assert!(dst.len() >= m);
            for s in (0..full).step_by(8) {
                for h in 0..SWEEP_ROWS / 8 {
                    // SAFETY: row 8h + k holds `3m` floats and `c·m + s + 8 ≤ 3m`.
                    let r: [__m256; 8] = std::array::from_fn(|k| unsafe {
                        _mm256_loadu_ps(rows[8 * h + k].as_ptr().add(c * m + s))
                    });
                    for (j, v) in tile(r).into_iter().enumerate() {
                        // SAFETY: lane array `s + j < m ≤ dst.len()` has
                        // `SWEEP_ROWS ≥ 8h + 8` floats.
                        unsafe { _mm256_storeu_ps(dst[s + j].as_mut_ptr().add(8 * h), v) };
                    }
                }
            }
        }
        full
    }

    /// The columns `0..8·⌊m/8⌋` of [`super::transpose_out`]; returns where
    /// it stopped.
    #[target_feature(enable = "avx")]
    pub(super) fn lanes_to_rows(lanes: &Lanes, rows: &mut [&mut [f32]], m: usize) -> usize {
        assert!(rows.len() == SWEEP_ROWS && rows.iter().all(|r| r.len() >= 3 * m));
        let full = m / 8 * 8;
        for (c, src) in [&lanes.x, &lanes.y, &lanes.z].into_iter().enumerate() {
            assert!(src.len() >= m);
            for s in (0..full).step_by(8) {
                for h in 0..SWEEP_ROWS / 8 {
                    // SAFETY: as in `rows_to_lanes`.
                    let r: [__m256; 8] = std::array::from_fn(|j| unsafe {
                        _mm256_loadu_ps(src[s + j].as_ptr().add(8 * h))
                    });
                    for (k, v) in tile(r).into_iter().enumerate() {
                        // SAFETY: as in `rows_to_lanes`.
                        unsafe { _mm256_storeu_ps(rows[8 * h + k].as_mut_ptr().add(c * m + s), v) };
                    }
                }
            }
        }
        full
    }
}

/// Columns per block of the transposition into and out of [`Lanes`].
pub(super) const TRANSPOSE_BLOCK: usize = 16;
