//! The pool of worker threads that runs trials (of one run, or of every variant of a sweep).

use std::path::PathBuf;
use std::time::Instant;

use crate::config::Experiment;
use crate::error::RuntimeError;
use crate::experiment::{ProgressFn, TrialSummary};
use crate::resolve::Resolved;
use crate::trial::run_trial;

/// One trial of one experiment, to run.
pub struct Unit<'a> {
    /// The experiment.
    pub exp: &'a Experiment,
    /// Its resolved plugins.
    pub resolved: &'a Resolved,
    /// Trial number.
    pub trial: u32,
    /// The trial's directory.
    pub dir: PathBuf,
}

/// The outcome of one unit: its index in the input, its result, and its wall time (s).
pub type UnitResult = (u32, Result<TrialSummary, RuntimeError>, f64);

/// Runs units on a pool of worker threads (`jobs` of them, or one per core, never more than
/// there are units); returns the results sorted by unit index and the number of workers.
pub fn run_units(
    units: &[Unit<'_>],
    jobs: Option<std::num::NonZeroUsize>,
    progress: Option<ProgressFn>,
) -> (Vec<UnitResult>, usize) {
    let n = units.len() as u32;
    let workers = jobs
        .or_else(|| std::thread::available_parallelism().ok())
        .map_or(1, |p| p.get())
        .min(units.len())
        .max(1);
    let next = std::sync::atomic::AtomicU32::new(0);
    let mut results: Vec<UnitResult> = Vec::new();
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                let next = &next;
                let progress = progress.clone();
                std::thread::Builder::new()
                    .name(format!("trial-worker-{w}"))
                    .spawn_scoped(s, move || {
                        let mut out = Vec::new();
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                            let Some(u) = units.get(i as usize) else {
                                break;
                            };
                            let t0 = Instant::now();
                            let r = run_trial(u.exp, u.resolved, u.trial, &u.dir, progress.clone());
                            out.push((i, r, t0.elapsed().as_secs_f64()));
                        }
                        out
                    })
            })
            .collect();
        for h in handles {
            let failed = |m: String| (n, Err(RuntimeError::Internal(m)), 0.0);
            match h {
                Ok(h) => match h.join() {
                    Ok(r) => results.extend(r),
                    Err(_) => results.push(failed("a trial thread panicked".into())),
                },
                Err(e) => results.push(failed(format!("cannot start a trial thread: {e}"))),
            }
        }
    });
    results.sort_by_key(|r| r.0);
    (results, workers)
}
