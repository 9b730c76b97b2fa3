//! Black-box tests of the `nodus` binary: each test starts the real server on 127.0.0.1 with
//! a fresh data directory (a real SQLite file) and talks HTTP to it.

mod auth;
mod browser;
mod bundles;
mod calibration;
mod cancelled_work;
mod cli;
mod crud;
mod digitizing;
mod exports;
mod fitting;
mod footage;
mod frames;
mod health;
mod hostile;
mod jobs;
mod meso;
mod pooling;
mod problems;
mod pyclient;
mod recordings;
mod results;
mod sized_by_data;
mod support;
mod templates;
