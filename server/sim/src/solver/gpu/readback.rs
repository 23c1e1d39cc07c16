//! What comes back: the report, broken links, staged positions for readers, the host mirror's positions.

use std::sync::Arc;

use glam::Vec3;

use super::layout::REPORT_HEADER;

use crate::connectivity::{LinkDir, LinkId};
use crate::solver::Particles;

use super::encode::Submitted;
use super::solver::GpuSolver;

impl GpuSolver {
    /// Read a whole buffer (blocking).
    pub(super) fn read(&self, source: &wgpu::Buffer, floats: usize) -> Vec<f32> {
        let size = (floats * 4) as u64;
        let staging = self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(source, 0, &staging, 0, size);
        self.gpu.queue.submit([encoder.finish()]);
        map_blocking(&self.gpu.device, &staging, 0..size, |bytes| {
            bytemuck::cast_slice::<u8, f32>(bytes).to_vec()
        })
    }

    /// Bring the mirror's positions up to date with the GPU.
    pub(super) fn sync_host(&mut self) {
        if self.host_fresh {
            return;
        }
        let len = self.host.lattice().dims.len();
        let pos = self.read(self.role(1), len);
        let prev = self.read(self.role(0), len);
        self.host.set_positions(pos, prev);
        self.host_fresh = true;
    }

    /// Broken links words `[dir << 24 | s << 12 | t]` in the CPU's order
    /// (row, weft before warp, `s`).
    pub(super) fn decode_broken(words: &[u32]) -> Vec<LinkId> {
        let mut links: Vec<LinkId> = words
            .iter()
            .map(|&w| LinkId {
                dir: if w >> 24 == 0 {
                    LinkDir::Weft
                } else {
                    LinkDir::Warp
                },
                s: (w >> 12) & 0xfff,
                t: w & 0xfff,
            })
            .collect();
        links.sort_by_key(|l| (l.t, l.dir as u8, l.s));
        links
    }

    pub(super) fn staged_particles(&self, staging: usize) -> Particles {
        let dims = self.host.lattice().dims;
        let size = (dims.len() * 4) as u64;
        let buf = map_blocking(
            &self.gpu.device,
            &self.bufs.staging[staging],
            0..size,
            |bytes| bytemuck::cast_slice::<u8, f32>(bytes).to_vec(),
        );
        particles_of(&buf, dims.m, dims.n, dims.species)
    }
}

/// Positions in the row-blocked layout, as [`Particles`].
pub(super) fn particles_of(buf: &[f32], m: usize, n: usize, species: usize) -> Particles {
    let collect = |sp: usize| {
        let mut v = Vec::with_capacity(m * n);
        for t in 0..n {
            let at = |c: usize| ((t * species + sp) * 3 + c) * m;
            let (x, y, z) = (&buf[at(0)..][..m], &buf[at(1)..][..m], &buf[at(2)..][..m]);
            v.extend((0..m).map(|s| Vec3::new(x[s], y[s], z[s])));
        }
        v
    };
    Particles {
        m,
        n,
        weft: collect(0),
        warp: if species == 2 { collect(1) } else { Vec::new() },
    }
}

/// Map `range` of `buffer` for reading, wait, and pass its bytes to `read`.
pub(super) fn map_blocking<T>(
    device: &wgpu::Device,
    buffer: &wgpu::Buffer,
    range: std::ops::Range<u64>,
    read: impl FnOnce(&[u8]) -> T,
) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    buffer.map_async(wgpu::MapMode::Read, range.clone(), move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("the GPU device was lost");
    rx.recv()
        .expect("map callback")
        .expect("a readback buffer maps");
    let out = {
        let view = buffer.get_mapped_range(range).expect("mapped range");
        read(&view)
    };
    buffer.unmap();
    out
}

/// A tick's report as read back.
pub(super) struct Report {
    pub(super) max_strain: [f32; 2],
    /// No particle went non-finite.
    pub(super) finite: bool,
    /// Per-workgroup partial sums of the kinetic energy (scaled later).
    pub(super) partials: Vec<f32>,
    /// Overloaded links, as the measure pass packs them.
    pub(super) broken_words: Vec<u32>,
}

impl GpuSolver {
    /// Waits for the tick and reads its report (a second read for broken
    /// links past the inline ones); records the GPU time and the staged
    /// positions.
    pub(super) fn read_report(&mut self, s: &Submitted) -> Report {
        let gpu = Arc::clone(&self.gpu);
        let (device, queue) = (&gpu.device, &gpu.queue);
        let period = queue.get_timestamp_period() as f64;
        let has_ts = self.bufs.timestamps.is_some();
        let (header_bytes, ts_at) = (s.header_bytes, s.ts_at);
        let (words, partials, ticks) = map_blocking(
            device,
            &self.bufs.readback,
            0..ts_at + if has_ts { 16 } else { 0 },
            |b| {
                let words: Vec<u32> =
                    bytemuck::cast_slice::<u8, u32>(&b[..header_bytes as usize]).to_vec();
                let partials: Vec<f32> =
                    bytemuck::cast_slice::<u8, f32>(&b[header_bytes as usize..ts_at as usize])
                        .to_vec();
                let ticks: Option<[u64; 2]> = has_ts
                    .then(|| bytemuck::pod_read_unaligned(&b[ts_at as usize..ts_at as usize + 16]));
                (words, partials, ticks)
            },
        );
        self.gpu_ms = ticks
            .filter(|[a, b]| b > a)
            .map(|[a, b]| (b - a) as f64 * period / 1e6);
        let count = words[3] as usize;
        let mut broken_words: Vec<u32> =
            words[REPORT_HEADER..REPORT_HEADER + count.min(s.inline)].to_vec();
        if count > s.inline {
            let cap = self.offsets.broken_cap;
            let rest = self.read(&self.bufs.report, REPORT_HEADER + count.min(cap));
            broken_words = bytemuck::cast_slice::<f32, u32>(&rest[REPORT_HEADER..]).to_vec();
        }
        if let Some(staging) = s.streaming {
            self.staged = Some((self.host.clock().0 + 1, staging));
            self.next_staging = 1 - staging;
        }
        Report {
            max_strain: [f32::from_bits(words[0]), f32::from_bits(words[1])],
            finite: words[2] == 0,
            partials,
            broken_words,
        }
    }
}
