//! Feather blending: the weighted average of the photos, weights falling linearly to 0 at each
//! photo's border; transparent where no photo covers. The whole mosaic, into a caller's buffer, or
//! one window of it (a 100 % crop).

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::imaging::image::RgbaImage;
use crate::output::projection::{output_size, RenderOptions};

/// Renders the mosaic of `images` (same order as `cams.images`).
pub fn render(images: &[RgbaImage], cams: &CameraSet, opts: &RenderOptions) -> Result<RgbaImage> {
    let (w, h) = output_size(cams, opts);
    let mut out = RgbaImage {
        width: w,
        height: h,
        data: vec![0; w * h * 4],
    };
    render_into(images, cams, opts, &mut out)?;
    Ok(out)
}

/// [`render`] into a caller's image of size [`output_size`].
pub fn render_into(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    out: &mut RgbaImage,
) -> Result<()> {
    cams.check_count(images.len())?;
    let (w, h) = output_size(cams, opts);
    if (out.width, out.height) != (w, h) || out.data.len() != w * h * 4 {
        return Err(Error::BadOption(format!(
            "output buffer is {}×{} ({} bytes) but {w}×{h} RGBA ({} bytes) is needed",
            out.width,
            out.height,
            out.data.len(),
            w * h * 4
        )));
    }
    if w * h > 1 << 30 {
        return Err(Error::BadOption(format!(
            "{w}×{h} is too large to render in one piece"
        )));
    }
    // The per-pixel projection and feather weights live in one place, shared with the blends.
    let warper = crate::output::warp::Warper::new(images, cams, opts)?;
    crate::output::warp::for_rows(&mut out.data, w * 4, |y, line| warper.feather_row(y, line));
    Ok(())
}

/// The window `[x0, x0 + w) × [y0, y0 + h)` of the mosaic [`render`] would draw at `opts.width`,
/// feather-blended: 100 % crops of seams from photos whose full mosaic would not fit in memory
/// (a 10-Mpixel photo at its own scale needs a mosaic ~27 000 pixels wide).
pub fn render_region(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    [x0, y0, w, h]: [usize; 4],
) -> Result<RgbaImage> {
    cams.check_count(images.len())?;
    let (fw, fh) = output_size(cams, opts);
    if w == 0 || h == 0 || x0 + w > fw || y0 + h > fh || w * h > 1 << 28 {
        return Err(Error::BadOption(format!(
            "region {w}×{h} at ({x0}, {y0}) does not fit in the {fw}×{fh} mosaic (or is too large)"
        )));
    }
    let warper = crate::output::warp::Warper::new(images, cams, opts)?;
    let mut out = RgbaImage {
        width: w,
        height: h,
        data: vec![0; w * h * 4],
    };
    crate::output::warp::for_rows(&mut out.data, w * 4, |j, line| {
        warper.feather_span(y0 + j, x0, line)
    });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::grid::Grid;
    use crate::output::projection::Projection;
    use crate::synth::{synth_set, ProceduralScene, Scene, SynthOptions};

    #[test]
    fn equirect_of_true_cameras_reproduces_the_scene() {
        let scene = ProceduralScene { seed: 5 };
        let grid = Grid::parse("0:6").unwrap();
        let o = SynthOptions {
            width: 96,
            height: 72,
            hfov_deg: 90.0,
            supersample: 1,
            ..Default::default()
        };
        let set = synth_set(&scene, &grid, &o).unwrap();
        let out = render(
            &set.images,
            &set.truth,
            &RenderOptions {
                width: 256,
                projection: Projection::Equirectangular,
            },
        )
        .unwrap();
        assert_eq!((out.width, out.height), (256, 128));
        // On the horizon every direction is covered and matches the scene closely.
        let mut err = 0.0;
        let mut n = 0;
        for x in (0..256).step_by(7) {
            let y = 64;
            let lon = ((x as f64 + 0.5) / 256.0 - 0.5) * std::f64::consts::TAU;
            let lat = (0.5 - (y as f64 + 0.5) / 128.0) * std::f64::consts::PI;
            let d = glam::DVec3::new(lat.cos() * lon.sin(), -lat.sin(), lat.cos() * lon.cos());
            let want = scene.color(d);
            let px = &out.data[(y * 256 + x) * 4..][..4];
            assert_eq!(px[3], 255);
            err += (0..3).map(|c| (px[c] as f32 - want[c]).abs()).sum::<f32>() / 3.0;
            n += 1;
        }
        assert!(err / (n as f32) < 25.0, "mean abs error {}", err / n as f32);
        // The poles are not covered by a single ±37° row: transparent.
        assert_eq!(out.data[3], 0);
    }

    #[test]
    fn cylindrical_height_follows_coverage_and_bad_buffers_error() {
        let grid = Grid::parse("0:4").unwrap();
        let o = SynthOptions {
            width: 32,
            height: 24,
            hfov_deg: 100.0,
            supersample: 1,
            ..Default::default()
        };
        let set = synth_set(&ProceduralScene { seed: 1 }, &grid, &o).unwrap();
        let opts = RenderOptions {
            width: 200,
            projection: Projection::Cylindrical,
        };
        let (w, h) = output_size(&set.truth, &opts);
        assert_eq!(w, 200);
        assert!(h > 20 && h < 100, "{h}");
        let mut small = RgbaImage {
            width: 10,
            height: 10,
            data: vec![0; 400],
        };
        assert!(render_into(&set.images, &set.truth, &opts, &mut small).is_err());
        // A region equals the same window of the full feather render.
        let full = render(&set.images, &set.truth, &opts).unwrap();
        let crop = render_region(&set.images, &set.truth, &opts, [37, 5, 50, 9]).unwrap();
        for j in 0..9 {
            let a = &full.data[((5 + j) * w + 37) * 4..][..50 * 4];
            assert_eq!(&crop.data[j * 50 * 4..][..50 * 4], a, "row {j}");
        }
        assert!(render_region(&set.images, &set.truth, &opts, [190, 0, 20, 5]).is_err());
        assert!(render_region(&set.images, &set.truth, &opts, [0, 0, 0, 5]).is_err());
        assert!(render(&set.images[..2], &set.truth, &opts).is_err());
    }
}
