//! Clock offsets across hosts: a four-timestamp exchange, as NTP does it.
//!
//! The recorder sends a query at `t0` (its clock); the host stamps its receipt `t1` and its
//! reply `t2` (the host's clock); the recorder receives the reply at `t3`. With symmetric
//! paths the host's offset is `((t1 - t0) + (t2 - t3)) / 2` and the round trip
//! `(t3 - t0) - (t2 - t1)`. Of several exchanges the one with the shortest round trip is the
//! least disturbed by queueing, so [`best`] keeps it.

use serde::{Deserialize, Serialize};

/// One exchange's four timestamps, ns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Exchange {
    /// Query sent (measuring clock).
    pub t0: u64,
    /// Query received (host clock).
    pub t1: u64,
    /// Reply sent (host clock).
    pub t2: u64,
    /// Reply received (measuring clock).
    pub t3: u64,
}

/// What a host's clock queryable answers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClockReply {
    /// When the query arrived, host clock, ns.
    pub received_ns: u64,
    /// When the reply left, host clock, ns.
    pub replied_ns: u64,
}

impl Exchange {
    /// The host's clock minus the measuring clock, ns.
    pub fn offset_ns(&self) -> i64 {
        let a = self.t1 as i128 - self.t0 as i128;
        let b = self.t2 as i128 - self.t3 as i128;
        i128::midpoint(a, b) as i64
    }

    /// The round trip less the host's processing time, ns.
    pub fn rtt_ns(&self) -> u64 {
        let total = self.t3.saturating_sub(self.t0);
        total.saturating_sub(self.t2.saturating_sub(self.t1))
    }
}

/// The exchange with the shortest round trip.
pub fn best(exchanges: &[Exchange]) -> Option<Exchange> {
    exchanges.iter().copied().min_by_key(Exchange::rtt_ns)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_host_two_seconds_ahead_is_measured() {
        // 1 ms each way, 0.2 ms on the host, host ahead by 2 s.
        let skew = 2_000_000_000;
        let e = Exchange {
            t0: 10_000_000,
            t1: 11_000_000 + skew,
            t2: 11_200_000 + skew,
            t3: 12_200_000,
        };
        assert_eq!(e.offset_ns(), 2_000_000_000);
        assert_eq!(e.rtt_ns(), 2_000_000);
    }

    #[test]
    fn a_host_behind_gives_a_negative_offset() {
        let e = Exchange {
            t0: 5_000_000_000,
            t1: 4_000_500_000,
            t2: 4_000_500_000,
            t3: 5_001_000_000,
        };
        assert_eq!(e.offset_ns(), -1_000_000_000);
        assert_eq!(e.rtt_ns(), 1_000_000);
    }

    #[test]
    fn the_least_queued_exchange_wins() {
        let quick = Exchange {
            t0: 0,
            t1: 100,
            t2: 100,
            t3: 200,
        };
        let queued = Exchange {
            t0: 0,
            t1: 5000,
            t2: 5000,
            t3: 5100,
        };
        assert_eq!(best(&[queued, quick]), Some(quick));
        assert_eq!(best(&[]), None);
    }
}
