//! The global method against the local (pairwise) baseline on a small procedural 360° row: both
//! methods run here, so the advantage is measured, not assumed.

use spheremosaic::align::{AlignOptions, Aligner};
use spheremosaic::graph::Grid;
use spheremosaic::graph::{loop_closures, relative_from_absolute, summary};
use spheremosaic::imaging::Plane;
use spheremosaic::init::local::{align_local, LocalOptions};
use spheremosaic::synth::{pairwise_rotation_error_deg, synth_set, ProceduralScene, SynthOptions};

#[test]
fn global_beats_local_on_a_procedural_row() {
    let grid = Grid::parse("0:10").unwrap();
    let o = SynthOptions {
        width: 320,
        height: 240,
        hfov_deg: 65.0,
        init_rot_deg: 2.0,
        init_f_pct: 5.0,
        seed: 5,
        ..Default::default()
    };
    let set = synth_set(&ProceduralScene { seed: 5 }, &grid, &o).unwrap();
    let truth = set.truth.rotations();
    let lumas: Vec<Plane> = set.images.iter().map(|i| i.luminance()).collect();
    let n = lumas.len();
    let t = std::time::Instant::now();

    let lopts = LocalOptions {
        estimate_focal: true,
        ..Default::default()
    };
    let local = align_local(lumas.clone(), &set.init, &lopts).unwrap();
    let t_local = t.elapsed();
    let mut al = Aligner::new(lumas, &set.init, AlignOptions::default()).unwrap();
    al.run(|_| true).unwrap();
    let global = al.cameras();

    let (l_rms, _) = pairwise_rotation_error_deg(&local.cameras.rotations(), &truth);
    let (g_rms, _) = pairwise_rotation_error_deg(&global.rotations(), &truth);
    let pairs = local.cameras.adjacency.clone().unwrap();
    let lk = local.cameras.intrinsics;
    let l_loops = summary(&loop_closures(n, &pairs, &local.relative, 0, &lk, 320, 240));
    let g_rel = relative_from_absolute(&global.rotations(), &pairs);
    let g_loops = summary(&loop_closures(
        n,
        &pairs,
        &g_rel,
        0,
        &global.intrinsics,
        320,
        240,
    ));
    let f_true = set.truth.intrinsics.f;
    eprintln!(
        "local: rms {l_rms:.4}° loop {:.4}° {:.3}px f err {:.3}% ({t_local:?}); \
         global: rms {g_rms:.5}° loop {:.2e}° {:.2e}px f err {:.4}% (total {:?})",
        l_loops.1,
        l_loops.2,
        100.0 * (lk.f / f_true - 1.0),
        g_loops.1,
        g_loops.2,
        100.0 * (global.intrinsics.f / f_true - 1.0),
        t.elapsed()
    );
    assert_eq!(
        local.cameras.report.method,
        Some(spheremosaic::cameras::Method::Local)
    );
    assert!(local.failed.is_empty(), "failed pairs {:?}", local.failed);
    assert_eq!(l_loops.0, 1, "a 360° row has one independent loop");
    assert!(
        g_loops.1 < 1e-6 && g_loops.2 < 1e-4,
        "global loop gap {g_loops:?}"
    );
    assert!(l_loops.1 > 0.01, "local loop gap {l_loops:?}");
    assert!(g_rms * 5.0 <= l_rms, "global {g_rms}° vs local {l_rms}°");
}

/// One photo of a 360° row is flat (no texture at all), so neither of its pairs can be registered:
/// the local method must still return cameras for the rest, chained the other way round the ring,
/// list the failed pairs by name and mark the unreachable photo (which keeps its initial rotation).
#[test]
fn local_survives_a_pair_that_cannot_be_registered() {
    let grid = Grid::parse("0:10").unwrap();
    let o = SynthOptions {
        width: 320,
        height: 240,
        hfov_deg: 65.0,
        init_rot_deg: 2.0,
        init_f_pct: 5.0,
        seed: 7,
        ..Default::default()
    };
    let set = synth_set(&ProceduralScene { seed: 7 }, &grid, &o).unwrap();
    let mut lumas: Vec<Plane> = set.images.iter().map(|i| i.luminance()).collect();
    let flat = 3;
    lumas[flat].data.iter_mut().for_each(|v| *v = 0.5);
    let adjacency = set.init.adjacency.clone().unwrap();
    let lopts = LocalOptions {
        estimate_focal: true,
        ..Default::default()
    };
    let r = align_local(lumas, &set.init, &lopts).expect("the local method must not abort");
    let n = set.images.len();
    assert_eq!(r.cameras.images.len(), n);
    // Every pair of the flat photo failed, and only those.
    let touching: Vec<[usize; 2]> = adjacency
        .iter()
        .copied()
        .filter(|p| p.contains(&flat))
        .collect();
    let failed: Vec<[usize; 2]> = r.failed.iter().map(|f| f.pair).collect();
    eprintln!("failed: {:?}", r.failed);
    assert_eq!(failed, touching);
    assert_eq!(r.unreachable, vec![flat]);
    let used = r.cameras.adjacency.clone().unwrap();
    assert_eq!(used.len() + failed.len(), adjacency.len());
    assert_eq!((r.fits.len(), r.relative.len()), (used.len(), used.len()));
    assert!(used.iter().all(|p| !p.contains(&flat)));
    // Recorded by names in the output.
    let json: serde_json::Value = serde_json::from_str(&r.cameras.to_json_string()).unwrap();
    let fp = json["failed_pairs"].as_array().unwrap();
    assert_eq!(fp.len(), touching.len());
    assert!(fp.iter().all(|p| p["images"]
        .as_array()
        .unwrap()
        .contains(&"img_003.png".into())));
    assert_eq!(
        json["unreachable_images"],
        serde_json::json!(["img_003.png"])
    );
    assert_eq!(json["images"][flat]["unreachable"], true);
    assert_eq!(r.cameras.images[flat].q, set.init.images[flat].q);
    // The others are registered as well as usual (the row's loop is open now, so no loop gap).
    let keep: Vec<usize> = (0..n).filter(|&i| i != flat).collect();
    let est = r.cameras.rotations();
    let truth = set.truth.rotations();
    let (rms, max) = pairwise_rotation_error_deg(
        &keep.iter().map(|&i| est[i]).collect::<Vec<_>>(),
        &keep.iter().map(|&i| truth[i]).collect::<Vec<_>>(),
    );
    eprintln!("reachable photos: rotation RMS {rms:.4}°, max {max:.4}°");
    assert!(rms < 0.5 && max < 1.0, "rms {rms}° max {max}°");
    let (init_rms, _) = pairwise_rotation_error_deg(
        &keep
            .iter()
            .map(|&i| set.init.rotations()[i])
            .collect::<Vec<_>>(),
        &keep.iter().map(|&i| truth[i]).collect::<Vec<_>>(),
    );
    assert!(rms * 4.0 < init_rms, "rms {rms}° vs init {init_rms}°");
}
