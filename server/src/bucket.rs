//! A token bucket: `rate` tokens a second, up to `burst` at once. The
//! command rate limits (`serve/rate.rs`, per connection and per address)
//! take one token a command; the session's cut budget spends a cut's cost
//! in links, into debt.

use std::time::Instant;

pub struct Bucket {
    tokens: f64,
    rate: f64,
    burst: f64,
    last: Instant,
}

impl Bucket {
    /// A full bucket.
    pub fn new(rate: f64, burst: f64) -> Bucket {
        Bucket {
            tokens: burst,
            rate,
            burst,
            last: Instant::now(),
        }
    }

    fn refill(&mut self) {
        let now = Instant::now();
        self.tokens = (self.tokens + (now - self.last).as_secs_f64() * self.rate).min(self.burst);
        self.last = now;
    }

    /// Takes one token, if there is one.
    pub fn take(&mut self) -> bool {
        self.refill();
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }

    /// Spends `cost` while anything is left, going into debt for a cost
    /// larger than what is left (so any cost can be paid, just not often);
    /// otherwise the seconds until something is left again.
    pub fn spend(&mut self, cost: f64) -> Result<(), f64> {
        self.refill();
        if self.tokens <= 0.0 {
            return Err(-self.tokens / self.rate);
        }
        self.tokens -= cost;
        Ok(())
    }

    /// Whether it has refilled to its burst (no different from a new one).
    pub fn is_full(&mut self) -> bool {
        self.refill();
        self.tokens >= self.burst
    }
}
