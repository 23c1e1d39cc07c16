//! A client's own stream: its camera, what it subscribes to.

use std::collections::BTreeSet;

use glam::Vec3;

use super::Applied;
use crate::api::{ApiError, GeometrySub};
use crate::session::clients::Subscription;
use crate::session::{ClientId, Session};

impl Session {
    pub(super) fn set_camera(
        &mut self,
        client: ClientId,
        eye: Vec3,
        target: Vec3,
        fov_y_rad: f32,
    ) -> Applied {
        if let Some(c) = self.clients.get_mut(&client) {
            c.camera = Some((eye, target, fov_y_rad));
        }
        Ok(None)
    }

    pub(super) fn subscribe(
        &mut self,
        client: ClientId,
        fabrics: Vec<u32>,
        rate_hz: f32,
        geometry: Option<GeometrySub>,
        fit_map: bool,
    ) -> Applied {
        if let Some(bad) = fabrics.iter().find(|id| !self.fabrics.contains_key(id)) {
            return Err(ApiError::not_found(
                "subscribe.fabric_ids",
                format!("no fabric {bad}"),
            ));
        }
        let every = if rate_hz <= 0.0 {
            1
        } else {
            ((self.params.rate_hz / rate_hz).round() as u32).max(1)
        };
        if let Some(c) = self.clients.get_mut(&client) {
            let only = (!fabrics.is_empty()).then(|| fabrics.into_iter().collect());
            self.next_epoch += 1;
            c.sub = Some(Subscription {
                only,
                except: BTreeSet::new(),
                every,
                countdown: 0,
                epoch: self.next_epoch,
                geometry,
                fit_map,
            });
        }
        Ok(None)
    }

    pub(super) fn unsubscribe(&mut self, client: ClientId, fabrics: Vec<u32>) -> Applied {
        // Only fabrics of the session: what a subscription keeps is bounded
        // by the fabric count, whatever a client sends.
        if let Some(bad) = fabrics.iter().find(|id| !self.fabrics.contains_key(id)) {
            return Err(ApiError::not_found(
                "unsubscribe.fabric_ids",
                format!("no fabric {bad}"),
            ));
        }
        if let Some(c) = self.clients.get_mut(&client) {
            if fabrics.is_empty() {
                c.sub = None;
            } else if let Some(sub) = c.sub.as_mut() {
                match sub.only.as_mut() {
                    Some(only) => fabrics.iter().for_each(|f| {
                        only.remove(f);
                    }),
                    None => sub.except.extend(fabrics),
                }
            }
        }
        Ok(None)
    }
}
