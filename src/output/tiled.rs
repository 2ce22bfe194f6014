//! Very large outputs with bounded memory: feather blending row band by row band.

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::imaging::image::RgbaImage;
use crate::output::projection::{output_size, RenderOptions};
use crate::output::warp::{for_rows, Warper};

/// Tiled feather render with bounded memory: renders `tile_rows` output rows at a time into a reused
/// RGBA8 buffer and hands each band to `sink(first_row, rgba_rows)`. Besides the input photos, the
/// only allocation is that one band (`4·W·tile_rows` bytes): no full-size float copy. Returns the
/// output size. Pixel for pixel the same as [`crate::output::feather::render`] (feather).
pub fn render_tiled(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    tile_rows: usize,
    sink: &mut dyn FnMut(usize, &[u8]) -> Result<()>,
) -> Result<(usize, usize)> {
    let wp = Warper::new(images, cams, opts)?;
    let (w, h) = (wp.width, wp.height);
    let tile_rows = tile_rows.clamp(1, h);
    let mut band = vec![0u8; w * 4 * tile_rows];
    let mut y0 = 0;
    while y0 < h {
        let rows = tile_rows.min(h - y0);
        let buf = &mut band[..w * 4 * rows];
        for_rows(buf, w * 4, |dy, line| wp.feather_row(y0 + dy, line));
        sink(y0, buf)?;
        y0 += rows;
    }
    Ok((w, h))
}

/// A packed RGB8 mosaic from [`render_tiled_rgb`].
#[derive(Clone, Debug)]
pub struct RgbMosaic {
    /// `3·width·height` bytes, row-major, uncovered pixels black.
    pub rgb: Vec<u8>,
    pub width: usize,
    pub height: usize,
    /// Covered rows `[top, bottom)` (empty when nothing is covered).
    pub rows: (usize, usize),
}

/// [`render_tiled`] into one packed RGB8 buffer (`3·W·H` bytes, uncovered pixels black), ready for
/// `pipeline::codec::encode_rgb_jpeg_with_gpano`; also returns the covered row range `[top, bottom)`
/// for cropping a partial sphere.
pub fn render_tiled_rgb(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    tile_rows: usize,
) -> Result<RgbMosaic> {
    let (w, h) = output_size(cams, opts);
    let bytes = w
        .checked_mul(h)
        .and_then(|v| v.checked_mul(3))
        .ok_or_else(|| Error::BadOption(format!("{w}×{h} output is too large")))?;
    let mut rgb = Vec::new();
    rgb.try_reserve_exact(bytes).map_err(|_| {
        Error::BadOption(format!(
            "not enough memory for a {w}×{h} RGB mosaic ({} MB); choose a smaller width",
            bytes >> 20
        ))
    })?;
    let (mut top, mut bottom) = (h, 0);
    render_tiled(images, cams, opts, tile_rows, &mut |y0, band| {
        for (dy, line) in band.chunks_exact(w * 4).enumerate() {
            let mut covered = false;
            for p in line.chunks_exact(4) {
                rgb.extend_from_slice(&p[..3]);
                covered |= p[3] > 0;
            }
            if covered {
                top = top.min(y0 + dy);
                bottom = bottom.max(y0 + dy + 1);
            }
        }
        Ok(())
    })?;
    Ok(RgbMosaic {
        rgb,
        width: w,
        height: h,
        rows: (top.min(bottom), bottom),
    })
}

/// The covered rows of the feather mosaic ([`render_tiled`] band by band): an RGBA strip of the
/// full width holding rows `[top, top + strip.height)`, and `top`. Uncovered rows above and below
/// are never stored, so a partial sphere at the photos' own scale (a 28 000-pixel-wide mosaic of
/// a pan whose covered rows are a fifth of it) needs the strip and one band, not the sphere.
pub fn render_tiled_covered(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    tile_rows: usize,
) -> Result<(RgbaImage, usize)> {
    let (w, _) = output_size(cams, opts);
    let mut data: Vec<u8> = Vec::new();
    let (mut top, mut kept_rows, mut covered_rows) = (None, 0usize, 0usize);
    render_tiled(images, cams, opts, tile_rows, &mut |y0, band| {
        for (dy, line) in band.chunks_exact(w * 4).enumerate() {
            let covered = line.chunks_exact(4).any(|p| p[3] > 0);
            if top.is_none() && !covered {
                continue;
            }
            top.get_or_insert(y0 + dy);
            data.try_reserve(line.len()).map_err(|_| {
                Error::BadOption(format!(
                    "not enough memory for the covered rows of a {w}-pixel-wide mosaic; choose a \
                     smaller --width"
                ))
            })?;
            data.extend_from_slice(line);
            kept_rows += 1;
            if covered {
                covered_rows = kept_rows;
            }
        }
        Ok(())
    })?;
    data.truncate(covered_rows * w * 4);
    let strip = RgbaImage {
        width: w,
        height: covered_rows,
        data,
    };
    Ok((strip, top.unwrap_or(0)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::grid::Grid;
    use crate::output::projection::Projection;
    use crate::synth::{synth_set, ProceduralScene, SynthOptions};

    #[test]
    fn the_covered_strip_is_the_covered_rows_of_the_whole_render() {
        let o = SynthOptions {
            width: 64,
            height: 48,
            hfov_deg: 70.0,
            supersample: 1,
            ..Default::default()
        };
        let set = synth_set(
            &ProceduralScene { seed: 2 },
            &Grid::parse("0:6").unwrap(),
            &o,
        )
        .unwrap();
        let opts = RenderOptions {
            width: 256,
            projection: Projection::Equirectangular,
        };
        let whole = crate::output::feather::render(&set.images, &set.truth, &opts).unwrap();
        let (strip, top) = render_tiled_covered(&set.images, &set.truth, &opts, 7).unwrap();
        let row_covered = |y: usize| {
            whole.data[y * 256 * 4..(y + 1) * 256 * 4]
                .chunks_exact(4)
                .any(|p| p[3] > 0)
        };
        let first = (0..128).find(|&y| row_covered(y)).unwrap();
        let last = (0..128).rev().find(|&y| row_covered(y)).unwrap();
        assert!(
            first > 0 && last < 127,
            "a one-row pan leaves the poles uncovered"
        );
        assert_eq!(
            (top, strip.height, strip.width),
            (first, last + 1 - first, 256)
        );
        assert_eq!(
            strip.data[..],
            whole.data[first * 256 * 4..(last + 1) * 256 * 4]
        );
    }
}
