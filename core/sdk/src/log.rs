//! Logging from a plugin into the host's `tracing` output.
//!
//! Use the macros: `seebelow_sdk::info!("grid has {} cells", n)`. Before the host has handed
//! over its services (for example when a plugin type is used directly from Rust), lines are
//! dropped unless `SEEBELOW_PLUGIN_LOG_STDERR` is set.

use std::fmt::Arguments;
use std::sync::atomic::{AtomicPtr, Ordering};

use crate::abi::{AbiStr, HostApi};

static HOST: AtomicPtr<HostApi> = AtomicPtr::new(std::ptr::null_mut());

/// Receives the host's services (the `set_host` entry of every library).
///
/// # Safety
/// `host` must be null or point to a `HostApi` that lives for the rest of the process.
pub unsafe extern "C" fn set_host(host: *const HostApi) {
    HOST.store(host as *mut HostApi, Ordering::Release);
}

/// Log levels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// Errors.
    Error,
    /// Warnings.
    Warn,
    /// Information.
    Info,
    /// Debugging detail.
    Debug,
    /// Tracing detail.
    Trace,
}

impl Level {
    fn code(self) -> u32 {
        use crate::abi::level::*;
        match self {
            Level::Error => ERROR,
            Level::Warn => WARN,
            Level::Info => INFO,
            Level::Debug => DEBUG,
            Level::Trace => TRACE,
        }
    }
}

/// Emits one log line (used by the macros).
pub fn emit(level: Level, target: &str, args: Arguments<'_>) {
    let host = HOST.load(Ordering::Acquire);
    let message = args.to_string();
    // SAFETY: `set_host` requires the HostApi to live for the rest of the process.
    match unsafe { host.as_ref() } {
        Some(h) => {
            // SAFETY: both strings live for the duration of the call.
            unsafe { (h.log)(level.code(), AbiStr::new(target), AbiStr::new(&message)) }
        }
        None => {
            if std::env::var_os("SEEBELOW_PLUGIN_LOG_STDERR").is_some() {
                eprintln!("[{level:?} {target}] {message}");
            }
        }
    }
}

/// Logs at error level through the host.
#[macro_export]
macro_rules! error { ($($t:tt)*) => { $crate::log::emit($crate::log::Level::Error, module_path!(), format_args!($($t)*)) } }
/// Logs at warn level through the host.
#[macro_export]
macro_rules! warn { ($($t:tt)*) => { $crate::log::emit($crate::log::Level::Warn, module_path!(), format_args!($($t)*)) } }
/// Logs at info level through the host.
#[macro_export]
macro_rules! info { ($($t:tt)*) => { $crate::log::emit($crate::log::Level::Info, module_path!(), format_args!($($t)*)) } }
/// Logs at debug level through the host.
#[macro_export]
macro_rules! debug { ($($t:tt)*) => { $crate::log::emit($crate::log::Level::Debug, module_path!(), format_args!($($t)*)) } }
/// Logs at trace level through the host.
#[macro_export]
macro_rules! trace { ($($t:tt)*) => { $crate::log::emit($crate::log::Level::Trace, module_path!(), format_args!($($t)*)) } }
