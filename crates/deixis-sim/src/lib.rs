//! # deixis-sim
//!
//! The simulator the selectors are measured on: a facade with a grid of
//! windows, a person of average proportions pointing with a straight arm, the
//! UAV's pinhole camera, and the errors of pose estimation, window detection
//! and monocular SLAM. It rebuilds the seed paper's experiments (Tables 2 and
//! 3) and writes observation logs with ground truth.
//!
//! ```
//! let p = deixis_sim::protocol::table2(1);
//! assert_eq!(p.trials.len(), 24 + 24 + 24 + 32);
//! ```
#![deny(missing_docs)]

pub mod body;
pub mod experiment;
pub mod facades;
pub mod geom;
pub mod human;
pub mod observe;
pub mod pixels;
pub mod protocol;
pub mod render;
pub mod scenario;
pub mod scene;

/// Refuses a path that exists and is not a regular file (a FIFO, a device,
/// a folder): what the fitting examples never replace. Checked before a
/// long run as well as at its end.
pub fn check_replaceable(path: &std::path::Path) -> Result<(), String> {
    match std::fs::metadata(path) {
        Ok(m) if !m.is_file() => Err(format!("{}: not a regular file; not replaced", path.display())),
        _ => Ok(()),
    }
}

/// Writes `text` to `path` whole or not at all: into `PATH.tmp` beside it,
/// then renamed over it; never over anything but a regular file.
pub fn write_replacing(path: &std::path::Path, text: &str) -> Result<(), String> {
    check_replaceable(path)?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    if let Err(e) = std::fs::write(&tmp, text) {
        let _ = std::fs::remove_file(&tmp);
        return Err(format!("{}: {e}", tmp.display()));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        format!("{}: {e}", path.display())
    })
}

/// Runs `f(0)`, …, `f(n - 1)` on up to `jobs` threads, each taking the next
/// index as it becomes free, and returns the results in index order, so the
/// output does not depend on `jobs`. `done(k)` runs on the calling thread
/// as the `k`-th result arrives. A worker's panic is an error, not a hang
/// and not a result left out.
pub fn par_map<R: Send>(
    n: usize,
    jobs: usize,
    f: impl Fn(usize) -> R + Sync,
    mut done: impl FnMut(usize),
) -> Result<Vec<R>, String> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let jobs = jobs.clamp(1, n.max(1));
    let next = AtomicUsize::new(0);
    let mut out: Vec<Option<R>> = (0..n).map(|_| None).collect();
    let panicked = std::thread::scope(|s| {
        let (tx, rx) = std::sync::mpsc::channel();
        let handles: Vec<_> = (0..jobs)
            .map(|_| {
                let (tx, next, f) = (tx.clone(), &next, &f);
                s.spawn(move || loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n || tx.send((i, f(i))).is_err() {
                        break;
                    }
                })
            })
            .collect();
        drop(tx);
        for (k, (i, r)) in rx.into_iter().enumerate() {
            out[i] = Some(r);
            done(k + 1);
        }
        handles.into_iter().map(|h| h.join().is_err()).fold(false, |a, b| a | b)
    });
    if panicked {
        return Err("a worker thread panicked".into());
    }
    out.into_iter()
        .collect::<Option<Vec<R>>>()
        .ok_or_else(|| "a worker thread ended without its result".into())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::par_map;

    #[test]
    fn par_map_keeps_the_order_for_any_number_of_jobs() {
        let want: Vec<u64> = (0..37u64).map(|i| i * i + 1).collect();
        for jobs in [0, 1, 2, 3, 8, 100] {
            let mut calls = Vec::new();
            // Uneven work, so that results arrive out of order.
            let got = par_map(
                37,
                jobs,
                |i| {
                    std::thread::sleep(std::time::Duration::from_micros(((i * 7919) % 13) as u64 * 50));
                    (i * i + 1) as u64
                },
                |k| calls.push(k),
            )
            .unwrap();
            assert_eq!(got, want, "jobs {jobs}");
            assert_eq!(calls, (1..=37).collect::<Vec<_>>(), "jobs {jobs}");
        }
        assert!(par_map(0, 2, |i| i, |_| {}).unwrap().is_empty());
    }

    #[test]
    fn par_map_turns_a_workers_panic_into_an_error() {
        let r = par_map(
            8,
            2,
            |i| {
                assert!(i != 5, "worker fails on 5");
                i
            },
            |_| {},
        );
        assert_eq!(r.unwrap_err(), "a worker thread panicked");
    }
}
