//! Garments' fit maps streamed (`FitFrame`): computed once per tick per
//! garment that a due subscriber asked for (`Subscribe.fit_map`), coded
//! like frame data, queued after its particle frame.

use twill_proto::codec;
use twill_proto::v1 as pb;

use super::queues::QueuedFrame;
use super::{ClientId, Session};
use crate::api::encode;

impl Session {
    /// Queues fabric `id`'s fit map for those of `clients` that asked for
    /// fit maps, where it is a garment.
    pub(super) fn publish_fit(&mut self, id: u32, clients: &[ClientId]) {
        let f = &self.fabrics[&id];
        if f.solver.spec().garment.is_none() {
            return;
        }
        let wanting: Vec<ClientId> = (clients.iter().copied())
            .filter(|c| self.clients[c].sub.as_ref().is_some_and(|s| s.fit_map))
            .collect();
        if wanting.is_empty() {
            return;
        }
        let Some(fit) = f.solver.fit_map(&self.scene) else {
            return;
        };
        let planes: [&[f32]; 5] = [
            &fit.strain_warp,
            &fit.strain_weft,
            &fit.strain_bias,
            &fit.pressure_pa,
            &fit.gap_m,
        ];
        let level = self.ctx.config.frame_compression_level;
        let (min, max, data) = codec::encode_planes(&planes, fit.m, level);
        let bytes = encode(pb::server_message::Body::FitFrame(pb::FitFrame {
            fabric_id: id,
            tick: self.tick,
            point_count: (fit.m * fit.n) as u32,
            row_length: fit.m as u32,
            predictor: codec::PREDICTOR,
            min,
            max,
            data,
        }));
        for c in wanting {
            let client = self.clients.get_mut(&c).expect("due clients exist");
            let lost = client.frames.push(QueuedFrame {
                fabric: id,
                key: None,
                topology: None,
                bytes: bytes.clone(),
            });
            if let Some(lost) = lost {
                self.ctx.metrics.frames_dropped.inc();
                // A keyframe pushed out: the next frame must be one.
                if let Some(k) = lost.key
                    && client.base.get(&lost.fabric) == Some(&k)
                {
                    client.base.remove(&lost.fabric);
                }
            }
        }
    }
}
