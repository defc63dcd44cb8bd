//! A queue bounded by bytes, between zenoh's callback and the writer.

use std::sync::{Condvar, Mutex, PoisonError};
use std::time::Duration;

/// Received samples, packed: every key and payload in one byte buffer (no allocation per
/// sample, and none freed on another thread than the one that made it).
#[derive(Default)]
pub(crate) struct Batch {
    bytes: Vec<u8>,
    slots: Vec<Slot>,
}

#[derive(Clone, Copy)]
struct Slot {
    start: usize,
    key_len: usize,
    payload_len: usize,
    recv_ns: u64,
}

/// One received sample, borrowed from its batch.
pub(crate) struct Item<'a> {
    pub(crate) key: &'a str,
    pub(crate) payload: &'a [u8],
    pub(crate) recv_ns: u64,
}

impl Batch {
    fn push(&mut self, key: &str, payload: &[u8], recv_ns: u64) {
        self.slots.push(Slot {
            start: self.bytes.len(),
            key_len: key.len(),
            payload_len: payload.len(),
            recv_ns,
        });
        self.bytes.extend_from_slice(key.as_bytes());
        self.bytes.extend_from_slice(payload);
    }

    fn clear(&mut self) {
        self.bytes.clear();
        self.slots.clear();
    }

    fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// The samples in arrival order.
    pub(crate) fn items(&self) -> impl Iterator<Item = Item<'_>> {
        self.slots.iter().map(|s| {
            let key_end = s.start + s.key_len;
            Item {
                // Keys went in as `&str`: always valid UTF-8.
                key: std::str::from_utf8(&self.bytes[s.start..key_end]).unwrap_or(""),
                payload: &self.bytes[key_end..key_end + s.payload_len],
                recv_ns: s.recv_ns,
            }
        })
    }
}

struct State {
    batch: Batch,
    closed: bool,
    /// The writer is asleep waiting for an item: only then does a push wake it (a wake is a
    /// system call, too dear for every one of 200 000 small events a second).
    consumer_waiting: bool,
    /// Producers asleep waiting for room.
    producers_waiting: usize,
}

pub(crate) struct ByteQueue {
    state: Mutex<State>,
    not_empty: Condvar,
    not_full: Condvar,
    budget: usize,
}

impl ByteQueue {
    pub(crate) fn new(budget: usize) -> Self {
        Self {
            state: Mutex::new(State {
                batch: Batch::default(),
                closed: false,
                consumer_waiting: false,
                producers_waiting: 0,
            }),
            not_empty: Condvar::new(),
            not_full: Condvar::new(),
            budget,
        }
    }

    /// Adds a sample (copied into the queue's buffer), waiting while the queue is over budget
    /// (one sample always fits).
    pub(crate) fn push(&self, key: &str, payload: &[u8], recv_ns: u64) {
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        while !state.batch.is_empty()
            && state.batch.bytes.len() + payload.len() > self.budget
            && !state.closed
        {
            state.producers_waiting += 1;
            state = self
                .not_full
                .wait(state)
                .unwrap_or_else(PoisonError::into_inner);
            state.producers_waiting -= 1;
        }
        if state.closed {
            return;
        }
        state.batch.push(key, payload, recv_ns);
        if state.consumer_waiting {
            self.not_empty.notify_one();
        }
    }

    /// Swaps everything queued into `out` (its old contents are dropped, its buffers reused),
    /// waiting up to `timeout` for the first sample. Returns whether anything was moved.
    pub(crate) fn pop_batch(&self, out: &mut Batch, timeout: Duration) -> bool {
        out.clear();
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if state.batch.is_empty() && !timeout.is_zero() && !state.closed {
            state.consumer_waiting = true;
            state = self
                .not_empty
                .wait_timeout(state, timeout)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
            state.consumer_waiting = false;
        }
        if state.batch.is_empty() {
            return false;
        }
        std::mem::swap(&mut state.batch, out);
        if state.producers_waiting > 0 {
            self.not_full.notify_all();
        }
        true
    }

    /// Refuses further items and wakes any waiting producer.
    pub(crate) fn close(&self) {
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        state.closed = true;
        self.not_full.notify_all();
        self.not_empty.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    /// Two producers push more than the budget holds while the writer drains: every item
    /// arrives, each producer's in order, and the producers waited for room rather than
    /// dropping anything.
    #[test]
    fn bounded_queue_loses_nothing_and_keeps_order() {
        let queue = Arc::new(ByteQueue::new(10_000));
        let producers: Vec<_> = (0..2)
            .map(|p| {
                let q = queue.clone();
                std::thread::spawn(move || {
                    for i in 0..5_000_u64 {
                        q.push(&format!("p{p}"), &[0; 100], i);
                    }
                })
            })
            .collect();
        let mut got: Vec<(String, u64)> = Vec::new();
        let mut batch = Batch::default();
        while got.len() < 10_000 {
            queue.pop_batch(&mut batch, Duration::from_millis(200));
            for i in batch.items() {
                assert_eq!(i.payload, &[0; 100][..]);
                got.push((i.key.to_string(), i.recv_ns));
            }
        }
        for p in producers {
            p.join().unwrap();
        }
        assert!(!queue.pop_batch(&mut batch, Duration::from_millis(10)));
        for p in ["p0", "p1"] {
            let seqs: Vec<u64> = got.iter().filter(|i| i.0 == p).map(|i| i.1).collect();
            assert_eq!(seqs, (0..5_000).collect::<Vec<_>>());
        }
        // Closed: pushes are refused, a waiting writer returns.
        queue.close();
        queue.push("late", &[1], 0);
        assert!(!queue.pop_batch(&mut batch, Duration::from_millis(10)));
    }
}
