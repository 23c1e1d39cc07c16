//! Slice arithmetic the passes share: component views of a row and element-wise sums.

/// Three component slices of `len` floats starting at `starts`.
#[inline]
pub(super) fn xyz(buf: &[f32], starts: [usize; 3], len: usize) -> [&[f32]; 3] {
    starts.map(|i| &buf[i..i + len])
}

#[inline]
pub(super) fn add(dst: &mut [f32], src: &[f32]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d += *s;
    }
}

#[inline]
pub(super) fn sub(dst: &mut [f32], src: &[f32]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d -= *s;
    }
}

#[inline]
pub(super) fn add_scaled(dst: &mut [f32], src: &[f32], k: f32) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d += *s * k;
    }
}

/// Elements `s` and `s + 1`, both mutable.
#[inline(always)]
pub(super) fn pair<T>(v: &mut [T], s: usize) -> (&mut T, &mut T) {
    let (a, b) = v[s..s + 2].split_at_mut(1);
    (&mut a[0], &mut b[0])
}
