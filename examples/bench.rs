//! Alignment benchmark on the standard synthetic sets (issue 4): total time, time per pyramid level,
//! iterations, pixel terms evaluated, ns per pixel term (one thread and rayon), peak memory and the
//! achieved accuracy, medians of several runs; plus the correlation kernel alone and the linear solve
//! on synthetic block-sparse systems of 100, 500 and 2000 images.
//!
//! ```text
//! cargo run --release --example bench -- [--quick] [--runs N] [--sets 12,28,100,12big] [--no-solve]
//!                                         [--stride N]
//!                                         [--export DIR [--set NAME]] [--kernel N [--set NAME] [--only I]]
//! ```
//! Each set runs in a child process of this binary (so its peak RSS, `VmHWM`, is its own). Sets:
//! `12` = one row `0:12`, `28` = `-30:8,0:12,30:8`, both 640×480 at hfov 60°; `100` = seven rows
//! (`-60:8,-40:14,-20:18,0:20,20:18,40:14,60:8`) of 640×480 at hfov 50°; `12big` = `0:12` at
//! 2048×1536, hfov 60°. Procedural scene (seed 1), ±2° roll on the truth, initial cameras 2° / 5 %
//! off — the 640×480 sets exactly as the wasm `synthSample(grid, hfov, w, h, 1)` draws them, so
//! `scripts/bench-wasm.mjs` aligns the same images. `--quick` (a smoke run, < 1 min): the 12-image
//! set, one run, the solve for 100 images only. `--export DIR [--set NAME]` writes a set (default
//! `28`) as raw RGBA (`img_###.rgba`) plus `init.json` / `truth.json` and exits, for
//! `scripts/bench-wasm.mjs --dir DIR`.

use std::time::Instant;

use glam::{DMat3, DVec3};
use serde_json::{json, Value};
use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::cameras::CameraSet;
use spheremosaic::correlation::{accumulate_pair, DirectionSums, PairSystem, TermOptions};
use spheremosaic::correlation::{Layout, NormalEquations};
use spheremosaic::graph::Grid;
use spheremosaic::imaging::{Plane, RgbaImage};
use spheremosaic::synth::{pairwise_rotation_error_deg, synth_set, ProceduralScene, SynthOptions};

struct SetSpec {
    name: &'static str,
    grid: &'static str,
    width: usize,
    height: usize,
    hfov: f64,
    supersample: usize,
}

const SETS: [SetSpec; 4] = [
    SetSpec {
        name: "12",
        grid: "0:12",
        width: 640,
        height: 480,
        hfov: 60.0,
        supersample: 2,
    },
    SetSpec {
        name: "28",
        grid: "-30:8,0:12,30:8",
        width: 640,
        height: 480,
        hfov: 60.0,
        supersample: 2,
    },
    SetSpec {
        name: "100",
        grid: "-60:8,-40:14,-20:18,0:20,20:18,40:14,60:8",
        width: 640,
        height: 480,
        hfov: 50.0,
        supersample: 1,
    },
    SetSpec {
        name: "12big",
        grid: "0:12",
        width: 2048,
        height: 1536,
        hfov: 60.0,
        supersample: 1,
    },
];

fn spec(name: &str) -> &'static SetSpec {
    SETS.iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("unknown set '{name}' (12, 28, 100, 12big)"))
}

/// `VmHWM` / `VmRSS` of this process in MiB (Linux; 0 elsewhere).
fn proc_status_mib(key: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(key))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// CPU time this thread has run, seconds (`/proc/thread-self/schedstat`, ns resolution; 0 elsewhere):
/// unlike wall time it does not grow when other processes share the cores.
fn thread_cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(0.0, |ns| ns * 1e-9)
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn make_set(s: &SetSpec) -> (Vec<RgbaImage>, CameraSet, CameraSet) {
    let grid = Grid::parse(s.grid).expect("grid");
    let o = SynthOptions {
        width: s.width,
        height: s.height,
        hfov_deg: s.hfov,
        roll_jitter_deg: 2.0,
        init_rot_deg: 2.0,
        init_f_pct: 5.0,
        supersample: s.supersample,
        seed: 1,
        ..Default::default()
    };
    let set = synth_set(&ProceduralScene { seed: 1 }, &grid, &o).expect("synth");
    (set.images, set.init, set.truth)
}

/// One alignment: figures as JSON.
fn align_once(lumas: Vec<Plane>, init: &CameraSet, truth: &CameraSet) -> Value {
    let t0 = Instant::now();
    // `--stride N` (passed to the child as BENCH_STRIDE): the finest level's sampling stride.
    let stride = std::env::var("BENCH_STRIDE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let opts = AlignOptions {
        stride,
        ..AlignOptions::default()
    };
    let mut al = Aligner::new(lumas, init, opts).expect("aligner");
    let setup = t0.elapsed().as_secs_f64();
    let levels = al.levels();
    let mut level_s = vec![0.0; levels];
    let mut level_it = vec![0usize; levels];
    let mut level_terms = vec![0u64; levels];
    let mut last_terms = 0u64;
    loop {
        let level = al.level();
        let t = Instant::now();
        let p = al.step().expect("step");
        if std::env::var_os("BENCH_VERBOSE").is_some() {
            eprintln!("{p:?}");
        }
        level_s[level] += t.elapsed().as_secs_f64();
        level_it[level] += 1;
        level_terms[level] += p.terms - last_terms;
        last_terms = p.terms;
        if p.done {
            break;
        }
    }
    let total = t0.elapsed().as_secs_f64();
    let cams = al.cameras();
    let (rms, max) = pairwise_rotation_error_deg(&cams.rotations(), &truth.rotations());
    json!({
        "total_s": total,
        "setup_s": setup,
        "level_s": level_s,
        "level_iterations": level_it,
        "level_terms": level_terms,
        "iterations": level_it.iter().sum::<usize>(),
        "terms": last_terms,
        "ns_per_term": 1e9 * total / last_terms.max(1) as f64,
        "rot_rms_deg": rms,
        "rot_max_deg": max,
        "focal_err_pct": 100.0 * (cams.intrinsics.f / truth.intrinsics.f - 1.0),
    })
}

/// The correlation kernel alone: all pairs of the set at `level`, at the true cameras (with radial
/// distortion `k1` when non-zero: the distorted path, k derivatives included with `intrinsics`;
/// `pp`: the principal point's derivatives too, which the aligner's default leaves out);
/// returns (wall seconds, terms, this thread's CPU seconds) of one pass.
#[allow(clippy::too_many_arguments)]
fn kernel_pass(
    pyr: &[Vec<spheremosaic::imaging::GradPlane>],
    cams: &CameraSet,
    pairs: &[[usize; 2]],
    level: usize,
    intrinsics: bool,
    pp: bool,
    parallel: bool,
    k1: f64,
) -> (f64, u64, f64) {
    let q = cams.rotations();
    let k = spheremosaic::geometry::Intrinsics {
        k1,
        ..cams.intrinsics
    };
    let opts = TermOptions {
        intrinsics,
        principal_point: pp,
        distortion: if k1 != 0.0 {
            spheremosaic::geometry::RadialTerms::K1
        } else {
            spheremosaic::geometry::RadialTerms::None
        },
        ..TermOptions::default()
    };
    let one = |&[a, b]: &[usize; 2]| {
        accumulate_pair(&pyr[a][level], &pyr[b][level], q[a], q[b], &k, level, &opts)
    };
    let t = Instant::now();
    let c = thread_cpu_s();
    #[cfg(feature = "parallel")]
    let systems: Vec<PairSystem> = if parallel {
        use rayon::prelude::*;
        pairs.par_iter().map(one).collect()
    } else {
        pairs.iter().map(one).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let systems: Vec<PairSystem> = {
        let _ = parallel;
        pairs.iter().map(one).collect()
    };
    let secs = t.elapsed().as_secs_f64();
    let cpu = thread_cpu_s() - c;
    (secs, systems.iter().map(|s| s.count()).sum(), cpu)
}

fn child(name: &str, runs: usize) -> Value {
    let s = spec(name);
    let t = Instant::now();
    let (images, init, truth) = make_set(s);
    let synth_s = t.elapsed().as_secs_f64();
    let rss_images = proc_status_mib("VmRSS:");
    let lumas: Vec<Plane> = images.iter().map(RgbaImage::luminance).collect();
    drop(images);

    // Kernel: ns per term at level 0 and 1, one thread and rayon, at the true cameras.
    let opts = AlignOptions::default();
    let levels = spheremosaic::imaging::auto_levels(s.width, s.height, opts.min_level_side);
    let pyr: Vec<Vec<_>> = lumas
        .iter()
        .map(|l| spheremosaic::imaging::Pyramid::build(l, levels.min(2), opts.band_pass).levels)
        .collect();
    let pairs = truth.adjacency.clone().expect("adjacency");
    let mut kernel = serde_json::Map::new();
    for (label, level, intr, par, k1) in [
        ("l0_int_1t", 0, true, false, 0.0),
        ("l0_rot_1t", 0, false, false, 0.0),
        ("l1_int_1t", 1, true, false, 0.0),
        ("l0_int_par", 0, true, true, 0.0),
        ("l0_int_k1_1t", 0, true, false, -0.05),
        ("l0_rot_k1_1t", 0, false, false, -0.05),
    ] {
        let mut ns = Vec::new();
        let mut cpu_ns = Vec::new();
        let mut terms = 0;
        for _ in 0..runs.max(3) {
            let (sec, n, cpu) = kernel_pass(&pyr, &truth, &pairs, level, intr, true, par, k1);
            ns.push(1e9 * sec / n.max(1) as f64);
            cpu_ns.push(1e9 * cpu / n.max(1) as f64);
            terms = n;
        }
        kernel.insert(
            label.into(),
            json!({"ns_per_term": median(&mut ns), "cpu_ns_per_term": median(&mut cpu_ns), "terms": terms}),
        );
    }
    let pass_s_1t = {
        let mut v = Vec::new();
        for _ in 0..3 {
            v.push(kernel_pass(&pyr, &truth, &pairs, 0, true, true, false, 0.0).0);
        }
        median(&mut v)
    };
    drop(pyr);

    let mut by_mode = serde_json::Map::new();
    for (mode, threads) in [("1t", Some(1usize)), ("par", None)] {
        let mut results = Vec::new();
        for _ in 0..runs {
            let l = lumas.clone();
            let r = match threads {
                #[cfg(feature = "parallel")]
                Some(n) => rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .expect("pool")
                    .install(|| align_once(l, &init, &truth)),
                _ => align_once(l, &init, &truth),
            };
            results.push(r);
        }
        // The median run by total time (its per-level figures belong together).
        results.sort_by(|a, b| {
            let t = |r: &Value| r["total_s"].as_f64().unwrap_or(f64::NAN);
            t(a).total_cmp(&t(b))
        });
        let mut totals: Vec<f64> = results
            .iter()
            .map(|r| r["total_s"].as_f64().unwrap())
            .collect();
        let mut med = results[results.len() / 2].clone();
        med["total_s_median"] = json!(median(&mut totals));
        med["total_s_all"] = json!(totals);
        by_mode.insert(mode.into(), med);
    }
    json!({
        "set": name,
        "images": init.images.len(),
        "pairs": pairs.len(),
        "width": s.width,
        "height": s.height,
        "hfov": s.hfov,
        "synth_s": synth_s,
        "rss_images_mib": rss_images,
        "peak_rss_mib": proc_status_mib("VmHWM:"),
        "kernel": kernel,
        "level0_pass_1t_s": pass_s_1t,
        "align": by_mode,
    })
}

/// A synthetic block-sparse system: `rows × cols` images on a grid (yaw wraps), each image paired
/// with its right and lower neighbours; SPD blocks.
fn synthetic_system(n: usize) -> (Layout, Vec<[usize; 2]>, Vec<PairSystem>) {
    let cols = ((n as f64).sqrt() * 1.5).round().max(2.0) as usize;
    let rows = n.div_ceil(cols);
    let mut pairs = Vec::new();
    for i in 0..n {
        let (r, c) = (i / cols, i % cols);
        let right = r * cols + (c + 1) % cols;
        if right < n && right != i {
            pairs.push([i.min(right), i.max(right)]);
        }
        if r + 1 < rows && i + cols < n {
            pairs.push([i, i + cols]);
        }
    }
    pairs.sort();
    pairs.dedup();
    let mut seed = 12345u64;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let mut dir = || {
        let a = DMat3::from_cols(
            DVec3::new(rnd(), rnd(), rnd()),
            DVec3::new(rnd(), rnd(), rnd()),
            DVec3::new(rnd(), rnd(), rnd()),
        );
        DirectionSums {
            sse: 1.0,
            count: 1000,
            h_rot: a * a.transpose() * 1e4 + DMat3::IDENTITY * 1e3,
            g_rot: DVec3::new(rnd(), rnd(), rnd()) * 100.0,
            h_rot_int: [DVec3::new(rnd(), rnd(), rnd()) * 10.0; 6],
            h_int: std::array::from_fn(|c| std::array::from_fn(|d| if c == d { 1e3 } else { 0.0 })),
            // (The sixth column, a per-photo focal length's, unused.)
            g_int: std::array::from_fn(|c| if c < 5 { rnd() } else { 0.0 }),
            ..Default::default()
        }
    };
    let systems = pairs
        .iter()
        .map(|_| PairSystem {
            ab: dir(),
            ba: dir(),
        })
        .collect();
    let mut free = vec![true; n];
    free[0] = false;
    (Layout::new(&free, [true; 5]), pairs, systems)
}

fn solve_bench(sizes: &[usize], pair_pass_s: f64) -> Vec<Value> {
    sizes
        .iter()
        .map(|&n| {
            let (layout, pairs, systems) = synthetic_system(n);
            let mut assemble = Vec::new();
            let mut solve = Vec::new();
            for _ in 0..3 {
                let t = Instant::now();
                let ne = NormalEquations::assemble(layout.clone(), &pairs, &systems);
                assemble.push(t.elapsed().as_secs_f64());
                let t = Instant::now();
                let x = ne.solve(1e-4).expect("solve");
                solve.push(t.elapsed().as_secs_f64());
                assert!(x.iter().all(|v| v.is_finite()));
            }
            let (a, s) = (median(&mut assemble), median(&mut solve));
            // One full-resolution evaluation of this many 640×480 pairs, one thread.
            let iter_s = pair_pass_s * pairs.len() as f64;
            json!({
                "images": n,
                "pairs": pairs.len(),
                "unknowns": layout.dim,
                "method": if layout.dim <= spheremosaic::correlation::DENSE_MAX_DIM { "dense Cholesky" } else { "block-Jacobi PCG" },
                "assemble_s": a,
                "solve_s": s,
                "level0_eval_1t_s": iter_s,
                "fraction_of_level0_iteration": (a + s) / iter_s,
            })
        })
        .collect()
}

fn export(dir: &str, set: &str) {
    let s = spec(set);
    let (images, init, truth) = make_set(s);
    std::fs::create_dir_all(dir).expect("mkdir");
    for (img, e) in images.iter().zip(&init.images) {
        let name = e.name.replace(".png", ".rgba");
        std::fs::write(format!("{dir}/{name}"), &img.data).expect("write");
    }
    std::fs::write(format!("{dir}/init.json"), init.to_json_string()).expect("write");
    std::fs::write(format!("{dir}/truth.json"), truth.to_json_string()).expect("write");
    println!(
        "wrote set {set}: {} images (raw RGBA {}×{}) to {dir}",
        images.len(),
        s.width,
        s.height
    );
}

fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quick = args.iter().any(|a| a == "--quick");
    let runs: usize = arg(&args, "--runs")
        .map(|s| s.parse().expect("--runs N"))
        .unwrap_or(if quick { 1 } else { 3 });
    if let Some(name) = arg(&args, "--child") {
        println!("RESULT {}", child(&name, runs));
        return;
    }
    if let Some(n) = arg(&args, "--kernel") {
        // Kernel only, one thread, level 0 with intrinsics: min and median of N passes (the
        // minimum is the least disturbed by other processes on a shared machine).
        let s = spec(&arg(&args, "--set").unwrap_or_else(|| "12".into()));
        let (images, _, truth) = make_set(s);
        let o = AlignOptions::default();
        let pyr: Vec<Vec<_>> = images
            .iter()
            .map(|i| spheremosaic::imaging::Pyramid::build(&i.luminance(), 1, o.band_pass).levels)
            .collect();
        let pairs = truth.adjacency.clone().expect("adjacency");
        // Pinhole and through a k1 = −0.05 lens (the distorted path): f (and k1) only, the
        // aligner's default; with the principal point too ("joint"); rotations only.
        let kinds = [
            ("f only", true, false, 0.0),
            ("joint", true, true, 0.0),
            ("rot only", false, false, 0.0),
            ("f, k1", true, false, -0.05),
            ("joint", true, true, -0.05),
            ("rot only", false, false, -0.05),
        ];
        // `--only N`: just the N-th of these (0-based), e.g. for a profile.
        let only: Option<usize> = arg(&args, "--only").map(|s| s.parse().expect("--only N"));
        for (i, (label, intr, pp, k1)) in kinds.into_iter().enumerate() {
            if only.is_some_and(|o| o != i) {
                continue;
            }
            let (mut wall, mut cpu) = (Vec::new(), Vec::new());
            for _ in 0..n.parse::<usize>().expect("--kernel N") {
                let (w, t, c) = kernel_pass(&pyr, &truth, &pairs, 0, intr, pp, false, k1);
                wall.push(1e9 * w / t as f64);
                cpu.push(1e9 * c / t as f64);
            }
            let min = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
            println!(
                "kernel set {} ({}, k1 {k1}): ns/term wall min {:.2} median {:.2}; CPU min {:.2} median {:.2}",
                s.name,
                label,
                min(&wall),
                median(&mut wall),
                min(&cpu),
                median(&mut cpu)
            );
        }
        return;
    }
    if let Some(dir) = arg(&args, "--export") {
        export(&dir, &arg(&args, "--set").unwrap_or_else(|| "28".into()));
        return;
    }
    let sets: Vec<String> = arg(&args, "--sets")
        .unwrap_or_else(|| {
            if quick {
                "12".into()
            } else {
                "12,28,100,12big".into()
            }
        })
        .split(',')
        .map(str::to_string)
        .collect();
    let nproc = std::thread::available_parallelism().map_or(1, |n| n.get());
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "# spheremosaic bench: {} run(s) per figure (median), {nproc} CPU(s), load {}",
        runs,
        load.split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" ")
    );
    if let Some(st) = arg(&args, "--stride") {
        std::env::set_var("BENCH_STRIDE", &st);
        println!("# finest-level sampling stride {st} (AlignOptions::stride)");
    }
    let exe = std::env::current_exe().expect("exe");
    let mut results = Vec::new();
    for name in &sets {
        let out = std::process::Command::new(&exe)
            .args(["--child", name, "--runs", &runs.to_string()])
            .output()
            .expect("child");
        let text = String::from_utf8_lossy(&out.stdout);
        let Some(line) = text.lines().find_map(|l| l.strip_prefix("RESULT ")) else {
            eprintln!(
                "set {name} failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            std::process::exit(1);
        };
        let r: Value = serde_json::from_str(line).expect("json");
        eprintln!("{r}");
        results.push(r);
    }
    println!("\n| set | images × size | pairs | align 1 thread (s) | align rayon (s) | iterations | terms (M) | ns/term 1t / rayon (wall) | kernel ns/term L0 wall 1t: joint / rot only / rayon | kernel CPU ns/term 1t joint: L0 / L1 | rot RMS (°) | focal err (%) | peak RSS (MiB) | images RSS (MiB) |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &results {
        let a1 = &r["align"]["1t"];
        let ap = &r["align"]["par"];
        let kn = &r["kernel"];
        println!(
            "| {} | {}×{}×{} | {} | {:.2} | {:.2} | {} | {:.1} | {:.1} / {:.1} | {:.2} / {:.2} / {:.2} | {:.2} / {:.2} | {:.4} | {:.4} | {:.0} | {:.0} |",
            r["set"].as_str().unwrap(),
            r["images"],
            r["width"],
            r["height"],
            r["pairs"],
            a1["total_s_median"].as_f64().unwrap(),
            ap["total_s_median"].as_f64().unwrap(),
            a1["iterations"],
            a1["terms"].as_f64().unwrap() / 1e6,
            a1["ns_per_term"].as_f64().unwrap(),
            ap["ns_per_term"].as_f64().unwrap(),
            kn["l0_int_1t"]["ns_per_term"].as_f64().unwrap(),
            kn["l0_rot_1t"]["ns_per_term"].as_f64().unwrap(),
            kn["l0_int_par"]["ns_per_term"].as_f64().unwrap(),
            kn["l0_int_1t"]["cpu_ns_per_term"].as_f64().unwrap(),
            kn["l1_int_1t"]["cpu_ns_per_term"].as_f64().unwrap(),
            a1["rot_rms_deg"].as_f64().unwrap(),
            a1["focal_err_pct"].as_f64().unwrap(),
            r["peak_rss_mib"].as_f64().unwrap(),
            r["rss_images_mib"].as_f64().unwrap(),
        );
    }
    println!("\nPer level (median 1-thread run; level 0 = full resolution): seconds / iterations / M terms");
    for r in &results {
        let a1 = &r["align"]["1t"];
        let lv = |k: &str| a1[k].as_array().cloned().unwrap_or_default();
        let (s, it, t) = (lv("level_s"), lv("level_iterations"), lv("level_terms"));
        let cells: Vec<String> = (0..s.len())
            .rev()
            .map(|l| {
                format!(
                    "L{l}: {:.3} s / {} / {:.1}",
                    s[l].as_f64().unwrap(),
                    it[l],
                    t[l].as_f64().unwrap() / 1e6
                )
            })
            .collect();
        println!(
            "- set {}: setup {:.3} s; {}",
            r["set"].as_str().unwrap(),
            a1["setup_s"].as_f64().unwrap(),
            cells.join("; ")
        );
    }
    if !args.iter().any(|a| a == "--no-solve") {
        // Time of one level-0 pass over one 640×480 pair (both directions), one thread, from the
        // first 640×480 set run above (else a nominal 5 ms).
        let per_pair = results
            .iter()
            .find(|r| r["width"] == 640)
            .map_or(5e-3, |r| {
                r["level0_pass_1t_s"].as_f64().unwrap() / r["pairs"].as_f64().unwrap()
            });
        let sizes: &[usize] = if quick { &[100] } else { &[100, 500, 2000] };
        let solves = solve_bench(sizes, per_pair);
        println!("\nLinear solve on synthetic grid-graph systems (median of 3), vs one level-0 evaluation of that many 640×480 pairs (1 thread, {:.2} ms per pair):", per_pair * 1e3);
        println!("\n| images | pairs | unknowns | method | assemble (ms) | solve (ms) | level-0 evaluation (s) | solve / evaluation |");
        println!("|---|---|---|---|---|---|---|---|");
        for s in &solves {
            println!(
                "| {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} % |",
                s["images"],
                s["pairs"],
                s["unknowns"],
                s["method"].as_str().unwrap(),
                s["assemble_s"].as_f64().unwrap() * 1e3,
                s["solve_s"].as_f64().unwrap() * 1e3,
                s["level0_eval_1t_s"].as_f64().unwrap(),
                100.0 * s["fraction_of_level0_iteration"].as_f64().unwrap(),
            );
        }
    }
}
