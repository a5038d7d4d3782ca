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
/// there are units; one when any unit runs on a wall clock, see [`serial`]); returns the
/// results sorted by unit index and the number of workers.
pub fn run_units(
    units: &[Unit<'_>],
    jobs: Option<std::num::NonZeroUsize>,
    progress: Option<ProgressFn>,
) -> (Vec<UnitResult>, usize) {
    let n = units.len() as u32;
    let workers = match serial(units) {
        Some(why) => {
            if jobs.is_some_and(|j| j.get() > 1) {
                tracing::warn!("--jobs ignored: {why}: trials run one after another");
            }
            1
        }
        None => jobs
            .or_else(|| std::thread::available_parallelism().ok())
            .map_or(1, |p| p.get())
            .min(units.len())
            .max(1),
    };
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

/// Why the units must run one after another, if they must: any of them paced by a wall clock
/// (`realtime` or `device`). Hardware can run on no other clock (`check` refuses the virtual
/// one for it), and one arm, sensor and phantom are shared by every trial; a simulated robot on
/// a wall clock is serialised too, so that its trials keep real time.
pub fn serial(units: &[Unit<'_>]) -> Option<String> {
    units
        .iter()
        .find(|u| u.exp.experiment.clock != crate::config::ClockMode::Virtual)
        .map(|u| {
            let clock = match u.exp.experiment.clock {
                crate::config::ClockMode::Device => "device",
                _ => "realtime",
            };
            format!(
                "`{}` runs on the {clock} clock (hardware, or paced in real time)",
                u.exp.experiment.name
            )
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn experiment(dir: &std::path::Path, clock: &str) -> Experiment {
        let text = format!(
            "[experiment]\nname = \"e\"\npalpations = 1\nclock = \"{clock}\"\n\
             [scene]\nplugin = \"s\"\n[force_sensor]\nplugin = \"f\"\n[robot]\nplugin = \"r\"\n\
             [registration]\nplugin = \"g\"\n[sampler]\nplugin = \"a\"\n[strategy]\nplugin = \"t\"\n\
             [reconstructor]\nplugin = \"c\"\n"
        );
        let path = dir.join(format!("{clock}.toml"));
        std::fs::write(&path, text).unwrap();
        Experiment::load(&path, &[]).unwrap()
    }

    #[test]
    fn trials_on_a_wall_clock_run_one_after_another() {
        let dir = tempfile::tempdir().unwrap();
        let resolved = Resolved {
            plugins: Default::default(),
            skipped: Vec::new(),
        };
        fn units<'a>(exp: &'a Experiment, resolved: &'a Resolved, dir: &Path) -> Vec<Unit<'a>> {
            (0..3)
                .map(|trial| Unit {
                    exp,
                    resolved,
                    trial,
                    dir: dir.join(trial.to_string()),
                })
                .collect()
        }
        let virt = experiment(dir.path(), "virtual");
        assert_eq!(serial(&units(&virt, &resolved, dir.path())), None);
        for clock in ["realtime", "device"] {
            let exp = experiment(dir.path(), clock);
            let why = serial(&units(&exp, &resolved, dir.path())).expect(clock);
            assert!(why.contains("clock"), "{why}");
            // A sweep with one wall-clock variant among virtual ones is serial too.
            let mut mixed = units(&virt, &resolved, dir.path());
            mixed.extend(units(&exp, &resolved, dir.path()));
            assert!(serial(&mixed).is_some());
        }
    }
}
