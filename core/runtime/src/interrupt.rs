//! Interrupts (SIGINT, SIGTERM, SIGHUP): the first ends the run after the current palpation, the
//! second aborts the current palpation at once (the robot retracts), a third exits the process.
//! SIGPIPE (the run's output closed) ends the run after the current palpation, however often.
//!
//! The level is process-wide: every trial running in the process sees it. The control loop
//! polls it every tick, the pipeline before every palpation.

use std::sync::atomic::{AtomicU32, Ordering};

static LEVEL: AtomicU32 = AtomicU32::new(0);

/// No interrupt.
pub const NONE: u32 = 0;
/// Finish the current palpation (retracted), then stop.
pub const FINISH: u32 = 1;
/// Abort the current palpation now, retracting, then stop.
pub const ABORT: u32 = 2;

/// The interrupt level so far ([`NONE`], [`FINISH`], [`ABORT`] or more).
pub fn level() -> u32 {
    LEVEL.load(Ordering::SeqCst)
}

/// Raises the interrupt level by one (what a signal does); returns the new level.
pub fn request() -> u32 {
    LEVEL.fetch_add(1, Ordering::SeqCst) + 1
}

/// Raises the interrupt level to at least [`FINISH`] without counting a repeat (what a closed
/// output pipe does: every later write raises SIGPIPE again).
pub fn request_finish() {
    LEVEL.fetch_max(FINISH, Ordering::SeqCst);
}

/// Installs the handlers: SIGINT, SIGTERM and SIGHUP (a lost terminal or ssh session) raise
/// the level, printing one line each time, the third exits at once with status 130; SIGPIPE
/// (the output went away: `run … | head`) finishes the current palpation and stops, however
/// often it repeats. Nothing here fails when stderr is gone too.
#[cfg(unix)]
pub fn install() -> std::io::Result<()> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGPIPE, SIGTERM};
    use std::io::Write;
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP, SIGPIPE])?;
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            let say = |line: String| {
                let _ = writeln!(std::io::stderr(), "{line}");
            };
            let mut pipe_reported = false;
            for sig in signals.forever() {
                let name = match sig {
                    SIGINT => "SIGINT",
                    SIGTERM => "SIGTERM",
                    SIGHUP => "SIGHUP",
                    _ => "SIGPIPE",
                };
                if sig == SIGPIPE {
                    request_finish();
                    if !pipe_reported {
                        pipe_reported = true;
                        say(format!(
                            "interrupted ({name}: the output is gone): finishing the current palpation, then stopping"
                        ));
                    }
                    continue;
                }
                match request() {
                    FINISH => say(format!(
                        "interrupted ({name}): finishing the current palpation, then stopping; again to abort it"
                    )),
                    ABORT => say(format!(
                        "interrupted ({name}) again: aborting the current palpation (retracting)"
                    )),
                    _ => {
                        say(format!("interrupted ({name}) a third time: exiting now"));
                        std::process::exit(130);
                    }
                }
            }
        })?;
    Ok(())
}

/// Signals are not handled on this platform.
#[cfg(not(unix))]
pub fn install() -> std::io::Result<()> {
    Ok(())
}
