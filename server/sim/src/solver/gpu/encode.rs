//! The tick's one submission: the rollback copy, one compute pass with every substep's dispatches in the CPU's order, and the report's copies.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use super::layout::{GROUP, MEASURE_GROUP, REPORT_HEADER, SHARED_ROW, STEP_SLOT};

use crate::solver::Model;
use crate::solver::cpu::TickInputs;

use super::buffers::INLINE_BROKEN;
use super::solver::GpuSolver;

impl GpuSolver {
    /// Encode one tick's substeps into `pass`.
    pub(super) fn encode_substeps(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        inputs: &TickInputs,
        pinned: bool,
    ) {
        let p = &self.gpu.pipelines;
        let dims = self.host.lattice().dims;
        let (m, n, species) = (dims.m as u32, dims.n as u32, dims.species as u32);
        let gx = m.div_ceil(GROUP);
        let params = &self.host.sim_params();
        let limiting = params.strain_limit.is_finite();
        let shared = dims.m <= SHARED_ROW;
        let weft = if shared {
            &p.weft_shared
        } else {
            &p.weft_global
        };
        let tethers = limiting && !self.host.tether_pins().is_empty();
        for k in 0..inputs.substeps {
            let rot = (self.rot + k as usize) % 3;
            pass.set_bind_group(
                0,
                &self.bufs.bind_groups[rot],
                &[(k as u64 * STEP_SLOT) as u32],
            );
            pass.set_pipeline(&p.mids);
            pass.dispatch_workgroups(gx, n, 1);
            if self.wind_on(inputs) {
                pass.set_pipeline(&p.wind_grid);
                pass.dispatch_workgroups(
                    (self.offsets.grid.0 as u32).div_ceil(GROUP),
                    self.offsets.grid.1 as u32,
                    1,
                );
            }
            pass.set_pipeline(&p.integrate);
            pass.dispatch_workgroups(gx, n, species);
            if pinned {
                pass.set_pipeline(&p.apply_pins);
                pass.dispatch_workgroups((self.bufs.pin_capacity as u32).div_ceil(GROUP), 1, 1);
            }
            if limiting {
                if self.host.model_kind() == Model::Pair {
                    // Weft links move only weft particles and warp links only
                    // warp ones: all weft iterations, then all warp ones, as
                    // on the CPU.
                    pass.set_pipeline(&weft[0]);
                    pass.dispatch_workgroups(n, 1, 1);
                    pass.set_pipeline(&p.warp[0]);
                    pass.dispatch_workgroups(gx, 1, 1);
                } else {
                    for iteration in 0..params.strain_iterations {
                        let variant = 1 + (iteration % 2) as usize;
                        pass.set_pipeline(&weft[variant]);
                        pass.dispatch_workgroups(n, 1, 1);
                        pass.set_pipeline(&p.warp[variant]);
                        pass.dispatch_workgroups(gx, 1, 1);
                    }
                }
                if tethers {
                    pass.set_pipeline(&p.tethers);
                    pass.dispatch_workgroups(gx, n, species);
                }
            }
            if !inputs.colliders.is_empty() {
                pass.set_pipeline(&p.collide);
                pass.dispatch_workgroups(gx, n, 1);
            }
            if k + 1 == inputs.substeps {
                pass.set_pipeline(&p.measure);
                pass.dispatch_workgroups(m.div_ceil(MEASURE_GROUP), n, 1);
            }
        }
    }

    /// Encodes and submits the tick: the rollback copy, the substeps' pass,
    /// the report's copies into the readback buffer, and the final
    /// positions into a staging buffer when someone streams them.
    pub(super) fn submit_tick(&mut self, inputs: &TickInputs, has_pins: bool) -> Submitted {
        let gpu = Arc::clone(&self.gpu);
        let (device, queue) = (&gpu.device, &gpu.queue);
        let dims = self.host.lattice().dims;
        let bytes = (dims.len() * 4) as u64;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("tick"),
        });
        encoder.copy_buffer_to_buffer(self.role(1), 0, &self.bufs.last_good, 0, bytes);
        {
            let timestamp_writes =
                self.bufs
                    .timestamps
                    .as_ref()
                    .map(|(set, _)| wgpu::ComputePassTimestampWrites {
                        query_set: set,
                        beginning_of_pass_write_index: Some(0),
                        end_of_pass_write_index: Some(1),
                    });
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("substeps"),
                timestamp_writes,
            });
            self.encode_substeps(&mut pass, inputs, has_pins);
        }
        let o = self.offsets;
        let inline = INLINE_BROKEN.min(o.broken_cap);
        let header_bytes = ((REPORT_HEADER + inline) * 4) as u64;
        encoder.copy_buffer_to_buffer(&self.bufs.report, 0, &self.bufs.readback, 0, header_bytes);
        encoder.copy_buffer_to_buffer(
            &self.bufs.work,
            (o.partials * 4) as u64,
            &self.bufs.readback,
            header_bytes,
            (o.partial_count * 4) as u64,
        );
        let ts_at = header_bytes + (o.partial_count * 4) as u64;
        if let Some((set, resolve)) = &self.bufs.timestamps {
            encoder.resolve_query_set(set, 0..2, resolve, 0);
            encoder.copy_buffer_to_buffer(resolve, 0, &self.bufs.readback, ts_at, 16);
        }
        let final_rot = (self.rot + inputs.substeps as usize) % 3;
        let staging = self.next_staging;
        let streaming = self.streaming.swap(false, Ordering::Relaxed);
        if streaming {
            // After the last substep the final state is in the buffer that was
            // that substep's `next`: role 1 of the rotation after it.
            encoder.copy_buffer_to_buffer(
                &self.bufs.positions[(final_rot + 1) % 3],
                0,
                &self.bufs.staging[staging],
                0,
                bytes,
            );
        }
        queue.submit([encoder.finish()]);
        self.rot = final_rot;
        self.host_fresh = false;
        self.staged = None;
        Submitted {
            inline,
            header_bytes,
            ts_at,
            streaming: streaming.then_some(staging),
        }
    }
}

/// Where a submitted tick put its report in the readback buffer.
pub(super) struct Submitted {
    /// Broken links carried with the report (more take a second read).
    pub(super) inline: usize,
    /// Bytes of the report's header and inline broken links.
    pub(super) header_bytes: u64,
    /// Where the timestamps are, after the kinetic energy's partial sums.
    pub(super) ts_at: u64,
    /// The staging buffer the final positions went to, if streamed.
    pub(super) streaming: Option<usize>,
}
