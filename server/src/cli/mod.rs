//! The `nodus` command line. `serve` is the default subcommand.
//!
//! Everything the server does to data is also a subcommand here, running the same library
//! code, so that a scientist can script it without a server.

mod admin;
pub mod calibrate;
mod displace;
mod files;
pub mod footage;
mod mesh;
pub mod reconstruct;
mod serve;
pub mod synth;
pub mod triangulate;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "nodus",
    version,
    about = "Nodus: 3D wing surfaces, twist and camber from high-speed footage of flying insects",
    long_about = "Nodus: 3D wing surfaces, twist and camber from high-speed footage of flying \
                  insects.\n\nWithout a subcommand, `nodus` runs `nodus serve`."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the HTTP service (the default): API, docs and browser app.
    Serve(serve::Args),
    /// Create or upgrade the database in the data directory, then exit.
    Migrate(admin::DataDir),
    /// Manage user accounts.
    #[command(subcommand)]
    User(admin::UserCommand),
    /// Manage API tokens.
    #[command(subcommand)]
    Token(admin::TokenCommand),
    /// Print the OpenAPI description of the HTTP API.
    Openapi,
    /// Catmull-Clark subdivision or limit surface of an OBJ mesh.
    Mesh(mesh::Args),
    /// Write a synthetic dragonfly trial with ground truth (`--seed N --out DIR`).
    Synth(synth::Args),
    /// Calibrate DLT cameras from a calibration object's known points and their clicks.
    Calibrate(calibrate::Args),
    /// Triangulate clicks (DLTdv/Argus xypts) into DLTdv xyzpts and xyzres files.
    Triangulate(triangulate::Args),
    /// Camera recordings (Phantom .cine, Photron .cih/.cihx + .mraw, TIFF stacks): describe
    /// one as JSON, or write one of its frames as a grey PNG.
    #[command(subcommand)]
    Footage(footage::Command),
    /// Reconstruct every wing of a digitized trial: triangulate, fit, twist and camber tables.
    Reconstruct(reconstruct::Args),
    /// Import a bundle written by `nodus synth` into the database (as POST /api/v1/bundles).
    ImportBundle(admin::ImportBundle),
    /// Delete stored files that nothing refers to any more (run it with the server stopped).
    Gc(admin::Gc),
}

/// Parses the arguments, runs the subcommand and turns its outcome into an exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let command = cli
        .command
        .unwrap_or_else(|| Command::Serve(serve::Args::parse_default()));
    let result = match command {
        Command::Serve(args) => serve::run(args),
        Command::Migrate(args) => admin::migrate(args),
        Command::User(cmd) => admin::user(cmd),
        Command::Token(cmd) => admin::token(cmd),
        Command::Mesh(args) => mesh::run(args),
        Command::Synth(args) => synth::run(args),
        Command::Calibrate(args) => calibrate::run(args),
        Command::Triangulate(args) => triangulate::run(args),
        Command::Footage(cmd) => footage::run(cmd),
        Command::Reconstruct(args) => reconstruct::run(args),
        Command::ImportBundle(args) => admin::import_bundle(args),
        Command::Gc(args) => admin::gc(args),
        Command::Openapi => {
            print!("{}", crate::http::openapi::spec_json());
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("nodus: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// A tokio runtime for subcommands that touch the database.
fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?)
}
