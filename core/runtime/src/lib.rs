//! seebelow runtime.
