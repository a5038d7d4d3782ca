//! Integration tests of `sim`, one binary (one link step) with a module per topic.

mod blob;
mod common;
mod contact;
mod continuum;
mod geometry;
mod robot;
mod sensors;
