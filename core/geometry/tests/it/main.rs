//! Integration tests of `geometry`, one binary (one link step) with a module per topic.

mod accuracy;
mod cloud_roi;
mod errors;
mod eval;
mod fuzz;
mod io;
