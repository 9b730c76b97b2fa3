//! `nodus`: the Nodus service and command-line tool.
//!
//! # Layout
//! - `cli`: the `nodus` command line; one module per subcommand that is more than a few lines.
pub mod cli;
