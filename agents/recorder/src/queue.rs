//! A queue bounded by bytes, between zenoh's callback and the writer.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, PoisonError};
use std::time::Duration;

/// One received sample.
pub(crate) struct Item {
    pub(crate) key: String,
    pub(crate) payload: Vec<u8>,
    pub(crate) recv_ns: u64,
}

struct State {
    items: VecDeque<Item>,
    bytes: usize,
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
                items: VecDeque::new(),
                bytes: 0,
                closed: false,
                consumer_waiting: false,
                producers_waiting: 0,
            }),
            not_empty: Condvar::new(),
            not_full: Condvar::new(),
            budget,
        }
    }

    /// Adds a sample, waiting while the queue is over budget (one item always fits).
    pub(crate) fn push(&self, key: String, payload: Vec<u8>, recv_ns: u64) {
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        while state.bytes > 0 && state.bytes + payload.len() > self.budget && !state.closed {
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
        state.bytes += payload.len();
        state.items.push_back(Item {
            key,
            payload,
            recv_ns,
        });
        if state.consumer_waiting {
            self.not_empty.notify_one();
        }
    }

    /// Moves everything queued into `out`, waiting up to `timeout` for the first item.
    /// Returns whether anything was moved.
    pub(crate) fn pop_batch(&self, out: &mut Vec<Item>, timeout: Duration) -> bool {
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if state.items.is_empty() && !timeout.is_zero() && !state.closed {
            state.consumer_waiting = true;
            state = self
                .not_empty
                .wait_timeout(state, timeout)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
            state.consumer_waiting = false;
        }
        if state.items.is_empty() {
            return false;
        }
        out.extend(state.items.drain(..));
        state.bytes = 0;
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
                        q.push(format!("p{p}"), vec![0; 100], i);
                    }
                })
            })
            .collect();
        let mut got: Vec<Item> = Vec::new();
        let mut batch = Vec::new();
        while got.len() < 10_000 {
            queue.pop_batch(&mut batch, Duration::from_millis(200));
            got.append(&mut batch);
        }
        for p in producers {
            p.join().unwrap();
        }
        assert!(!queue.pop_batch(&mut batch, Duration::from_millis(10)));
        for p in ["p0", "p1"] {
            let seqs: Vec<u64> = got
                .iter()
                .filter(|i| i.key == p)
                .map(|i| i.recv_ns)
                .collect();
            assert_eq!(seqs, (0..5_000).collect::<Vec<_>>());
        }
        // Closed: pushes are refused, a waiting writer returns.
        queue.close();
        queue.push("late".into(), vec![1], 0);
        assert!(!queue.pop_batch(&mut batch, Duration::from_millis(10)));
    }
}
