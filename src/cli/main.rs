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
    return_large_blocks();
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Makes glibc's malloc give every block of 1 MiB or more its own mapping, returned to the
/// system when freed. By default the threshold rises to the largest block freed so far (up to
/// 32 MiB), after which the planes of the photos and pyramids (7–28 MB each) come from the heap,
/// where the freed ones leave holes the next, larger ones do not fit: on 24 photos of 12 Mpixel
/// the peak was 1133 MB with it, 976 MB (953 MiB) with this (docs/performance.md).
fn return_large_blocks() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets an allocator parameter (no pointers are passed or returned), and
    // it runs first in main, before any thread could be allocating.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 20);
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
            mut render,
            output,
            quiet,
            verbose,
        } => {
            render.quiet = quiet;
            render.verbose = verbose;
            done(commands::render(&cameras, &images_dir, &render, &output))
        }
        Cmd::Stitch {
            input,
            align,
            mut render,
            output,
            cameras_out,
        } => {
            render.quiet = align.quiet;
            render.verbose = align.verbose;
            commands::stitch(&input, &align, &render, &output, cameras_out.as_deref())
        }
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
