//! seebelow cli.
