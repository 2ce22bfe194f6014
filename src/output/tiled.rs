//! Very large outputs with bounded memory, row band by row band: feather blending, and
//! multi-band blending across seams.
//!
//! **Tiled multi-band.** The seams are found once for the whole mosaic at the working scale
//! ([`WorkingSeams`]); then each band of rows is blended as a plane of its own
//! ([`Warper::window`]): the band plus [`MARGIN_UNITS`] units of `2^levels` rows above and below
//! (the reach of the coarsest levels), over the covered columns plus a margin, with the levels of
//! the whole mosaic. Only the band's rows are kept. Bands start at multiples of `2^levels`, so
//! every band's pyramid levels fall on the whole mosaic's pixel grid; one band covering
//! everything is pixel for pixel the whole render.

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::imaging::image::RgbaImage;
use crate::output::blend::{Blend, MULTIBAND_WHOLE_PIXELS};
use crate::output::covered::{COVERED_BYTES_PER_PIXEL, COVERED_MAX_PIXELS};
use crate::output::multiband::{
    auto_levels, covered_window, multiband_labelled, nearest_labels, Covered,
};
use crate::output::projection::{output_size, RenderOptions};
use crate::output::seams::{Seams, WorkingSeams};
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

/// Rows of margin above and below each band of a tiled multi-band render, in units of
/// `2^levels` (the coarsest level's pixel).
pub(crate) const MARGIN_UNITS: usize = 1;
/// Rows of each band of a tiled feather render of the covered rows.
pub const FEATHER_BAND_ROWS: usize = 64;
/// The pixels of each band's plane in a tiled multi-band render (about 30 bytes each): 16 M.
pub const TILE_PIXELS: usize = 1 << 24;
/// Columns of margin either side of the covered columns, in the same units: more than a photo's
/// pyramid windows grow over all levels (2 coarse pixels per level), so none wraps around.
const SIDE_UNITS: usize = 5;

/// Tiled multi-band render with bounded memory: the covered rows of the mosaic in bands whose
/// planes (band, margins and covered columns) hold about `plane_pixels` pixels, each handed to
/// `sink(first_row, rgba_rows)` at the mosaic's full width (uncovered pixels transparent). Rows
/// above and below the covered ones are not rendered. Returns the output size.
pub fn render_multiband_tiled(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    seams: Seams,
    plane_pixels: usize,
    sink: &mut dyn FnMut(usize, &[u8]) -> Result<()>,
) -> Result<(usize, usize)> {
    render_multiband_tiled_with(images, cams, opts, seams, plane_pixels, MARGIN_UNITS, sink)
}

/// [`render_multiband_tiled`] with `margin` units of rows above and below each band.
pub(crate) fn render_multiband_tiled_with(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    seams: Seams,
    plane_pixels: usize,
    margin: usize,
    sink: &mut dyn FnMut(usize, &[u8]) -> Result<()>,
) -> Result<(usize, usize)> {
    let (w, _) = output_size(cams, opts);
    let mut line = Vec::new();
    multiband_bands(images, cams, opts, seams, plane_pixels, margin, &mut |b| {
        sink(b.y0, b.full_width(w, &mut line))
    })
}

/// One band of a tiled multi-band render: its rows from `y0`, `cols` columns wide from column
/// `x0` (wrapping at ±180°), RGBA; the mosaic's other columns are uncovered. `done`: the
/// fraction of the covered rows rendered with it.
struct Band<'a> {
    y0: usize,
    x0: usize,
    cols: usize,
    rgba: &'a [u8],
    done: f64,
}

impl Band<'_> {
    /// The band's rows at the mosaic's full width `w` (uncovered pixels transparent), in `line`.
    fn full_width<'l>(&self, w: usize, line: &'l mut Vec<u8>) -> &'l [u8] {
        let rows = self.rgba.len() / (self.cols * 4);
        line.clear();
        line.resize(w * 4 * rows, 0);
        // The plane's columns start at x0 and may wrap at ±180°: at most two runs of the row.
        let (x0, cols) = (self.x0, self.cols);
        let first = cols.min(w - x0);
        for (row, src) in line
            .chunks_exact_mut(w * 4)
            .zip(self.rgba.chunks_exact(cols * 4))
        {
            row[x0 * 4..(x0 + first) * 4].copy_from_slice(&src[..first * 4]);
            row[..(cols - first) * 4].copy_from_slice(&src[first * 4..]);
        }
        line
    }
}

/// The bands of a tiled multi-band render ([`render_multiband_tiled_with`]), each handed to
/// `sink` at its plane's columns. Returns the output size.
fn multiband_bands(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    seams: Seams,
    plane_pixels: usize,
    margin: usize,
    sink: &mut dyn FnMut(Band) -> Result<()>,
) -> Result<(usize, usize)> {
    RenderOptions::check_width(opts.width, false)?;
    let (w, h) = output_size(cams, opts);
    let levels = auto_levels(h);
    let unit = 1usize << levels;
    let Some([x0, cols, top, bottom]) = covered_extent(images, cams, opts, unit)? else {
        return Ok((w, h));
    };
    let working = match seams {
        Seams::Optimal => Some(WorkingSeams::new(images, cams, opts)?),
        Seams::Nearest => None,
    };
    let m = margin * unit;
    let rows = (plane_pixels / cols).saturating_sub(2 * m) / unit * unit;
    let band_rows = rows.max(unit);
    let mut y0 = top;
    while y0 < bottom {
        let y1 = (y0 + band_rows).min(bottom);
        // Whole units of rows, so that each level of the plane is exactly half the one below.
        let pa = y0.saturating_sub(m);
        let pb = (pa + (y1 + m - pa).next_multiple_of(unit)).min(h);
        let wp = Warper::window(images, cams, opts, [x0, pa, cols, pb - pa])?;
        let (mut label, cover) = nearest_labels(&wp);
        if let Some(ws) = &working {
            ws.apply(&wp, &mut label);
        }
        let exclusion = working.as_ref().map(|ws| &ws.exclusion);
        let plane = multiband_labelled(&wp, &label, exclusion, &cover, levels)?;
        drop(label);
        sink(Band {
            y0,
            x0,
            cols,
            rgba: &plane.data[(y0 - pa) * cols * 4..(y1 - pa) * cols * 4],
            done: (y1 - top) as f64 / (bottom - top) as f64,
        })?;
        y0 = y1;
    }
    Ok((w, h))
}

/// The part of the `opts` mosaic any photo covers ([`covered_window`]), grown by a margin and
/// aligned to `unit` (`2^levels`): `[first column, columns, first row, end row]`, the columns
/// wrapping at ±180° (all of them when the margins meet); `None` when no photo covers anything.
fn covered_extent(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    unit: usize,
) -> Result<Option<[usize; 4]>> {
    let (w, _) = output_size(cams, opts);
    Ok(covered_window(images, cams, opts)?.map(|c| extent_of(c, w, unit)))
}

/// [`covered_extent`] of the covered part `c` of a `w`-wide mosaic.
fn extent_of(c: Covered, w: usize, unit: usize) -> [usize; 4] {
    let top = c.top / unit * unit;
    let side = SIDE_UNITS * unit;
    let (x0, cols) = if c.cols + 2 * side >= w {
        (0, w)
    } else {
        let lo = (c.x0 + w - side) % w / unit * unit;
        let cols = (c.cols + 2 * side + unit).next_multiple_of(unit);
        if cols >= w {
            (0, w)
        } else {
            (lo, cols)
        }
    };
    [x0, cols, top, c.bottom.max(top + 1)]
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
/// `done(fraction)` after each band.
pub fn render_tiled_covered(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    tile_rows: usize,
    done: &mut dyn FnMut(f64),
) -> Result<(RgbaImage, usize)> {
    let (w, h) = output_size(cams, opts);
    let mut strip = CoveredStrip::default();
    render_tiled(images, cams, opts, tile_rows, &mut |y0, band| {
        strip.push(y0, 0, w, band)?;
        done((y0 + band.len() / (w * 4)) as f64 / h as f64);
        Ok(())
    })?;
    let (img, top, _) = strip.finish(w);
    Ok((img, top))
}

/// [`render_tiled_covered`] blended multi-band across `seams`, in bands of about `plane_pixels`
/// ([`render_multiband_tiled`]); the strip holds only the bands' columns (the covered ones and a
/// margin) unless they wrap around at ±180°. Returns the strip, its first row and its first
/// column; `done(fraction of the covered rows)` after each band.
pub fn render_multiband_covered(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    seams: Seams,
    plane_pixels: usize,
    done: &mut dyn FnMut(f64),
) -> Result<(RgbaImage, usize, usize)> {
    let (w, _) = output_size(cams, opts);
    let mut strip = CoveredStrip::default();
    let mut line = Vec::new();
    multiband_bands(
        images,
        cams,
        opts,
        seams,
        plane_pixels,
        MARGIN_UNITS,
        &mut |b| {
            if b.x0 + b.cols <= w {
                strip.push(b.y0, b.x0, b.cols, b.rgba)?;
            } else {
                strip.push(b.y0, 0, w, b.full_width(w, &mut line))?;
            }
            done(b.done);
            Ok(())
        },
    )?;
    Ok(strip.finish(w))
}

/// The covered rows of a mosaic whose bands arrive in order, each `width` columns wide from
/// column `x0` (the same for every band): rows before the first covered one and after the last
/// are not kept.
#[derive(Default)]
struct CoveredStrip {
    data: Vec<u8>,
    /// First row kept, and the band's columns.
    top: Option<usize>,
    x0: usize,
    width: usize,
    kept_rows: usize,
    covered_rows: usize,
}

impl CoveredStrip {
    fn push(&mut self, y0: usize, x0: usize, width: usize, band: &[u8]) -> Result<()> {
        for (dy, line) in band.chunks_exact(width * 4).enumerate() {
            let covered = line.chunks_exact(4).any(|p| p[3] > 0);
            if self.top.is_none() && !covered {
                continue;
            }
            self.top.get_or_insert(y0 + dy);
            (self.x0, self.width) = (x0, width);
            self.data.try_reserve(line.len()).map_err(|_| {
                Error::BadOption(format!(
                    "not enough memory for the covered rows of a mosaic {width} pixels wide; \
                     choose a smaller --width"
                ))
            })?;
            self.data.extend_from_slice(line);
            self.kept_rows += 1;
            if covered {
                self.covered_rows = self.kept_rows;
            }
        }
        Ok(())
    }

    /// The strip (`w` wide when nothing is covered), its first row and its first column.
    fn finish(mut self, w: usize) -> (RgbaImage, usize, usize) {
        let width = if self.top.is_some() { self.width } else { w };
        self.data.truncate(self.covered_rows * width * 4);
        let strip = RgbaImage {
            width,
            height: self.covered_rows,
            data: self.data,
        };
        (strip, self.top.unwrap_or(0), self.x0)
    }
}

/// What a covered render ([`render_multiband_covered`], [`render_tiled_covered`], or a whole
/// mosaic cropped) of the `opts` mosaic holds at most, and roughly where the photos are, so that
/// a front end can say so, or choose a smaller width, before it starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CoveredCost {
    /// The photos' bounding box `[x, y, w, h]` in mosaic pixels, measured on a copy at most 1024
    /// wide (so a few pixels generous); the whole width when it wraps at ±180°. `None`: nothing
    /// is covered.
    pub covered: Option<[usize; 4]>,
    /// Peak bytes of the render's own buffers (not counting the photos): for multi-band
    /// [`COVERED_BYTES_PER_PIXEL`] a pixel of the covered window up to [`COVERED_MAX_PIXELS`],
    /// beyond it about 30 a pixel of one plane (the whole mosaic up to 2²⁵ pixels, else one
    /// band) plus the covered rows at full width, 4 bytes a pixel.
    pub bytes: u64,
}

/// The [`CoveredCost`] of rendering `opts` with `blend`.
pub fn covered_cost(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    blend: Blend,
) -> Result<CoveredCost> {
    let (w, h) = output_size(cams, opts);
    let window = covered_window(images, cams, opts)?;
    let covered = window.map(|c| {
        let (x, cols) = if c.x0 + c.cols > w {
            (0, w)
        } else {
            (c.x0, c.cols)
        };
        [x, c.top, cols, c.bottom - c.top]
    });
    let rows = covered.map_or(0, |c| c[3]) as u64;
    let (w64, whole) = (w as u64, (w * h) as u64);
    // A multi-band strip keeps the bands' columns (the covered ones and a margin) unless they wrap.
    let band_cols = match window.map(|c| extent_of(c, w, 1 << auto_levels(h))) {
        Some([x0, cols, ..]) if x0 + cols <= w => cols as u64,
        _ => w64,
    };
    let plane = window.map(|c| crate::output::covered::plane_of(c, w, h));
    let plane_pixels = plane.map_or(0, |p| (p[2] * p[3]) as u64);
    let bytes = match blend {
        Blend::MultiBand if plane_pixels > 0 && plane_pixels <= COVERED_MAX_PIXELS as u64 => {
            COVERED_BYTES_PER_PIXEL * plane_pixels
        }
        Blend::MultiBand if w * h <= MULTIBAND_WHOLE_PIXELS => 30 * whole,
        Blend::MultiBand => 30 * (TILE_PIXELS as u64).min(whole) + 4 * band_cols * rows,
        Blend::Feather if w * h <= MULTIBAND_WHOLE_PIXELS => 4 * whole,
        Blend::Feather => 4 * w64 * (rows + FEATHER_BAND_ROWS as u64),
    };
    Ok(CoveredCost { covered, bytes })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::graph::grid::Grid;
    use crate::output::blend::Blend;
    use crate::output::projection::Projection;
    use crate::synth::{synth_set, ProceduralScene, SynthOptions, SynthSet};

    /// A ring of six photos with exposure differences (so the low frequencies matter); with
    /// the photos `left_out` unplaced, a partial pan (photos 2–4 kept: across ±180°). At these
    /// sizes the side margins reach around the sphere, so the bands keep every column.
    fn ring(left_out: &[usize]) -> (Vec<RgbaImage>, CameraSet) {
        let mut set = views("0:6", 96, 72, 90.0, 5);
        for (i, img) in set.images.iter_mut().enumerate() {
            let g = [1.0, 0.8, 1.2, 0.9, 1.1, 0.85][i];
            for p in img.data.chunks_exact_mut(4) {
                for c in &mut p[..3] {
                    *c = (*c as f32 * g).min(255.0) as u8;
                }
            }
        }
        for &i in left_out {
            set.truth.images[i].placement = crate::cameras::Placement::Unplaced("left out".into());
        }
        (set.images, set.truth)
    }

    /// `grid`'s views of the procedural scene `seed`, `width × height` at `hfov_deg`.
    pub(crate) fn views(
        grid: &str,
        width: usize,
        height: usize,
        hfov_deg: f64,
        seed: u64,
    ) -> SynthSet {
        let o = SynthOptions {
            width,
            height,
            hfov_deg,
            supersample: 1,
            ..Default::default()
        };
        synth_set(&ProceduralScene { seed }, &Grid::parse(grid).unwrap(), &o).unwrap()
    }

    fn opts(width: usize) -> RenderOptions {
        RenderOptions {
            width,
            projection: Projection::Equirectangular,
        }
    }

    /// The tiled render's bands assembled into one image.
    fn tiled(
        (images, cams): &(Vec<RgbaImage>, CameraSet),
        opts: &RenderOptions,
        seams: Seams,
        plane_pixels: usize,
        margin: usize,
    ) -> (RgbaImage, Vec<usize>) {
        let (w, h) = output_size(cams, opts);
        let mut img = RgbaImage {
            width: w,
            height: h,
            data: vec![0; w * h * 4],
        };
        let mut bands = Vec::new();
        render_multiband_tiled_with(
            images,
            cams,
            opts,
            seams,
            plane_pixels,
            margin,
            &mut |y0, rows| {
                bands.push(y0);
                img.data[y0 * w * 4..][..rows.len()].copy_from_slice(rows);
                Ok(())
            },
        )
        .unwrap();
        (img, bands)
    }

    #[test]
    fn one_band_with_the_whole_height_is_the_whole_multiband_render() {
        let set = ring(&[]);
        let o = opts(512);
        for seams in [Seams::Nearest, Seams::Optimal] {
            let whole =
                crate::output::render_with_seams(&set.0, &set.1, &o, Blend::MultiBand, seams)
                    .unwrap();
            // 512 × 256 has 5 levels: 8 units of 32 rows reach both poles.
            let (one, bands) = tiled(&set, &o, seams, usize::MAX / 2, 8);
            assert_eq!(bands.len(), 1);
            assert!(one.data == whole.data, "{seams:?}");
        }
    }

    #[test]
    fn bands_with_a_unit_of_margin_match_the_whole_render_to_a_level_or_two() {
        for left_out in [&[][..], &[3, 4, 5], &[0, 1, 5]] {
            let partial = !left_out.is_empty();
            let set = ring(left_out);
            let o = opts(512);
            let whole = crate::output::render_with_seams(
                &set.0,
                &set.1,
                &o,
                Blend::MultiBand,
                Seams::Optimal,
            )
            .unwrap();
            // Bands of one unit (32 rows): every band boundary in the covered rows.
            let (img, bands) = tiled(&set, &o, Seams::Optimal, 1, MARGIN_UNITS);
            assert!(bands.len() >= 3, "{bands:?}");
            let (mut max, mut sum, mut n) = (0u8, 0u64, 0u64);
            for (p, q) in whole.data.chunks_exact(4).zip(img.data.chunks_exact(4)) {
                assert_eq!(p[3], q[3], "the same pixels are covered");
                if p[3] > 0 {
                    for k in 0..3 {
                        let d = p[k].abs_diff(q[k]);
                        max = max.max(d);
                        sum += d as u64;
                        n += 1;
                    }
                }
            }
            let mean = sum as f64 / n as f64;
            assert!(
                max <= 3 && mean < 0.15,
                "partial {partial}: max {max}, mean {mean}"
            );
            // Without the margin the bands' edges show.
            let (bare, _) = tiled(&set, &o, Seams::Optimal, 1, 0);
            let worst = whole
                .data
                .iter()
                .zip(&bare.data)
                .map(|(a, b)| a.abs_diff(*b))
                .max()
                .unwrap();
            assert!(worst > max, "partial {partial}: {worst} vs {max}");
        }
    }

    #[test]
    fn the_covered_strip_is_the_covered_rows_of_the_whole_render() {
        let set = views("0:6", 64, 48, 70.0, 2);
        let opts = RenderOptions {
            width: 256,
            projection: Projection::Equirectangular,
        };
        let whole = crate::output::feather::render(&set.images, &set.truth, &opts).unwrap();
        let (strip, top) =
            render_tiled_covered(&set.images, &set.truth, &opts, 7, &mut |_| ()).unwrap();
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

    #[test]
    fn the_multiband_strip_keeps_the_band_columns_of_the_whole_render() {
        // Two 50° photos of a 75° pan at 2048 wide: the side margins (5 units of 2^7 pixels)
        // leave columns uncovered on both sides, so the strip is narrower than the mosaic.
        let set = views("0:2:0:25", 96, 72, 50.0, 4);
        let o = opts(2048);
        let (whole, bands) = tiled(
            &(set.images.clone(), set.truth.clone()),
            &o,
            Seams::Optimal,
            1 << 16,
            MARGIN_UNITS,
        );
        assert!(bands.len() >= 2, "{bands:?}");
        let mut done = Vec::new();
        let (strip, top, left) = render_multiband_covered(
            &set.images,
            &set.truth,
            &o,
            Seams::Optimal,
            1 << 16,
            &mut |f| done.push(f),
        )
        .unwrap();
        assert_eq!(done.len(), bands.len());
        assert!(
            done.windows(2).all(|d| d[0] < d[1]) && done.last() == Some(&1.0),
            "{done:?}"
        );
        let w = whole.width;
        assert!(
            left > 0 && strip.width < w,
            "{}×{} from column {left}",
            strip.width,
            strip.height
        );
        let at = |x: usize, y: usize| &whole.data[(y * w + x) * 4..][..4];
        for y in 0..whole.height {
            for x in 0..w {
                let inside = (top..top + strip.height).contains(&y)
                    && (left..left + strip.width).contains(&x);
                if inside {
                    let p = &strip.data[((y - top) * strip.width + x - left) * 4..][..4];
                    assert_eq!(p, at(x, y), "({x}, {y})");
                } else {
                    assert_eq!(at(x, y)[3], 0, "({x}, {y}) covered outside the strip");
                }
            }
        }
    }
}
