//! Integration tests: actor graphs run with the real plugin libraries, one binary (one link step) with a module per topic.

mod abi;
mod c_plugin;
mod control_common;
mod control_forces;
mod control_hemisphere;
mod control_safety;
mod deoxys;
mod devices;
mod failures;
mod fem;
mod graph;
mod hardware;
mod hostile;
mod interrupt;
mod located;
mod netft;
mod out_of_tree;
mod plugin_names;
mod python;
mod records;
mod registration_sim;
mod rerun;
mod rl;
mod samplers;
