//! The small synthetic pan several integration tests start from.

use spheremosaic::graph::Grid;
use spheremosaic::synth::{synth_set, ProceduralScene, SynthOptions, SynthSet};

/// Views on `grid` of procedural scene `scene` (hfov 60, 320×240) with their 2° / 5 % start.
pub fn pan_on(grid: &str, scene: u64) -> SynthSet {
    let o = SynthOptions {
        width: 320,
        height: 240,
        hfov_deg: 60.0,
        init_rot_deg: 2.0,
        init_f_pct: 5.0,
        seed: 5,
        ..Default::default()
    };
    synth_set(
        &ProceduralScene { seed: scene },
        &Grid::parse(grid).unwrap(),
        &o,
    )
    .unwrap()
}
