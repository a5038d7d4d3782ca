//! Integration tests of `sim`, one binary (one link step) with a module per topic.

mod common;
mod blob;
mod contact;
mod geometry;
mod robot;
mod sensors;
