//! Background loading that runs ahead of training: a [`Prefetcher`] makes
//! items `0..n` on worker threads and yields them **in index order**.
//!
//! Determinism: item `i` is made with its own generator
//! [`item_rng`]`(seed, i)` = ChaCha8 seeded with `seed` on stream `i`, so the
//! result does not depend on which worker made it or when. Workers claim
//! indices from a shared counter but never run more than `capacity` items
//! ahead of the consumer, and finished items wait in a reorder buffer of at
//! most `capacity` entries, so memory stays bounded.
//!
//! ```
//! use bipose_data::prefetch::Prefetcher;
//! use rand::Rng;
//! let p = Prefetcher::new(5, 42, 2, 2, |i, rng| Ok::<_, bipose_data::DataError>((i, rng.random::<u32>())));
//! let got: Vec<_> = p.map(|r| r.unwrap().0).collect();
//! assert_eq!(got, vec![0, 1, 2, 3, 4]);
//! ```

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;
use std::thread::JoinHandle;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::DataError;

/// The generator of item `index` for run `seed` (ChaCha8, stream = index).
pub fn item_rng(seed: u64, index: usize) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(index as u64);
    r
}

/// Yields `make(i, rng_i)` for `i = 0..n`, in order, computed ahead on threads.
pub struct Prefetcher<T: Send + 'static> {
    rx: Option<Receiver<(usize, Result<T, DataError>)>>,
    next: usize,
    n: usize,
    buffer: BTreeMap<usize, Result<T, DataError>>,
    consumed: Arc<AtomicUsize>,
    stop: Arc<AtomicBool>,
    workers: Vec<JoinHandle<()>>,
}

impl<T: Send + 'static> Prefetcher<T> {
    /// Starts `workers` threads (at least 1) making `n` items, at most
    /// `capacity` (at least 1) ahead of the consumer.
    pub fn new<F>(n: usize, seed: u64, capacity: usize, workers: usize, make: F) -> Self
    where
        F: Fn(usize, &mut ChaCha8Rng) -> Result<T, DataError> + Send + Sync + 'static,
    {
        let capacity = capacity.max(1);
        let (tx, rx) = sync_channel(capacity);
        let make = Arc::new(make);
        let counter = Arc::new(AtomicUsize::new(0));
        let consumed = Arc::new(AtomicUsize::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let handles = (0..workers.max(1))
            .map(|_| {
                let (tx, make, counter, consumed, stop) = (
                    tx.clone(),
                    make.clone(),
                    counter.clone(),
                    consumed.clone(),
                    stop.clone(),
                );
                std::thread::spawn(move || loop {
                    let i = counter.fetch_add(1, Ordering::SeqCst);
                    if i >= n {
                        return;
                    }
                    // Stay within `capacity` of the consumer.
                    while i >= consumed.load(Ordering::SeqCst) + capacity {
                        if stop.load(Ordering::SeqCst) {
                            return;
                        }
                        std::thread::sleep(std::time::Duration::from_micros(200));
                    }
                    if stop.load(Ordering::SeqCst) {
                        return;
                    }
                    let mut rng = item_rng(seed, i);
                    let out = make(i, &mut rng);
                    if tx.send((i, out)).is_err() {
                        return;
                    }
                })
            })
            .collect();
        Self {
            rx: Some(rx),
            next: 0,
            n,
            buffer: BTreeMap::new(),
            consumed,
            stop,
            workers: handles,
        }
    }

    /// Number of items still to be yielded.
    pub fn remaining(&self) -> usize {
        self.n - self.next
    }
}

impl<T: Send + 'static> Iterator for Prefetcher<T> {
    type Item = Result<T, DataError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.n {
            return None;
        }
        loop {
            if let Some(item) = self.buffer.remove(&self.next) {
                self.next += 1;
                self.consumed.store(self.next, Ordering::SeqCst);
                return Some(item);
            }
            let rx = self.rx.as_ref()?;
            match rx.recv() {
                Ok((i, item)) => {
                    self.buffer.insert(i, item);
                }
                Err(_) => {
                    // Every worker ended without producing `next`: a worker panicked.
                    let i = self.next;
                    self.next = self.n;
                    return Some(Err(DataError::invalid(
                        "prefetcher",
                        format!("worker stopped before item {i}"),
                    )));
                }
            }
        }
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        (self.remaining(), Some(self.remaining()))
    }
}

impl<T: Send + 'static> Drop for Prefetcher<T> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        // Dropping the receiver unblocks workers waiting in `send`.
        self.rx = None;
        for h in self.workers.drain(..) {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn order_and_values_do_not_depend_on_workers() {
        let run = |workers: usize, cap: usize| -> Vec<(usize, u64)> {
            Prefetcher::new(50, 7, cap, workers, |i, rng| {
                // Uneven work so that workers finish out of order.
                std::thread::sleep(std::time::Duration::from_micros(
                    ((i * 37) % 5) as u64 * 100,
                ));
                Ok((i, rng.random::<u64>()))
            })
            .map(|r| r.expect("ok"))
            .collect()
        };
        let a = run(1, 1);
        let b = run(3, 4);
        assert_eq!(a, b);
        assert_eq!(
            a.iter().map(|x| x.0).collect::<Vec<_>>(),
            (0..50).collect::<Vec<_>>()
        );
        let c: Vec<(usize, u64)> =
            Prefetcher::new(50, 8, 2, 2, |i, rng| Ok((i, rng.random::<u64>())))
                .map(|r| r.expect("ok"))
                .collect();
        assert_ne!(a, c, "another seed gives other values");
    }

    #[test]
    fn errors_are_yielded_in_place_and_early_drop_joins() {
        let p = Prefetcher::new(6, 1, 2, 2, |i, _| {
            if i == 3 {
                Err(DataError::invalid("item", "three"))
            } else {
                Ok(i)
            }
        });
        let got: Vec<_> = p.collect();
        assert!(got[3].is_err() && got[2].as_ref().is_ok_and(|&v| v == 2) && got.len() == 6);
        let mut p = Prefetcher::new(1000, 1, 2, 2, |i, _| Ok(i));
        assert_eq!(p.next().and_then(|r| r.ok()), Some(0));
        drop(p); // must not hang
    }
}
