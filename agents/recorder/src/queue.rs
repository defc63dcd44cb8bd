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
            state = self
                .not_full
                .wait(state)
                .unwrap_or_else(PoisonError::into_inner);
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
        self.not_empty.notify_one();
    }

    /// Moves everything queued into `out`, waiting up to `timeout` for the first item.
    /// Returns whether anything was moved.
    pub(crate) fn pop_batch(&self, out: &mut Vec<Item>, timeout: Duration) -> bool {
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if state.items.is_empty() && !timeout.is_zero() && !state.closed {
            state = self
                .not_empty
                .wait_timeout(state, timeout)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
        if state.items.is_empty() {
            return false;
        }
        out.extend(state.items.drain(..));
        state.bytes = 0;
        self.not_full.notify_all();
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
