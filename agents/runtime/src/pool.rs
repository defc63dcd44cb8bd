//! One ordered worker pool for the batch commands (study generation, replay): items run on a
//! rayon pool of a given size and their results come back in the items' order, whatever order
//! they finished in, so what is written never depends on the number of workers or their timing.

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

/// Runs `work` on every item on `threads` workers and returns the results in the items'
/// order. `done` sees each result on the calling thread as it finishes (in finishing order:
/// progress lines). Once a result is `failed`, no item that has not started starts; those
/// items' results are `None`. `Err` when the pool's threads cannot be started.
pub fn ordered<T, R>(
    items: &[T],
    threads: usize,
    work: impl Fn(&T) -> R + Sync,
    failed: impl Fn(&R) -> bool + Sync,
    mut done: impl FnMut(usize, &R),
) -> Result<Vec<Option<R>>, String>
where
    T: Sync,
    R: Send,
{
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.clamp(1, items.len().max(1)))
        .build()
        .map_err(|e| format!("cannot start {threads} worker threads: {e}"))?;
    let stop = AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel::<(usize, R)>();
    let mut out: Vec<Option<R>> = std::iter::repeat_with(|| None).take(items.len()).collect();
    std::thread::scope(|scope| {
        let (stop, work, failed) = (&stop, &work, &failed);
        scope.spawn(move || {
            pool.install(|| {
                (0..items.len()).into_par_iter().for_each_with(tx, |tx, i| {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let r = work(&items[i]);
                    if failed(&r) {
                        stop.store(true, Ordering::Relaxed);
                    }
                    // The receiver lives until every sender is gone.
                    let _ = tx.send((i, r));
                });
            });
        });
        for (i, r) in rx {
            done(i, &r);
            out[i] = Some(r);
        }
    });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_back_in_order_whatever_the_workers() {
        let items: Vec<u64> = (0..50).collect();
        for threads in [1, 2, 7] {
            let mut seen = 0;
            let out = ordered(&items, threads, |x| x * x, |_| false, |_, _| seen += 1).unwrap();
            assert_eq!(seen, 50);
            let squares: Vec<u64> = out.into_iter().map(Option::unwrap).collect();
            assert_eq!(squares, items.iter().map(|x| x * x).collect::<Vec<_>>());
        }
    }

    #[test]
    fn a_failure_stops_new_items_from_starting() {
        let items: Vec<u32> = (0..1000).collect();
        let started = std::sync::atomic::AtomicUsize::new(0);
        let out = ordered(
            &items,
            1,
            |x| {
                started.fetch_add(1, Ordering::Relaxed);
                if *x == 3 {
                    Err(*x)
                } else {
                    Ok(*x)
                }
            },
            Result::is_err,
            |_, _| {},
        )
        .unwrap();
        // One worker takes the items in order: nothing after the failure starts.
        assert_eq!(started.load(Ordering::Relaxed), 4);
        assert_eq!(out[3], Some(Err(3)));
        assert!(out[4..].iter().all(Option::is_none));
    }
}
