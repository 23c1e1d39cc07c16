//! A spatial hash over boxes (a surface's triangles or edges, each grown
//! by how far it may reach this tick), so a query box finds every filed
//! box it overlaps, each once.
//!
//! Hand-written: parry3d's BVH answers one query at a time against a
//! fixed mesh, while a fabric's cells move every tick and a tick asks tens
//! of thousands of boxes at once. Here a build is one counting sort of
//! (bucket, box) entries, in box order (so the same boxes give the same
//! grid, whatever the threads), and a query reads buckets without locks.
//! A box spanning several cells is found once: only in the cell that holds
//! the low corner of its overlap with the query.

use glam::{IVec3, Vec3};

/// Most cells one box is filed under, or one query reads (a box far
/// larger than the cell, e.g. one stretched by a blow-up, is filed nowhere
/// past it).
const MAX_CELLS: i64 = 512;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct BoxGrid {
    /// Cell edge, m: the mean box's largest side.
    pub cell: f32,
    /// The boxes, grouped by bucket, each group in index order (each box
    /// beside its index, so a query reads a bucket in one run).
    entries: Vec<Entry>,
    /// Bucket `b`'s run of `entries`: `starts[b]..starts[b + 1]`.
    starts: Vec<u32>,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Entry {
    k: u32,
    lo: Vec3,
    hi: Vec3,
}

impl BoxGrid {
    /// A grid over `boxes` (`(lo, hi)` each; one not finite is filed nowhere).
    pub fn new(boxes: Vec<(Vec3, Vec3)>) -> BoxGrid {
        let (mut sum, mut count) = (0.0f64, 0usize);
        for (lo, hi) in &boxes {
            if lo.is_finite() && hi.is_finite() {
                sum += (*hi - *lo).max_element() as f64;
                count += 1;
            }
        }
        let cell = ((sum / count.max(1) as f64) as f32).max(1e-4);
        // Each box's buckets, each once (two of its cells may share one).
        // About as many buckets as filings (twice as many measured no faster).
        let spans: Vec<_> = (boxes.iter())
            .map(|&(lo, hi)| cells(lo, hi, cell))
            .collect();
        let filings: usize = (spans.iter().flatten())
            .map(|(l, h)| (*h - *l + IVec3::ONE).element_product() as usize)
            .sum();
        let buckets = filings.next_power_of_two().max(64);
        let mut filed: Vec<(u32, u32)> = Vec::with_capacity(filings);
        let mut mine: Vec<u32> = Vec::new();
        for (k, span) in spans.iter().enumerate() {
            let Some((l, h)) = *span else {
                continue;
            };
            mine.clear();
            for z in l.z..=h.z {
                for y in l.y..=h.y {
                    for x in l.x..=h.x {
                        mine.push(bucket(IVec3::new(x, y, z), buckets));
                    }
                }
            }
            mine.sort_unstable();
            mine.dedup();
            filed.extend(mine.iter().map(|&b| (b, k as u32)));
        }
        // Counting sort by bucket, stable: each bucket's boxes in index order.
        let mut starts = vec![0u32; buckets + 1];
        for &(b, _) in &filed {
            starts[b as usize + 1] += 1;
        }
        for b in 0..buckets {
            starts[b + 1] += starts[b];
        }
        let mut next = starts.clone();
        let mut entries = vec![Entry::default(); filed.len()];
        for &(b, k) in &filed {
            let (lo, hi) = boxes[k as usize];
            entries[next[b as usize] as usize] = Entry { k, lo, hi };
            next[b as usize] += 1;
        }
        BoxGrid {
            cell,
            entries,
            starts,
        }
    }

    /// Calls `found` once for each filed box that overlaps `lo`–`hi`, in an
    /// order that depends only on the boxes and the query.
    pub fn overlapping(&self, lo: Vec3, hi: Vec3, found: impl FnMut(u32)) {
        self.overlapping_after(lo, hi, 0, found);
    }

    /// Those of index `first` or more (a surface against itself asks for
    /// the boxes after its own, so each pair comes once).
    pub fn overlapping_after(&self, lo: Vec3, hi: Vec3, first: u32, mut found: impl FnMut(u32)) {
        let Some((l, h)) = cells(lo, hi, self.cell) else {
            return;
        };
        let buckets = self.starts.len().saturating_sub(1);
        if buckets == 0 {
            return;
        }
        for z in l.z..=h.z {
            for y in l.y..=h.y {
                for x in l.x..=h.x {
                    let c = IVec3::new(x, y, z);
                    let b = bucket(c, buckets) as usize;
                    let run = &self.entries[self.starts[b] as usize..self.starts[b + 1] as usize];
                    let from = if first == 0 {
                        0
                    } else {
                        run.partition_point(|e| e.k < first)
                    };
                    for e in &run[from..] {
                        let overlaps = lo.cmple(e.hi).all() && e.lo.cmple(hi).all();
                        // Found in one cell only: the one its overlap starts
                        // in (a query in one cell has no other).
                        if overlaps && (l == h || key(lo.max(e.lo), self.cell) == c) {
                            found(e.k);
                        }
                    }
                }
            }
        }
    }
}

/// The cells `lo`–`hi` spans, if finite and at most [`MAX_CELLS`].
fn cells(lo: Vec3, hi: Vec3, cell: f32) -> Option<(IVec3, IVec3)> {
    if !(lo.is_finite() && hi.is_finite()) || lo.cmpgt(hi).any() {
        return None;
    }
    let (l, h) = (key(lo, cell), key(hi, cell));
    let count = (h - l + IVec3::ONE).as_i64vec3();
    (count.x * count.y * count.z <= MAX_CELLS).then_some((l, h))
}

/// Cell `c`'s bucket of `buckets` (a power of two; Teschner et al. 2003).
#[inline]
fn bucket(c: IVec3, buckets: usize) -> u32 {
    let h = (c.x as u32).wrapping_mul(73_856_093)
        ^ (c.y as u32).wrapping_mul(19_349_663)
        ^ (c.z as u32).wrapping_mul(83_492_791);
    h & (buckets as u32 - 1)
}

#[inline]
fn key(p: Vec3, cell: f32) -> IVec3 {
    // Far coordinates clamp (they are refused at the API, ±10 km).
    let k = (p / cell).clamp(Vec3::splat(-1e9), Vec3::splat(1e9));
    // Floor by truncation, one down below zero: `f32::floor` is a libm
    // call on x86-64 without SSE4.1, and this runs per candidate.
    let t = k.as_ivec3();
    t - IVec3::select(k.cmplt(t.as_vec3()), IVec3::ONE, IVec3::ZERO)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn found(grid: &BoxGrid, lo: Vec3, hi: Vec3) -> Vec<u32> {
        let mut out = Vec::new();
        grid.overlapping(lo, hi, |k| out.push(k));
        out
    }

    #[test]
    fn a_query_finds_each_overlapping_box_once_and_no_other() {
        let boxes = vec![
            (Vec3::ZERO, Vec3::splat(0.01)),
            (Vec3::splat(1.0), Vec3::splat(1.01)),
            // Long: spans many cells of the grid.
            (Vec3::ZERO, Vec3::new(0.2, 0.001, 0.001)),
            (Vec3::NAN, Vec3::ONE),
        ];
        let grid = BoxGrid::new(boxes);
        assert_eq!(
            found(&grid, Vec3::splat(0.0005), Vec3::splat(0.006)),
            [0, 2]
        );
        let mut wide = found(&grid, Vec3::splat(-0.1), Vec3::splat(0.3));
        wide.sort_unstable();
        assert_eq!(wide, [0, 2]);
        assert_eq!(found(&grid, Vec3::splat(1.005), Vec3::splat(1.005)), [1]);
        assert_eq!(
            found(&grid, Vec3::new(0.15, 0.0, 0.0), Vec3::new(0.15, 0.0, 0.0)),
            [2]
        );
        assert!(found(&grid, Vec3::splat(0.5), Vec3::splat(0.5)).is_empty());
        assert!(found(&grid, Vec3::NAN, Vec3::ONE).is_empty());
    }

    /// Against every box tested one by one, over random boxes and queries.
    #[test]
    fn it_agrees_with_testing_every_box() {
        let mut seed = 7u64;
        let mut rand = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut random_box = |size: f32| {
            let lo = Vec3::new(rand(), rand(), rand());
            (lo, lo + Vec3::new(rand(), rand(), rand()) * size)
        };
        let boxes: Vec<_> = (0..500).map(|_| random_box(0.08)).collect();
        let grid = BoxGrid::new(boxes.clone());
        for _ in 0..200 {
            let (lo, hi) = random_box(0.1);
            let mut got = found(&grid, lo, hi);
            got.sort_unstable();
            let want: Vec<u32> = (0..boxes.len() as u32)
                .filter(|&k| {
                    let (bl, bh) = boxes[k as usize];
                    lo.cmple(bh).all() && bl.cmple(hi).all()
                })
                .collect();
            assert_eq!(got, want);
        }
    }
}
