//! A queue bounded by bytes, between zenoh's callback and the writer.

use std::sync::{Condvar, Mutex, PoisonError};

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
    fn push<'p>(&mut self, key: &str, parts: impl Iterator<Item = &'p [u8]>, recv_ns: u64) {
        let start = self.bytes.len();
        self.bytes.extend_from_slice(key.as_bytes());
        for part in parts {
            self.bytes.extend_from_slice(part);
        }
        self.slots.push(Slot {
            start,
            key_len: key.len(),
            payload_len: self.bytes.len() - start - key.len(),
            recv_ns,
        });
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
    /// Producers asleep waiting for room.
    producers_waiting: usize,
}

/// The writer polls ([`ByteQueue::pop_batch`] never waits): a producer never makes a system
/// call to wake it, which at 300 000 small events a second would cost the receive thread more
/// than the copy.
pub(crate) struct ByteQueue {
    state: Mutex<State>,
    not_full: Condvar,
    budget: usize,
}

impl ByteQueue {
    pub(crate) fn new(budget: usize) -> Self {
        Self {
            state: Mutex::new(State {
                batch: Batch::default(),
                closed: false,
                producers_waiting: 0,
            }),
            not_full: Condvar::new(),
            budget,
        }
    }

    /// Adds a sample of `len` bytes given in `parts` (copied into the queue's buffer),
    /// waiting while the queue is over budget (one sample always fits).
    pub(crate) fn push<'p>(
        &self,
        key: &str,
        len: usize,
        parts: impl Iterator<Item = &'p [u8]>,
        recv_ns: u64,
    ) {
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        while !state.batch.is_empty()
            && state.batch.bytes.len() + len > self.budget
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
        state.batch.push(key, parts, recv_ns);
    }

    /// Swaps everything queued into `out` (its old contents are dropped, its buffers reused).
    /// Returns how many payload and key bytes were moved.
    pub(crate) fn pop_batch(&self, out: &mut Batch) -> usize {
        out.clear();
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if state.batch.is_empty() {
            return 0;
        }
        std::mem::swap(&mut state.batch, out);
        if state.producers_waiting > 0 {
            self.not_full.notify_all();
        }
        out.bytes.len()
    }

    /// Refuses further items and wakes any waiting producer.
    pub(crate) fn close(&self) {
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        state.closed = true;
        self.not_full.notify_all();
    }
}

/// Closes the queue when dropped.
pub(crate) struct CloseOnDrop(pub(crate) std::sync::Arc<ByteQueue>);

impl Drop for CloseOnDrop {
    fn drop(&mut self) {
        self.0.close();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::time::Duration;

    /// Issue 20: when the writer's loop ends early (a write error), a producer waiting for
    /// room in a full queue wakes up and returns.
    #[test]
    fn a_producer_waiting_on_a_full_queue_returns_when_the_writer_goes() {
        let queue = Arc::new(ByteQueue::new(100));
        let guard = CloseOnDrop(queue.clone());
        queue.push("k", 80, std::iter::once(&[0_u8; 80][..]), 0);
        let q = queue.clone();
        let (tx, rx) = std::sync::mpsc::channel();
        let producer = std::thread::spawn(move || {
            q.push("k", 80, std::iter::once(&[1_u8; 80][..]), 1);
            let _ = tx.send(());
        });
        assert!(
            rx.recv_timeout(Duration::from_millis(200)).is_err(),
            "the queue was full: the producer should be waiting"
        );
        drop(guard);
        assert!(rx.recv_timeout(Duration::from_secs(5)).is_ok());
        producer.join().unwrap();
    }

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
                        // In two parts, as a fragmented sample comes.
                        let parts = [&[0_u8; 60][..], &[0_u8; 40][..]];
                        q.push(&format!("p{p}"), 100, parts.into_iter(), i);
                    }
                })
            })
            .collect();
        let mut got: Vec<(String, u64)> = Vec::new();
        let mut batch = Batch::default();
        while got.len() < 10_000 {
            if queue.pop_batch(&mut batch) == 0 {
                std::thread::sleep(Duration::from_millis(1));
            }
            for i in batch.items() {
                assert_eq!(i.payload, &[0; 100][..]);
                got.push((i.key.to_string(), i.recv_ns));
            }
        }
        for p in producers {
            p.join().unwrap();
        }
        assert_eq!(queue.pop_batch(&mut batch), 0);
        for p in ["p0", "p1"] {
            let seqs: Vec<u64> = got.iter().filter(|i| i.0 == p).map(|i| i.1).collect();
            assert_eq!(seqs, (0..5_000).collect::<Vec<_>>());
        }
        // Closed: pushes are refused, a waiting writer returns.
        queue.close();
        queue.push("late", 1, std::iter::once(&[1_u8][..]), 0);
        assert_eq!(queue.pop_batch(&mut batch), 0);
    }
}
