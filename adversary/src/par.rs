//! The one way work is spread over threads: contiguous chunks of an item list, one per
//! worker state, results back in the items' order.
//!
//! Determinism is the point. Which thread computes an item never changes its result as
//! long as `f` depends only on the item (its index and value), never on what the worker
//! state did before (a plant is reset, a candidate's RNG is keyed by its index), so a
//! seeded result is the same for any number of workers. Scoped threads cost tens of µs per
//! call, against the milliseconds of rollouts each item is here, and unlike a
//! work-stealing pool they never fall back to running chunks serially.

/// `f(worker, index, item)` for every item, on `workers.len()` threads (the calling thread
/// runs the first chunk), in the items' order. With one worker, or one item, no thread is
/// started.
pub fn map_chunks<S, T, R, F>(workers: &mut [S], items: &[T], f: F) -> Vec<R>
where
    S: Send,
    T: Sync,
    R: Send,
    F: Fn(&mut S, usize, &T) -> R + Sync,
{
    assert!(!workers.is_empty(), "map_chunks needs at least one worker");
    if items.is_empty() {
        return Vec::new();
    }
    if workers.len() == 1 || items.len() == 1 {
        let w = &mut workers[0];
        return items.iter().enumerate().map(|(i, item)| f(w, i, item)).collect();
    }
    let chunk = items.len().div_ceil(workers.len());
    let f = &f;
    let run = move |c: usize, worker: &mut S, part: &[T]| -> Vec<R> {
        part.iter().enumerate().map(|(k, item)| f(worker, c * chunk + k, item)).collect()
    };
    std::thread::scope(|scope| {
        let mut jobs = workers.iter_mut().zip(items.chunks(chunk)).enumerate();
        let own = jobs.next();
        let handles: Vec<_> = jobs.map(|(c, (worker, part))| scope.spawn(move || run(c, worker, part))).collect();
        let mut out = match own {
            Some((c, (worker, part))) => run(c, worker, part),
            None => Vec::new(),
        };
        for h in handles {
            // A panic in a worker is a bug in `f`: it resurfaces here, on the caller's thread.
            out.extend(h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
        }
        out
    })
}

#[cfg(test)]
mod tests {
    use super::map_chunks;

    #[test]
    fn results_keep_the_items_order_for_any_number_of_workers() {
        let items: Vec<u64> = (0..37).collect();
        let want: Vec<u64> = items.iter().enumerate().map(|(i, x)| x * x + i as u64).collect();
        for n in 1..=8 {
            let mut workers = vec![0usize; n];
            let got = map_chunks(&mut workers, &items, |w, i, x| {
                *w += 1;
                x * x + i as u64
            });
            assert_eq!(got, want, "{n} workers");
            assert_eq!(workers.iter().sum::<usize>(), items.len(), "{n} workers: every item once");
        }
        let mut one = [0usize; 3];
        assert!(map_chunks(&mut one, &[] as &[u64], |_, _, x| *x).is_empty());
    }
}
