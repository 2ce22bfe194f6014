//! `spheremosaic`: the native command line over the core library — argument handling
//! ([`args`]), reading the input ([`input`]) and one function per command ([`commands`]); the
//! work itself is the library's shared pipeline ([`spheremosaic::pipeline`]).
// The CLI is native only; for wasm32 (e.g. `cargo test --target wasm32-unknown-unknown`) the bin is empty.
#![cfg_attr(target_arch = "wasm32", no_main)]
#![cfg(not(target_arch = "wasm32"))]

mod args;
mod commands;
mod input;
mod verdict;

use std::process::ExitCode;

use clap::Parser;

use args::{Cli, Cmd};

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Runs the command; its exit code (0, or 3 for `--strict` and a verdict not good).
fn run(cli: Cli) -> spheremosaic::Result<u8> {
    let done = |r: spheremosaic::Result<()>| r.map(|()| 0);
    match cli.cmd {
        Cmd::Align {
            input,
            align,
            output,
        } => commands::align(&input, &align, &output),
        Cmd::Render {
            cameras,
            images_dir,
            render,
            output,
        } => done(commands::render(&cameras, &images_dir, &render, &output)),
        Cmd::Stitch {
            input,
            align,
            render,
            output,
            cameras_out,
        } => commands::stitch(&input, &align, &render, &output, cameras_out.as_deref()),
        Cmd::Seams {
            cameras,
            images_dir,
            width,
            save,
        } => done(commands::seams(
            &cameras,
            &images_dir,
            width,
            save.as_deref(),
        )),
        Cmd::Residual {
            cameras,
            images_dir,
            max_side,
        } => done(commands::residual(&cameras, &images_dir, max_side)),
        Cmd::Synth(a) => done(commands::synth(&a)),
        Cmd::Pto {
            cameras,
            images_dir,
            width,
            output,
        } => done(commands::pto(&cameras, &images_dir, width, &output)),
        Cmd::Verdict { cameras, strict } => commands::verdict(&cameras, strict),
        Cmd::Demo { outdir } => done(commands::demo(&outdir)),
    }
}
