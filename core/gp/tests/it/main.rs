//! Integration tests of `gp`, one binary (one link step) with a module per topic.

mod gp_correctness;
mod sampling;
