//! Mock plugins.
