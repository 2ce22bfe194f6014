//! Plain-sky photos still left out at the end, placed by the sky's brightness (issue 16, "just
//! the photos"): a view near the sun goes where its brightness fits, within a degree, named as
//! placed so; the photos placed by their detail do not move. Synthetic scene only.

use glam::DVec3;
use spheremosaic::align::AlignOptions;
use spheremosaic::cameras::{Method, Placement};
use spheremosaic::geometry::rotation::retract;
use spheremosaic::graph::Grid;
use spheremosaic::pipeline::align;
use spheremosaic::synth::{
    pairwise_rotation_error_deg, synth_set, ProceduralScene, Scene, SynthOptions,
};

/// Textured ground below the horizon, a plain sky above it: darker upwards, lighter
/// towards a sun at yaw 90°, 30° up (world: x right, y down, z forward at yaw 0).
struct SkyOverGround(ProceduralScene);

impl Scene for SkyOverGround {
    fn color(&self, d: DVec3) -> [f32; 3] {
        let d = d.normalize();
        let elevation = (-d.y).asin().to_degrees();
        if elevation < 0.0 {
            return self.0.color(d);
        }
        let (y, e) = (90f64.to_radians(), 30f64.to_radians());
        let sun = DVec3::new(y.sin() * e.cos(), -e.sin(), y.cos() * e.cos());
        let b = 0.5 + 0.3 * (1.0 - elevation / 90.0) + 0.4 * ((1.0 + d.dot(sun)) / 2.0).powi(8);
        [(110.0 * b) as f32, (150.0 * b) as f32, (230.0 * b) as f32]
    }
}

/// Why the placement from the photos alone leaves a plain view out.
const WHY: &str = "too little detail to match: 0 % of it has texture (plain sky, haze or blur)";

#[test]
fn plain_sky_views_left_out_are_placed_by_their_brightness_and_named() {
    let o = SynthOptions {
        width: 320,
        height: 240,
        hfov_deg: 60.0,
        init_rot_deg: 1.0,
        init_f_pct: 1.0,
        seed: 7,
        noise: 1.0,
        ..Default::default()
    };
    let grid = Grid::parse("0:8,34:6").unwrap();
    let set = synth_set(&SkyOverGround(ProceduralScene { seed: 4 }), &grid, &o).unwrap();
    // The upper row (photos 8–13) is all sky: left out by the start, far from where it belongs.
    let sky: Vec<usize> = (8..14).collect();
    let mut start = set.init.clone();
    for &i in &sky {
        let e = &mut start.images[i];
        e.q = retract(e.q, DVec3::new(0.2, 0.4, 0.1));
        e.placement = Placement::Unplaced(WHY.to_string());
    }
    let lumas = set.images.iter().map(|i| i.luminance()).collect();
    let cams = align(
        lumas,
        &start,
        Method::Global,
        &AlignOptions::default(),
        |_| true,
    )
    .unwrap();
    let shaded: Vec<usize> = sky
        .iter()
        .copied()
        .filter(|&i| cams.report.placed_by_shading.contains(&cams.images[i].name))
        .collect();
    assert!(!shaded.is_empty(), "{:?}", cams.images[9].placement);
    let ground: Vec<usize> = (0..8).collect();
    let rms = |photos: &[usize]| {
        let est: Vec<_> = photos.iter().map(|&i| cams.images[i].q).collect();
        let tru: Vec<_> = photos.iter().map(|&i| set.truth.images[i].q).collect();
        pairwise_rotation_error_deg(&est, &tru)
    };
    // (Half sky, the ground row holds to a few hundredths by its detail, as without this stage.)
    assert!(rms(&ground).0 < 0.05, "ground {:?}", rms(&ground));
    for &i in &shaded {
        let both: Vec<usize> = ground.iter().copied().chain([i]).collect();
        let (_, max) = rms(&both);
        assert!(cams.images[i].is_placed());
        assert!(max < 1.0, "{} {max}°", cams.images[i].name);
    }
    for &i in sky.iter().filter(|i| !shaded.contains(i)) {
        let why = cams.images[i].placement.reason().expect("left out");
        assert!(why.contains("placed by its brightness"), "{why}");
    }
    let v = cams.report.verdict.as_ref().unwrap();
    assert!(v
        .reasons
        .iter()
        .any(|r| r.message.contains("brightness of the sky alone")));
}
