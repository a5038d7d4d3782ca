//! Interrupts (SIGINT, SIGTERM): the first ends the run after the current palpation, the second
//! aborts the current palpation at once (the robot retracts), a third exits the process.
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

/// Installs SIGINT and SIGTERM handlers that raise the level, printing one line each time;
/// the third signal exits at once with status 130.
#[cfg(unix)]
pub fn install() -> std::io::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM])?;
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            for sig in signals.forever() {
                let name = if sig == SIGINT { "SIGINT" } else { "SIGTERM" };
                match request() {
                    FINISH => eprintln!(
                        "interrupted ({name}): finishing the current palpation, then stopping; again to abort it"
                    ),
                    ABORT => eprintln!(
                        "interrupted ({name}) again: aborting the current palpation (retracting)"
                    ),
                    _ => {
                        eprintln!("interrupted ({name}) a third time: exiting now");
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
