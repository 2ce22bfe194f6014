//! Large-output figure: a tiled feather render straight into an RGB8 buffer, then a GPano JPEG.
//!
//! usage: cargo run --example tiled_render -- [OUT_WIDTH=16384] [PHOTO_WIDTH=4000] [N_PHOTOS=12] [OUT.jpg]
//! Photos are synthetic views (rendered at 1/8 size and enlarged ×8 by pixel replication, so making
//! them is quick); their cameras are exact. Prints wall times and the peak RSS (VmHWM).
use std::time::Instant;

use spheremosaic::formats::xmp::GPano;
use spheremosaic::graph::Grid;
use spheremosaic::imaging::RgbaImage;
use spheremosaic::output::projection::{Projection, RenderOptions};
use spheremosaic::output::render_tiled_rgb;
use spheremosaic::pipeline::codec::encode_rgb_jpeg_with_gpano;
use spheremosaic::synth::{synth_set, ProceduralScene, SynthOptions};

fn vm(key: &str) -> String {
    std::fs::read_to_string("/proc/self/status")
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with(key))
        .map(|l| l.split_whitespace().nth(1).unwrap_or("?").to_string() + " kB")
        .unwrap_or_else(|| "?".into())
}

fn main() -> spheremosaic::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let out_w: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(16384);
    let photo_w: usize = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(4000);
    let n: usize = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(12);
    let out = a
        .get(4)
        .cloned()
        .unwrap_or_else(|| "/tmp/tiled_render.jpg".into());
    let s = 8;
    let (sw, sh) = (photo_w / s, photo_w * 3 / 4 / s);
    let grid = Grid::parse(&format!("-30:{}:0,30:{}:30", n / 2, n - n / 2))?;
    let t0 = Instant::now();
    let small = synth_set(
        &ProceduralScene { seed: 1 },
        &grid,
        &SynthOptions {
            width: sw,
            height: sh,
            hfov_deg: 80.0,
            supersample: 1,
            ..Default::default()
        },
    )?;
    let (w, h) = (sw * s, sh * s);
    let images: Vec<RgbaImage> = small
        .images
        .iter()
        .map(|im| {
            let mut data = vec![0u8; w * h * 4];
            for y in 0..h {
                for x in 0..w {
                    let i = ((y / s) * sw + x / s) * 4;
                    data[(y * w + x) * 4..][..4].copy_from_slice(&im.data[i..i + 4]);
                }
            }
            RgbaImage {
                width: w,
                height: h,
                data,
            }
        })
        .collect();
    let mut cams = small.truth.clone();
    let k = cams.intrinsics;
    cams.intrinsics.f = k.f * s as f64;
    cams.intrinsics.cx = (k.cx + 0.5) * s as f64 - 0.5;
    cams.intrinsics.cy = (k.cy + 0.5) * s as f64 - 0.5;
    for e in &mut cams.images {
        e.width = w;
        e.height = h;
    }
    eprintln!(
        "{} photos {w}×{h} made in {:.1} s; RSS {}",
        images.len(),
        t0.elapsed().as_secs_f64(),
        vm("VmRSS")
    );
    let opts = RenderOptions {
        width: out_w,
        projection: Projection::Equirectangular,
    };
    let t1 = Instant::now();
    let m = render_tiled_rgb(&images, &cams, &opts, 256)?;
    let t_render = t1.elapsed().as_secs_f64();
    eprintln!(
        "render {}×{} (tiles of 256 rows): {t_render:.1} s; peak RSS so far {}",
        m.width,
        m.height,
        vm("VmHWM")
    );
    let t2 = Instant::now();
    let (top, bottom) = m.rows;
    let top = top & !1;
    let bottom = (bottom + (bottom - top) % 2).min(m.height);
    let g = GPano {
        full_width: m.width,
        full_height: m.height,
        cropped_width: m.width,
        cropped_height: bottom - top,
        cropped_left: 0,
        cropped_top: top,
        pose_heading_deg: 0.0,
    };
    let jpeg = encode_rgb_jpeg_with_gpano(
        &m.rgb[top * m.width * 3..bottom * m.width * 3],
        m.width,
        bottom - top,
        &g,
        90,
    )?;
    std::fs::write(&out, &jpeg).map_err(|e| spheremosaic::Error::io(&out, e))?;
    eprintln!(
        "JPEG {}×{} ({} MB) in {:.1} s -> {out}; peak RSS {}",
        m.width,
        bottom - top,
        jpeg.len() >> 20,
        t2.elapsed().as_secs_f64(),
        vm("VmHWM")
    );
    Ok(())
}
