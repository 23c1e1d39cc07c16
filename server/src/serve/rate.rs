//! Command rate limits that outlive a connection: one token bucket per
//! session, role and client address (`ADDRESS_SHARE` times a client's
//! rate, for several people behind one address), so reconnecting does not
//! refill it, while people on other machines keep their own. Each
//! connection has its own bucket at the client's rate besides.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::{Arc, Mutex};

use twill_proto::v1 as pb;

use crate::bucket::Bucket;

pub(super) type Shared = Arc<Mutex<Bucket>>;

/// How many clients' worth of commands one address may send together: a
/// few editors on one machine or behind one NAT (the browser viewer sends
/// a camera update with every drag), while reconnecting gains nothing.
pub(super) const ADDRESS_SHARE: f64 = 4.0;

type Key = (String, i32, IpAddr);

/// The buckets of every (session, role, address) that connected.
#[derive(Default)]
pub(super) struct RateLimits {
    buckets: Mutex<HashMap<Key, Shared>>,
}

/// Buckets kept before the idle, full ones are dropped.
const PRUNE_AT: usize = 4096;

impl RateLimits {
    /// The bucket of a connection of `role` to `session` from `ip`, shared
    /// with that address's other connections, before and after.
    pub(super) fn bucket(
        &self,
        session: &str,
        role: pb::Role,
        ip: IpAddr,
        rate: f64,
        burst: f64,
    ) -> Shared {
        let mut buckets = self.buckets.lock().unwrap_or_else(|e| e.into_inner());
        if buckets.len() >= PRUNE_AT {
            // A bucket no connection holds and that has refilled is the
            // same as a new one.
            buckets.retain(|_, b| {
                Arc::strong_count(b) > 1 || !b.lock().unwrap_or_else(|e| e.into_inner()).is_full()
            });
        }
        buckets
            .entry((session.to_owned(), role as i32, ip))
            .or_insert_with(|| Arc::new(Mutex::new(Bucket::new(rate, burst))))
            .clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reconnect_gets_the_same_bucket_and_others_their_own() {
        let limits = RateLimits::default();
        let ip: IpAddr = [127, 0, 0, 1].into();
        let first = limits.bucket("s", pb::Role::Editor, ip, 1.0, 3.0);
        for _ in 0..3 {
            assert!(first.lock().unwrap().take());
        }
        drop(first);
        let again = limits.bucket("s", pb::Role::Editor, ip, 1.0, 3.0);
        assert!(
            !again.lock().unwrap().take(),
            "reconnecting refilled the bucket"
        );
        let other = limits.bucket("s", pb::Role::Editor, [10, 0, 0, 2].into(), 1.0, 3.0);
        assert!(other.lock().unwrap().take(), "another address has its own");
    }
}
