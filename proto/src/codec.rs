//! The particle frame encoding of `twill.v1.Frame` (see the proto's comment
//! on `Frame`): 16-bit quantization in a grid box, keyframes and deltas,
//! per-plane prediction, zigzag LEB128 varints, zlib.
//!
//! Written here rather than taken from a crate: the layout is ours (planes
//! by axis and species, a delta against a keyframe on the same grid), and the
//! pieces (a varint, a zigzag, a second difference) are a few lines each; the
//! only heavy part, deflate, is zlib-rs (the run-only search of the grid
//! predictors) and `miniz_oxide` (the rest, and inflate).

use thiserror::Error;

/// Largest quantized value: positions use the full 16 bits.
pub const Q_MAX: f32 = 65535.0;

#[derive(Debug, Error, PartialEq, Eq)]
pub enum CodecError {
    #[error("frame data is not valid zlib: {0}")]
    Zlib(String),
    #[error("frame data ends inside a varint or holds {got} values where {want} were expected")]
    Length { got: usize, want: usize },
    #[error("frame predictor {0} is not 1, 2, 3 or 4")]
    Predictor(u32),
    #[error("a decoded value {0} is outside 0..=65535")]
    Range(i64),
    #[error("delta frame needs keyframe {0}, which this decoder does not hold")]
    MissingBase(u64),
}

/// A quantization grid: the box `[min, max]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl Grid {
    /// The keyframe box for `points`: their bounding box grown by a quarter of
    /// its largest extent, at least `min_margin` (m), so the fabric can move
    /// for a while before a new keyframe is needed.
    pub fn around(points: &[[f32; 3]], min_margin: f32) -> Grid {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in points {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        if points.is_empty() {
            lo = [0.0; 3];
            hi = [0.0; 3];
        }
        let extent = (0..3).map(|a| hi[a] - lo[a]).fold(0.0f32, f32::max);
        let margin = (0.25 * extent).max(min_margin);
        Grid {
            min: lo.map(|v| v - margin),
            max: hi.map(|v| v + margin),
        }
    }

    /// The largest decoding error on each axis, m: half a grid step.
    pub fn error_bound(&self) -> [f32; 3] {
        std::array::from_fn(|a| (self.max[a] - self.min[a]) / (2.0 * Q_MAX))
    }

    fn scale(&self, a: usize) -> f32 {
        let d = self.max[a] - self.min[a];
        if d > 0.0 { Q_MAX / d } else { 0.0 }
    }

    /// Quantized planes (x of all particles, then y, then z), or `None` when
    /// a particle lies outside the box (or is not finite).
    pub fn quantize(&self, particles: &[[f32; 3]]) -> Option<Vec<u16>> {
        // Rounds to nearest (ties to even) by adding and taking away 2²³,
        // exact for 0 ≤ v < 2²³: `f32::round` is a libm call per value on
        // baseline x86-64, this loop vectorises (about 2 ms of a 256² frame).
        const SHIFT: f32 = 8_388_608.0;
        let n = particles.len();
        let mut q = vec![0u16; 3 * n];
        let mut inside = true;
        for a in 0..3 {
            let (lo, k) = (self.min[a], self.scale(a));
            let plane = &mut q[a * n..(a + 1) * n];
            for (out, p) in plane.iter_mut().zip(particles) {
                let v = (p[a] - lo) * k;
                // Rounds into 0..=MAX; false for NaN.
                inside &= v > -0.5 && v < Q_MAX + 0.5;
                *out = ((v + SHIFT) - SHIFT) as u16;
            }
        }
        inside.then_some(q)
    }

    /// Positions from quantized planes.
    pub fn dequantize(&self, q: &[u16]) -> Vec<[f32; 3]> {
        let n = q.len() / 3;
        let step: [f32; 3] = std::array::from_fn(|a| (self.max[a] - self.min[a]) / Q_MAX);
        (0..n)
            .map(|i| std::array::from_fn(|a| self.min[a] + q[a * n + i] as f32 * step[a]))
            .collect()
    }
}

fn zigzag(v: i32) -> u32 {
    ((v << 1) ^ (v >> 31)) as u32
}

fn unzigzag(u: u32) -> i32 {
    ((u >> 1) as i32) ^ -((u & 1) as i32)
}

fn put_varint(out: &mut Vec<u8>, mut u: u32) {
    while u >= 0x80 {
        out.push((u as u8) | 0x80);
        u >>= 7;
    }
    out.push(u as u8);
}

/// The planar guess (predictor 3) of value `j` of a plane from the values
/// before it: left + above − above-left, with the one neighbour there is on
/// the first row and column.
#[inline]
fn planar(v: &[i32], j: usize, row: usize) -> i32 {
    let (s, t) = (j % row, j / row);
    match (s, t) {
        (0, 0) => 0,
        (_, 0) => v[j - 1],
        (0, _) => v[j - row],
        _ => v[j - 1]
            .wrapping_add(v[j - row])
            .wrapping_sub(v[j - row - 1]),
    }
}

/// Predictor 4's guess of the planar residual at `(s, t)` from the planar
/// residuals `up_left` and `up_right` at `(s − 1, t − 1)` and `(s + 1, t − 1)`
/// (`None` outside the plane): their mean rounded down, the one there is,
/// or 0.
///
/// Why: the planar residuals of a woven fabric are a checkerboard whose
/// amplitude changes slowly over the cloth (the crimp of a plain weave, and
/// the grid-scale mode every mass-spring lattice keeps), so a residual is
/// close to those on its diagonals and the opposite of those beside it.
#[inline]
fn diagonal_guess(up_left: Option<i32>, up_right: Option<i32>) -> i32 {
    match (up_left, up_right) {
        (Some(a), Some(b)) => a.wrapping_add(b) >> 1,
        (Some(a), None) | (None, Some(a)) => a,
        (None, None) => 0,
    }
}

/// Predictor 4's guess of the planar residual of value `j` of a plane, from
/// `e`, the planar residuals of the values before it.
#[inline]
fn diagonal_of(e: &[i32], j: usize, row: usize) -> i32 {
    let (s, t) = (j % row, j / row);
    if t == 0 {
        return 0;
    }
    let up = j - row;
    diagonal_guess((s > 0).then(|| e[up - 1]), (s + 1 < row).then(|| e[up + 1]))
}

/// The prediction of value `j` of a plane from the values before it, for
/// predictors 1 to 3 (predictor 4 adds [`diagonal_of`] to predictor 3's).
#[inline]
fn predict(v: &[i32], j: usize, row: usize, predictor: u32) -> i32 {
    match predictor {
        1 => {
            if j >= 1 {
                v[j - 1]
            } else {
                0
            }
        }
        2 => match j {
            0 => 0,
            1 => v[0],
            _ => v[j - 1].wrapping_mul(2).wrapping_sub(v[j - 2]),
        },
        _ => planar(v, j, row),
    }
}

/// Residuals of one plane under predictor 3 or 4, row by row without a
/// division per value (the server's path): `plane.len()` is a multiple of
/// `row`.
fn put_rows(raw: &mut Vec<u8>, plane: &[i32], row: usize, predictor: u32) {
    let mut above = vec![0i32; row];
    let mut here = vec![0i32; row];
    for (t, r) in plane.chunks(row).enumerate() {
        let up = if t > 0 {
            &plane[(t - 1) * row..t * row]
        } else {
            &[][..]
        };
        for s in 0..row {
            let guess = match (s, t) {
                (0, 0) => 0,
                (_, 0) => r[s - 1],
                (0, _) => up[0],
                _ => r[s - 1].wrapping_add(up[s]).wrapping_sub(up[s - 1]),
            };
            here[s] = r[s].wrapping_sub(guess);
        }
        if predictor == 3 || t == 0 {
            for &e in &here {
                put_varint(raw, zigzag(e));
            }
        } else {
            for s in 0..row {
                let g = diagonal_guess(
                    (s > 0).then(|| above[s - 1]),
                    (s + 1 < row).then(|| above[s + 1]),
                );
                put_varint(raw, zigzag(here[s].wrapping_sub(g)));
            }
        }
        std::mem::swap(&mut above, &mut here);
    }
}

/// Planes at least this long are coded in parallel, each to its own run of
/// deflate blocks (smaller frames are not worth the threads).
const PARALLEL_PLANE: usize = 4096;

/// The varint residuals of one plane under `predictor`.
fn plane_residuals(raw: &mut Vec<u8>, plane: &[i32], row: usize, predictor: u32) {
    if (predictor == 3 || predictor == 4) && plane.len().is_multiple_of(row) {
        put_rows(raw, plane, row, predictor);
    } else if predictor == 4 {
        let e: Vec<i32> = (0..plane.len())
            .map(|j| plane[j].wrapping_sub(planar(plane, j, row)))
            .collect();
        for j in 0..plane.len() {
            put_varint(raw, zigzag(e[j].wrapping_sub(diagonal_of(&e, j, row))));
        }
    } else {
        for j in 0..plane.len() {
            put_varint(
                raw,
                zigzag(plane[j].wrapping_sub(predict(plane, j, row, predictor))),
            );
        }
    }
}

/// Raw deflate of `raw`, ended by a sync flush (an empty stored block, so
/// the next part starts on a byte) or, for the last part, by the final
/// block: a search for runs only (`runs_only`, zlib's `Z_RLE`, where the
/// level changes nothing), else zlib's string search at `level`.
///
/// zlib-rs (zlib-ng's algorithms) codes the run-only search in about
/// two thirds of miniz_oxide's time on a 256² frame; miniz_oxide, which
/// the geometry frames keep, does the string search, as before.
fn deflate_part(raw: &[u8], level: u8, runs_only: bool, last: bool) -> Vec<u8> {
    if runs_only {
        return deflate_runs(raw, last);
    }
    use miniz_oxide::deflate::core::{
        CompressorOxide, TDEFLFlush, TDEFLStatus, compress_to_output,
        create_comp_flags_from_zip_params,
    };
    // Negative window bits: raw deflate, the zlib wrapper is written once
    // around all the parts.
    let flags = create_comp_flags_from_zip_params(level.into(), -15, 0);
    let mut compressor = CompressorOxide::new(flags);
    let mut out = Vec::with_capacity(raw.len() / 2 + 64);
    let flush = if last {
        TDEFLFlush::Finish
    } else {
        TDEFLFlush::Sync
    };
    let (status, _) = compress_to_output(&mut compressor, raw, flush, |bytes| {
        out.extend_from_slice(bytes);
        true
    });
    debug_assert!(
        matches!(status, TDEFLStatus::Okay | TDEFLStatus::Done),
        "{status:?}"
    );
    out
}

/// [`deflate_part`] with the run-only search (`Z_RLE`), by zlib-rs.
fn deflate_runs(raw: &[u8], last: bool) -> Vec<u8> {
    use zlib_rs::{Deflate, DeflateConfig, DeflateFlush, Status, Strategy};
    let mut deflate = Deflate::new_with_config(DeflateConfig {
        // A run search has no probes to set: every level above 0 (0 would
        // store) codes alike.
        level: 1,
        window_bits: -15, // raw deflate
        strategy: Strategy::Rle,
        ..DeflateConfig::default()
    });
    let flush = if last {
        DeflateFlush::Finish
    } else {
        DeflateFlush::SyncFlush
    };
    // Room for incompressible input (stored blocks) and the flush's marker:
    // one call does it all, but a call that fills the buffer gets more.
    let room = zlib_rs::compress_bound(raw.len()) + 16;
    let mut out = Vec::new();
    let mut consumed = 0;
    loop {
        let start = out.len();
        out.resize(start + room, 0);
        let (total_in, total_out) = (deflate.total_in(), deflate.total_out());
        let status = deflate
            .compress(&raw[consumed..], &mut out[start..], flush)
            .expect("a deflate stream of our own configuration");
        consumed += (deflate.total_in() - total_in) as usize;
        let written = (deflate.total_out() - total_out) as usize;
        out.truncate(start + written);
        let flushed = if last {
            status == Status::StreamEnd
        } else {
            written < room
        };
        if consumed == raw.len() && flushed {
            return out;
        }
    }
}

/// Predicts each plane of `values` (planes of `plane_len`, rows of `row`)
/// with `predictor` (1: previous value, 2: linear along the plane, 3:
/// planar from the left, upper and upper-left neighbours, 4: planar, then
/// the planar residual predicted from the two above it on the diagonals),
/// varint-codes the residuals and zlib-compresses them.
///
/// Under the grid predictors (3, 4) deflate looks for runs only (zlib's
/// `Z_RLE`), not for earlier strings: the residuals of a moving fabric
/// hold no repeats worth a match, so searching for them costs time and
/// bytes (block codes spent on poor matches), while the runs of a fabric
/// at rest still shrink to almost nothing. On a delta of the 128² and the
/// 256² demo curtain that is 2 % and 10 % fewer bytes than level 1's
/// matching (2.19 → 2.16 and 1.59 → 1.43 bytes per particle).
///
/// Long planes are coded in parallel (rayon), each plane deflated on its
/// own and the parts joined as pigz joins them: one zlib header, the
/// parts' blocks (all but the last end in a sync flush), one Adler-32 of
/// the whole. It is one zlib stream like any other.
pub fn encode_values(
    values: &[i32],
    plane_len: usize,
    row: usize,
    predictor: u32,
    level: u8,
) -> Vec<u8> {
    use rayon::prelude::*;
    let row = row.max(1);
    let plane_len = plane_len.max(1);
    let runs_only = predictor >= 3;
    let code = |planes: &[i32], last: bool| {
        let mut raw = Vec::with_capacity(planes.len() * 2);
        for plane in planes.chunks(plane_len) {
            plane_residuals(&mut raw, plane, row, predictor);
        }
        let part = deflate_part(&raw, level, runs_only, last);
        (raw, part)
    };
    // (the varint bytes, their deflate part), one part per plane or one in all
    let parts: Vec<(Vec<u8>, Vec<u8>)> = if plane_len < PARALLEL_PLANE || values.len() <= plane_len
    {
        vec![code(values, true)]
    } else {
        let planes = values.len().div_ceil(plane_len);
        values
            .par_chunks(plane_len)
            .enumerate()
            .map(|(k, plane)| code(plane, k + 1 == planes))
            .collect()
    };
    // CMF 0x78 (deflate, 32 KiB window), FLG 0x01: no dictionary, the
    // check bits making 0x7801 a multiple of 31.
    let mut out = Vec::with_capacity(6 + parts.iter().map(|p| p.1.len()).sum::<usize>());
    out.extend_from_slice(&[0x78, 0x01]);
    let mut adler = 1u32;
    for (raw, part) in &parts {
        adler = miniz_oxide::mz_adler32_oxide(adler, raw);
        out.extend_from_slice(part);
    }
    out.extend_from_slice(&adler.to_be_bytes());
    out
}

/// The inverse of [`encode_values`]: exactly `count` values.
pub fn decode_values(
    data: &[u8],
    count: usize,
    plane_len: usize,
    row: usize,
    predictor: u32,
) -> Result<Vec<i32>, CodecError> {
    if !(1..=4).contains(&predictor) {
        return Err(CodecError::Predictor(predictor));
    }
    // A varint of a 32-bit value takes at most 5 bytes: a bigger output is
    // not a frame of this size (and a zlib bomb stops here).
    let raw = miniz_oxide::inflate::decompress_to_vec_zlib_with_limit(data, count * 5 + 16)
        .map_err(|e| CodecError::Zlib(format!("{:?}", e.status)))?;
    let mut out = Vec::with_capacity(count);
    // Predictor 4: the planar residual of every value decoded so far.
    let mut planar_residuals: Vec<i32> = Vec::new();
    let mut bytes = raw.iter();
    let plane_len = plane_len.max(1);
    let row = row.max(1);
    while out.len() < count {
        let mut u: u32 = 0;
        let mut shift = 0;
        loop {
            let Some(&b) = bytes.next() else {
                return Err(CodecError::Length {
                    got: out.len(),
                    want: count,
                });
            };
            if shift < 32 {
                u |= ((b & 0x7f) as u32) << shift;
            }
            shift += 7;
            if b & 0x80 == 0 {
                break;
            }
        }
        let start = out.len() - out.len() % plane_len;
        let j = out.len() - start;
        let r = unzigzag(u);
        if predictor == 4 {
            let p = planar(&out[start..], j, row);
            let e = diagonal_of(&planar_residuals[start..], j, row).wrapping_add(r);
            planar_residuals.push(e);
            out.push(p.wrapping_add(e));
        } else {
            out.push(predict(&out[start..], j, row, predictor).wrapping_add(r));
        }
    }
    if bytes.next().is_some() {
        return Err(CodecError::Length {
            got: count + 1,
            want: count,
        });
    }
    Ok(out)
}

/// The predictor the server uses, for keyframes and deltas alike: a fabric's
/// positions (and their changes) are smooth over the weave grid, so the
/// planar guess from three neighbours leaves small residuals, and those
/// residuals form a checkerboard, so the diagonal guess of predictor 4
/// takes out most of what is left (the demo curtain's deltas code in 19 %
/// fewer bytes than under predictor 3 at 128², 28 % at 256²: `cargo run
/// --release -p twill-server --example frame_entropy -- 128`).
pub const PREDICTOR: u32 = 4;

/// Keyframe data of quantized planes (planes of `plane_len` = points per
/// species, rows of `row` = warp count).
pub fn encode_key(q: &[u16], plane_len: usize, row: usize, level: u8) -> Vec<u8> {
    let v: Vec<i32> = q.iter().map(|&x| x as i32).collect();
    encode_values(&v, plane_len, row, PREDICTOR, level)
}

/// Delta data of `q` against the keyframe's `base` (same grid, same length).
pub fn encode_delta(q: &[u16], base: &[u16], plane_len: usize, row: usize, level: u8) -> Vec<u8> {
    let v: Vec<i32> = q
        .iter()
        .zip(base)
        .map(|(&a, &b)| a as i32 - b as i32)
        .collect();
    encode_values(&v, plane_len, row, PREDICTOR, level)
}

/// Quantized planes from a frame's data: `base` is the keyframe's planes for
/// a delta, `None` for a keyframe. `particle_count` counts every particle.
pub fn decode_q(
    data: &[u8],
    particle_count: usize,
    plane_len: usize,
    row: usize,
    predictor: u32,
    base: Option<&[u16]>,
) -> Result<Vec<u16>, CodecError> {
    let count = 3 * particle_count;
    let v = decode_values(data, count, plane_len, row, predictor)?;
    let mut q = Vec::with_capacity(count);
    for (i, x) in v.into_iter().enumerate() {
        let x = x as i64 + base.map_or(0, |b| b.get(i).copied().unwrap_or(0) as i64);
        if !(0..=65535).contains(&x) {
            return Err(CodecError::Range(x));
        }
        q.push(x as u16);
    }
    Ok(q)
}

/// Decodes a stream of frames of one fabric, keeping the last keyframe.
#[derive(Default)]
pub struct FrameDecoder {
    key: Option<(u64, Vec<u16>)>,
}

impl FrameDecoder {
    /// Positions of every particle (weft particles, then warp particles, by
    /// point index) of `frame`.
    pub fn decode(&mut self, frame: &crate::v1::Frame) -> Result<Vec<[f32; 3]>, CodecError> {
        use crate::v1::FrameKind;
        let count = frame.point_count as usize * frame.particles_per_point as usize;
        let (plane, row) = (frame.point_count as usize, frame.row_length as usize);
        let v3 = |v: &Option<crate::v1::Vec3>| v.as_ref().map_or([0.0; 3], |v| [v.x, v.y, v.z]);
        let grid = Grid {
            min: v3(&frame.grid_min),
            max: v3(&frame.grid_max),
        };
        let q = if frame.kind == FrameKind::Key as i32 {
            let q = decode_q(&frame.data, count, plane, row, frame.predictor, None)?;
            self.key = Some((frame.key_id, q.clone()));
            q
        } else {
            match &self.key {
                Some((id, base)) if *id == frame.key_id && base.len() == 3 * count => {
                    decode_q(&frame.data, count, plane, row, frame.predictor, Some(base))?
                }
                _ => return Err(CodecError::MissingBase(frame.key_id)),
            }
        };
        Ok(grid.dequantize(&q))
    }
}

/// Float planes (each of `plane_len` values, rows of `row`) quantized to
/// 0..=65535 over each plane's own range and coded as frame data: the
/// ranges (`min`, `max` per plane) and the data.
pub fn encode_planes(planes: &[&[f32]], row: usize, level: u8) -> (Vec<f32>, Vec<f32>, Vec<u8>) {
    let (mut lo, mut hi, mut q) = (Vec::new(), Vec::new(), Vec::new());
    for plane in planes {
        let finite = plane.iter().copied().filter(|v| v.is_finite());
        let (a, b) = finite.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        let (a, b) = if a <= b { (a, b) } else { (0.0, 0.0) };
        let scale = if b > a { Q_MAX / (b - a) } else { 0.0 };
        q.extend(plane.iter().map(|&v| {
            let v = if v.is_finite() { v } else { a };
            ((v - a) * scale).round().clamp(0.0, Q_MAX) as i32
        }));
        lo.push(a);
        hi.push(b);
    }
    let plane_len = planes.first().map_or(1, |p| p.len());
    (lo, hi, encode_values(&q, plane_len, row, PREDICTOR, level))
}

/// The inverse of [`encode_planes`]: `min.len()` planes of `plane_len`.
pub fn decode_planes(
    data: &[u8],
    min: &[f32],
    max: &[f32],
    plane_len: usize,
    row: usize,
    predictor: u32,
) -> Result<Vec<Vec<f32>>, CodecError> {
    let v = decode_values(data, min.len() * plane_len, plane_len, row, predictor)?;
    Ok((v.chunks(plane_len.max(1)).zip(min.iter().zip(max)))
        .map(|(q, (&a, &b))| q.iter().map(|&x| a + (b - a) * x as f32 / Q_MAX).collect())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zigzag_round_trips() {
        for v in [0, 1, -1, 2, -2, 65535, -65535, i32::MAX, i32::MIN] {
            assert_eq!(unzigzag(zigzag(v)), v);
        }
        assert_eq!([0, -1, 1, -2].map(zigzag), [0, 1, 2, 3]);
    }

    #[test]
    fn key_and_delta_round_trip_within_the_bound() {
        let pts: Vec<[f32; 3]> = (0..500)
            .map(|i| {
                [
                    (i as f32 * 0.01).sin(),
                    i as f32 * 1e-3,
                    (i as f32 * 0.37).cos() * 0.1,
                ]
            })
            .collect();
        let grid = Grid::around(&pts, 0.05);
        let q = grid.quantize(&pts).unwrap();
        let data = encode_key(&q, 250, 25, 3);
        let back = grid.dequantize(&decode_q(&data, pts.len(), 250, 25, PREDICTOR, None).unwrap());
        let bound = grid.error_bound();
        for (a, b) in pts.iter().zip(&back) {
            for k in 0..3 {
                assert!(
                    (a[k] - b[k]).abs() <= bound[k] * 1.001 + 1e-6,
                    "{a:?} {b:?}"
                );
            }
        }
        let moved: Vec<[f32; 3]> = pts
            .iter()
            .map(|p| [p[0] + 0.01, p[1] - 0.002, p[2]])
            .collect();
        let q2 = grid.quantize(&moved).unwrap();
        let d = encode_delta(&q2, &q, 250, 25, 3);
        assert_eq!(
            decode_q(&d, pts.len(), 250, 25, PREDICTOR, Some(&q)).unwrap(),
            q2
        );
        for predictor in 1..=4 {
            let v: Vec<i32> = (0..300).map(|i| (i * i % 97) - 40).collect();
            assert_eq!(
                decode_values(
                    &encode_values(&v, 100, 10, predictor, 1),
                    300,
                    100,
                    10,
                    predictor
                )
                .unwrap(),
                v
            );
        }
    }

    #[test]
    fn every_predictor_round_trips_rows_that_do_not_divide_the_plane() {
        // 100-value planes in rows of 7: the encoder's general path, not
        // the row-by-row one, and rows of 1 (no diagonal neighbours).
        let v: Vec<i32> = (0..300).map(|i| (i * 37 % 101) - 50).collect();
        for row in [7, 1, 100, 150] {
            for predictor in 1..=4 {
                let data = encode_values(&v, 100, row, predictor, 1);
                assert_eq!(
                    decode_values(&data, 300, 100, row, predictor).unwrap(),
                    v,
                    "predictor {predictor}, row {row}"
                );
            }
        }
    }

    #[test]
    fn planes_coded_in_parallel_parts_make_one_zlib_stream() {
        // Six planes of 64 × 80 (at least PARALLEL_PLANE): one part each.
        let plane = 64 * 80;
        assert!(plane >= PARALLEL_PLANE);
        let v: Vec<i32> = (0..6 * plane)
            .map(|i| ((i % 64) * (i / 64 % 80)) as i32 % 997 - (i / plane) as i32 * 300)
            .collect();
        for predictor in 1..=4 {
            let data = encode_values(&v, plane, 64, predictor, 1);
            // Any zlib reader takes it: here miniz's own, without our framing.
            let raw = miniz_oxide::inflate::decompress_to_vec_zlib(&data).expect("valid zlib");
            let mut one = Vec::new();
            for p in v.chunks(plane) {
                plane_residuals(&mut one, p, 64, predictor);
            }
            assert_eq!(raw, one, "predictor {predictor}");
            assert_eq!(
                decode_values(&data, v.len(), plane, 64, predictor).unwrap(),
                v
            );
        }
    }

    #[test]
    fn incompressible_parts_and_empty_ones_still_make_one_zlib_stream() {
        // Noise over ±2^20 (an LCG): residuals deflate cannot shrink, so the
        // run-only coder falls back to stored blocks, in parallel parts and
        // in one; and all-zero planes, one run each.
        let plane = 64 * 80;
        let mut x = 0x2545_f491u32;
        let noise: Vec<i32> = (0..6 * plane)
            .map(|_| {
                x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (x >> 11) as i32 - (1 << 20)
            })
            .collect();
        let zeros = vec![0i32; 6 * plane];
        for v in [&noise, &zeros] {
            for (plane_len, row) in [(plane, 64), (100, 10)] {
                let len = if plane_len == plane { v.len() } else { 600 };
                let v = &v[..len];
                let data = encode_values(v, plane_len, row, 4, 1);
                let raw = miniz_oxide::inflate::decompress_to_vec_zlib(&data).expect("valid zlib");
                let mut one = Vec::new();
                for p in v.chunks(plane_len) {
                    plane_residuals(&mut one, p, row, 4);
                }
                assert_eq!(raw, one);
                assert_eq!(decode_values(&data, len, plane_len, row, 4).unwrap(), v);
            }
        }
        // The noise does not shrink; the zeros nearly vanish.
        let stored = encode_values(&noise, plane, 64, 4, 1).len();
        assert!(stored > 2 * noise.len(), "{stored} bytes");
        assert!(encode_values(&zeros, plane, 64, 4, 1).len() < 200);
    }

    #[test]
    fn the_diagonal_guess_takes_a_checkerboard_out_of_the_planar_residuals() {
        // A smooth surface plus a crimp checkerboard whose amplitude drifts
        // over the cloth, and a little noise (an LCG), quantized: what a
        // plain weave frame looks like.
        let (m, n) = (64usize, 64usize);
        let mut seed = 12345u32;
        let v: Vec<i32> = (0..m * n)
            .map(|i| {
                seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let noise = (seed >> 24) as f32 / 32.0 - 4.0;
                let (s, t) = ((i % m) as f32, (i / m) as f32);
                let smooth = 2000.0 * (0.05 * s).sin() + 30.0 * t + 0.4 * s * t;
                let sign = if (i % m + i / m) % 2 == 0 { 1.0 } else { -1.0 };
                (30_000.0 + smooth + noise + sign * (20.0 + 0.2 * s)).round() as i32
            })
            .collect();
        let planar = encode_values(&v, m * n, m, 3, 6).len();
        let diagonal = encode_values(&v, m * n, m, 4, 6).len();
        assert!(
            (diagonal as f64) < 0.8 * planar as f64,
            "predictor 4: {diagonal} bytes, predictor 3: {planar}"
        );
        assert_eq!(
            decode_values(&encode_values(&v, m * n, m, 4, 6), m * n, m * n, m, 4).unwrap(),
            v
        );
    }

    #[test]
    fn outside_the_grid_or_nan_does_not_quantize() {
        let grid = Grid {
            min: [0.0; 3],
            max: [1.0; 3],
        };
        assert!(grid.quantize(&[[1.5, 0.0, 0.0]]).is_none());
        assert!(grid.quantize(&[[f32::NAN, 0.0, 0.0]]).is_none());
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        assert!(decode_q(&[1, 2, 3], 10, 10, 5, 1, None).is_err());
        let short = encode_values(&[1, 2, 3], 3, 3, 1, 1);
        assert!(matches!(
            decode_q(&short, 2, 2, 2, 1, None),
            Err(CodecError::Length { .. })
        ));
        assert_eq!(
            decode_values(&short, 3, 3, 3, 7),
            Err(CodecError::Predictor(7))
        );
        assert_eq!(
            decode_values(&short, 3, 3, 3, 0),
            Err(CodecError::Predictor(0))
        );
    }
}
