//! Blending the mosaic: feather (as [`crate::render`]) or multi-band (Burt–Adelson Laplacian
//! pyramids), and a tiled feather render with bounded memory for very large outputs.
//!
//! Output frame and pixel grid are those of [`crate::render`]: equirectangular pixel (x, y) of a
//! W×H output looks along `lon = ((x+½)/W − ½)·2π`, `lat = (½ − (y+½)/H)·π`; cylindrical rows are
//! linear in `tan(lat)`. Both are full 360° in longitude, so every pyramid filter wraps at ±180°
//! (columns modulo W) and clamps at the top and bottom rows.
//!
//! **Multi-band.** Each photo gets a binary seam mask (the pixels where its feather weight is the
//! largest) and a validity mask (where it covers). Per photo, a Gaussian pyramid of the
//! validity-premultiplied colour is normalised level by level (holes filled from the coarser level),
//! giving a Laplacian pyramid with no edge at the photo's border; band `l` is accumulated with
//! weight `G_l(seam) · G_l(valid)` and the normalised bands are collapsed. Low frequencies (exposure)
//! thus blend over wide regions, high frequencies (detail) switch at the seam, without ghosting.
//! Memory: f32 RGBA pyramids for the accumulator, the photo being added and its seam mask, plus
//! labels and weights (about 75 bytes per output pixel), so multi-band is limited to 2²⁵ pixels;
//! [`render_tiled`] renders larger outputs with feather blending row band by row band.

use glam::{Mat3, Vec3};

use crate::error::{Error, Result};
use crate::formats::CameraSet;
use crate::image::RgbaImage;
use crate::render::{output_size, Projection, RenderOptions};
use crate::rotation::quat_to_mat;

/// How overlapping photos are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Blend {
    /// Weighted average with weights falling linearly to 0 at each photo's border (fast).
    Feather,
    /// Laplacian-pyramid blending with seam masks (seamless exposure transitions, sharp detail).
    #[default]
    MultiBand,
}

impl std::str::FromStr for Blend {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "feather" => Ok(Self::Feather),
            "multiband" | "multi-band" => Ok(Self::MultiBand),
            _ => Err(Error::BadOption(format!(
                "blend '{s}': use multiband or feather"
            ))),
        }
    }
}

/// Projection of each photo into the output, shared by every blender here.
pub(crate) struct Warper<'a> {
    views: Vec<View<'a>>,
    width: usize,
    height: usize,
    projection: Projection,
    tan_max: f32,
}

struct View<'a> {
    img: &'a RgbaImage,
    r: Mat3,
    axis: Vec3,
    cos_limit: f32,
    f: f32,
    cx: f32,
    cy: f32,
}

/// Highest |tan(latitude)| of any photo corner, capped at 75° (as [`crate::render`] computes it for
/// the cylindrical height).
fn covered_tan_lat(cams: &CameraSet) -> f64 {
    let k = cams.intrinsics;
    let mut t: f64 = 0.1;
    for e in &cams.images {
        let rt = quat_to_mat(e.q).transpose();
        let (w, h) = (e.width as f64, e.height as f64);
        for (u, v) in [
            (0.0, 0.0),
            (w, 0.0),
            (0.0, h),
            (w, h),
            (w / 2.0, 0.0),
            (w / 2.0, h),
        ] {
            let d = rt * k.unproject(u, v);
            t = t.max(d.y.abs() / d.x.hypot(d.z).max(1e-9));
        }
    }
    t.min(75f64.to_radians().tan())
}

impl<'a> Warper<'a> {
    pub(crate) fn new(
        images: &'a [RgbaImage],
        cams: &CameraSet,
        opts: &RenderOptions,
    ) -> Result<Self> {
        if images.len() != cams.images.len() {
            return Err(Error::InvalidCameras(format!(
                "{} images but {} cameras; give one camera per image",
                images.len(),
                cams.images.len()
            )));
        }
        cams.intrinsics.validate()?;
        let k = cams.intrinsics;
        let mut views = Vec::with_capacity(images.len());
        for (img, e) in images.iter().zip(&cams.images) {
            if img.width < 2 || img.height < 2 || img.data.len() != img.width * img.height * 4 {
                return Err(Error::BadImage {
                    name: e.name.clone(),
                    reason: format!("{}×{} RGBA buffer is inconsistent", img.width, img.height),
                });
            }
            let r = quat_to_mat(e.q).as_mat3();
            let s = img.width as f64 / e.width as f64;
            let f = (k.f * s) as f32;
            let half = ((img.width as f32 / 2.0).hypot(img.height as f32 / 2.0) / f).atan();
            views.push(View {
                img,
                r,
                axis: r.transpose() * Vec3::Z,
                cos_limit: (half + 0.01).min(std::f32::consts::FRAC_PI_2).cos(),
                f,
                cx: ((k.cx + 0.5) * s - 0.5) as f32,
                cy: ((k.cy + 0.5) * img.height as f64 / e.height as f64 - 0.5) as f32,
            });
        }
        let (width, height) = output_size(cams, opts);
        Ok(Self {
            views,
            width,
            height,
            projection: opts.projection,
            tan_max: covered_tan_lat(cams) as f32,
        })
    }

    /// Latitude `(sin, cos)` of output row `y`.
    #[inline]
    fn row_lat(&self, y: usize) -> (f32, f32) {
        let h = self.height as f32;
        let lat = match self.projection {
            Projection::Equirectangular => (0.5 - (y as f32 + 0.5) / h) * std::f32::consts::PI,
            Projection::Cylindrical => (self.tan_max * (1.0 - 2.0 * (y as f32 + 0.5) / h)).atan(),
        };
        lat.sin_cos()
    }

    /// World direction of output pixel `(x, y)`, given the row's latitude.
    #[inline]
    fn dir(&self, x: usize, (sl, cl): (f32, f32)) -> Vec3 {
        let lon = ((x as f32 + 0.5) / self.width as f32 - 0.5) * std::f32::consts::TAU;
        let (so, co) = lon.sin_cos();
        Vec3::new(cl * so, -sl, cl * co)
    }

    /// Colour (0–255) and feather weight of photo `i` in direction `d`.
    #[inline]
    fn sample(&self, i: usize, d: Vec3) -> Option<([f32; 3], f32)> {
        let v = &self.views[i];
        if d.dot(v.axis) < v.cos_limit {
            return None;
        }
        let r = v.r * d;
        if r.z <= 1e-6 {
            return None;
        }
        let u = v.f * r.x / r.z + v.cx;
        let vv = v.f * r.y / r.z + v.cy;
        let (iw, ih) = ((v.img.width - 1) as f32, (v.img.height - 1) as f32);
        if !(u >= 0.0 && vv >= 0.0 && u <= iw && vv <= ih) {
            return None;
        }
        let wgt = (1.0 - (2.0 * u / iw - 1.0).abs()) * (1.0 - (2.0 * vv / ih - 1.0).abs()) + 1e-6;
        let c = v.img.bilinear(u, vv)?;
        Some(([c[0], c[1], c[2]], wgt))
    }

    /// Feather-blended RGBA of one output row into `line` (`4·W` bytes), as [`crate::render`].
    fn feather_row(&self, y: usize, line: &mut [u8]) {
        let lat = self.row_lat(y);
        for x in 0..self.width {
            let d = self.dir(x, lat);
            let mut acc = [0.0f32; 3];
            let mut wsum = 0.0f32;
            for i in 0..self.views.len() {
                if let Some((c, w)) = self.sample(i, d) {
                    for k in 0..3 {
                        acc[k] += w * c[k];
                    }
                    wsum += w;
                }
            }
            let px = &mut line[x * 4..x * 4 + 4];
            if wsum > 0.0 {
                for k in 0..3 {
                    px[k] = (acc[k] / wsum + 0.5).clamp(0.0, 255.0) as u8;
                }
                px[3] = 255;
            } else {
                px.copy_from_slice(&[0, 0, 0, 0]);
            }
        }
    }
}

/// Runs `f(y, row)` over the rows of `data` (row length `row_len`), in parallel when enabled.
fn for_rows<T: Send>(data: &mut [T], row_len: usize, f: impl Fn(usize, &mut [T]) + Sync + Send) {
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        data.par_chunks_mut(row_len)
            .enumerate()
            .for_each(|(y, l)| f(y, l));
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    data.chunks_mut(row_len)
        .enumerate()
        .for_each(|(y, l)| f(y, l));
}

/// Renders the mosaic of `images` (same order as `cams.images`) with the chosen blend. Size and
/// projection follow [`crate::render::output_size`]; uncovered pixels are transparent.
pub fn render_blended(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    blend: Blend,
) -> Result<RgbaImage> {
    let (w, h) = output_size(cams, opts);
    if blend == Blend::MultiBand && w * h > 1 << 25 {
        return Err(Error::BadOption(format!(
            "{w}×{h} is too large for multi-band blending (about 75 bytes per pixel, limit 33 \
             megapixels, e.g. 8192×4096); use feather blending or render_tiled for larger outputs"
        )));
    }
    match blend {
        Blend::Feather => crate::render::render(images, cams, opts),
        Blend::MultiBand => multiband(&Warper::new(images, cams, opts)?, 0),
    }
}

/// An f32 RGBA plane (the fourth channel is a weight).
#[derive(Clone)]
struct Plane4 {
    w: usize,
    h: usize,
    d: Vec<[f32; 4]>,
}

impl Plane4 {
    fn new(w: usize, h: usize) -> Self {
        Self {
            w,
            h,
            d: vec![[0.0; 4]; w * h],
        }
    }

    /// 5-tap binomial blur and 2× decimation; columns wrap, rows clamp.
    fn down(&self) -> Plane4 {
        const K: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];
        let (w2, h2) = (self.w.div_ceil(2), self.h.div_ceil(2));
        // Horizontal pass at the even columns, then the vertical pass at the even rows.
        let mut tmp = Plane4::new(w2, self.h);
        for y in 0..self.h {
            let row = &self.d[y * self.w..(y + 1) * self.w];
            for x in 0..w2 {
                let mut a = [0.0f32; 4];
                for (t, k) in K.iter().enumerate() {
                    let xs = (2 * x + self.w + t - 2) % self.w;
                    for c in 0..4 {
                        a[c] += k * row[xs][c];
                    }
                }
                tmp.d[y * w2 + x] = a;
            }
        }
        let mut out = Plane4::new(w2, h2);
        for y in 0..h2 {
            for x in 0..w2 {
                let mut a = [0.0f32; 4];
                for (t, k) in K.iter().enumerate() {
                    let ys = (2 * y + t).saturating_sub(2).min(self.h - 1);
                    for c in 0..4 {
                        a[c] += k * tmp.d[ys * w2 + x][c];
                    }
                }
                out.d[y * w2 + x] = a;
            }
        }
        out
    }

    /// Bilinear value of this (coarser) plane at the centre of pixel `(x, y)` of a `w × h` plane.
    #[inline]
    fn up_at(&self, x: usize, y: usize, w: usize, h: usize) -> [f32; 4] {
        let xc = (x as f32 + 0.5) * self.w as f32 / w as f32 - 0.5;
        let yc =
            ((y as f32 + 0.5) * self.h as f32 / h as f32 - 0.5).clamp(0.0, (self.h - 1) as f32);
        let x0f = xc.floor();
        let fx = xc - x0f;
        let x0 = (x0f as isize).rem_euclid(self.w as isize) as usize;
        let x1 = (x0 + 1) % self.w;
        let y0 = (yc as usize).min(self.h - 1);
        let y1 = (y0 + 1).min(self.h - 1);
        let fy = yc - y0 as f32;
        let p = |xx: usize, yy: usize| self.d[yy * self.w + xx];
        let (a, b, c, d) = (p(x0, y0), p(x1, y0), p(x0, y1), p(x1, y1));
        let mut o = [0.0; 4];
        for k in 0..4 {
            let top = a[k] + fx * (b[k] - a[k]);
            let bot = c[k] + fx * (d[k] - c[k]);
            o[k] = top + fy * (bot - top);
        }
        o
    }
}

/// Number of pyramid levels below the full resolution for a `w × h` output (coarsest ≥ ~8 rows).
fn auto_levels(h: usize) -> usize {
    let mut l = 0;
    while (h >> (l + 1)) >= 8 && l < 8 {
        l += 1;
    }
    l.max(1)
}

/// Multi-band blend (see the module doc). `levels = 0` picks them from the output height.
fn multiband(wp: &Warper, levels: usize) -> Result<RgbaImage> {
    let (w, h) = (wp.width, wp.height);
    let n = wp.views.len();
    let levels = if levels == 0 { auto_levels(h) } else { levels };
    // Seam labels: the photo with the largest feather weight (u32::MAX where none covers).
    let mut label = vec![u32::MAX; w * h];
    for_rows(&mut label, w, |y, line| {
        let lat = wp.row_lat(y);
        for (x, l) in line.iter_mut().enumerate() {
            let d = wp.dir(x, lat);
            let mut best = 0.0f32;
            for i in 0..n {
                if let Some((_, wt)) = wp.sample(i, d) {
                    if wt > best {
                        best = wt;
                        *l = i as u32;
                    }
                }
            }
        }
    });
    // Accumulated bands: rgb·weight and weight.
    let mut acc: Vec<Plane4> = Vec::with_capacity(levels + 1);
    {
        let (mut lw, mut lh) = (w, h);
        for _ in 0..=levels {
            acc.push(Plane4::new(lw, lh));
            lw = lw.div_ceil(2);
            lh = lh.div_ceil(2);
        }
    }
    for i in 0..n {
        // Level 0: premultiplied colour with validity in channel 3; the seam mask separately.
        let mut p0 = Plane4::new(w, h);
        for_rows(&mut p0.d, w, |y, line| {
            let lat = wp.row_lat(y);
            for (x, px) in line.iter_mut().enumerate() {
                if let Some((c, _)) = wp.sample(i, wp.dir(x, lat)) {
                    *px = [c[0], c[1], c[2], 1.0];
                }
            }
        });
        if !p0.d.iter().any(|p| p[3] > 0.0) {
            continue;
        }
        let mut s0 = Plane4::new(w, h);
        for (s, &l) in s0.d.iter_mut().zip(&label) {
            if l == i as u32 {
                s[0] = 1.0;
            }
        }
        let mut gp = vec![p0];
        let mut sp = vec![s0];
        for l in 0..levels {
            let next = gp[l].down();
            gp.push(next);
            let next = sp[l].down();
            sp.push(next);
        }
        // Band weights G_l(seam)·G_l(valid), then normalise the colours (holes stay at weight 0).
        let weights: Vec<Vec<f32>> = (0..=levels)
            .map(|l| {
                gp[l]
                    .d
                    .iter()
                    .zip(&sp[l].d)
                    .map(|(g, s)| s[0] * g[3])
                    .collect()
            })
            .collect();
        for g in gp.iter_mut() {
            for p in g.d.iter_mut() {
                if p[3] > 1e-4 {
                    let inv = 1.0 / p[3];
                    *p = [p[0] * inv, p[1] * inv, p[2] * inv, 1.0];
                } else {
                    *p = [0.0; 4];
                }
            }
        }
        // Fill holes coarse to fine: the coarsest by the mean colour, others from the level above.
        {
            let top = &mut gp[levels];
            let (mut m, mut c) = ([0.0f64; 3], 0.0f64);
            for p in &top.d {
                if p[3] > 0.0 {
                    for k in 0..3 {
                        m[k] += p[k] as f64;
                    }
                    c += 1.0;
                }
            }
            let mean = m.map(|v| (v / c.max(1.0)) as f32);
            for p in top.d.iter_mut() {
                if p[3] == 0.0 {
                    *p = [mean[0], mean[1], mean[2], 1.0];
                }
            }
        }
        for l in (0..levels).rev() {
            let (coarse, fine) = {
                let (a, b) = gp.split_at_mut(l + 1);
                (&b[0], &mut a[l])
            };
            let (fw, fh) = (fine.w, fine.h);
            for y in 0..fh {
                for x in 0..fw {
                    if fine.d[y * fw + x][3] == 0.0 {
                        fine.d[y * fw + x] = coarse.up_at(x, y, fw, fh);
                    }
                }
            }
        }
        // Laplacian bands into the accumulator.
        for l in 0..=levels {
            let (lw, lh) = (gp[l].w, gp[l].h);
            let a = &mut acc[l];
            for y in 0..lh {
                for x in 0..lw {
                    let wt = weights[l][y * lw + x];
                    if wt <= 0.0 {
                        continue;
                    }
                    let g = gp[l].d[y * lw + x];
                    let up = if l < levels {
                        gp[l + 1].up_at(x, y, lw, lh)
                    } else {
                        [0.0; 4]
                    };
                    let o = &mut a.d[y * lw + x];
                    for k in 0..3 {
                        o[k] += wt * (g[k] - up[k]);
                    }
                    o[3] += wt;
                }
            }
        }
    }
    // Normalise each band and collapse from the coarsest.
    for a in acc.iter_mut() {
        for p in a.d.iter_mut() {
            if p[3] > 1e-8 {
                let inv = 1.0 / p[3];
                *p = [p[0] * inv, p[1] * inv, p[2] * inv, 1.0];
            } else {
                *p = [0.0; 4];
            }
        }
    }
    for l in (0..levels).rev() {
        let (coarse, fine) = {
            let (a, b) = acc.split_at_mut(l + 1);
            (&b[0], &mut a[l])
        };
        let (fw, fh) = (fine.w, fine.h);
        for y in 0..fh {
            for x in 0..fw {
                let u = coarse.up_at(x, y, fw, fh);
                let p = &mut fine.d[y * fw + x];
                for k in 0..3 {
                    p[k] += u[k];
                }
            }
        }
    }
    let mut out = RgbaImage {
        width: w,
        height: h,
        data: vec![0; w * h * 4],
    };
    for (i, (p, &l)) in acc[0].d.iter().zip(&label).enumerate() {
        if l != u32::MAX {
            let o = &mut out.data[i * 4..i * 4 + 4];
            for k in 0..3 {
                o[k] = (p[k] + 0.5).clamp(0.0, 255.0) as u8;
            }
            o[3] = 255;
        }
    }
    Ok(out)
}

/// Tiled feather render with bounded memory: renders `tile_rows` output rows at a time into a reused
/// RGBA8 buffer and hands each band to `sink(first_row, rgba_rows)`. Besides the input photos, the
/// only allocation is that one band (`4·W·tile_rows` bytes): no full-size float copy. Returns the
/// output size. Pixel for pixel the same as [`crate::render::render`] (feather).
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
/// [`crate::xmp::encode_rgb_jpeg_with_gpano`]; also returns the covered row range `[top, bottom)`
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;
    use crate::formats::CameraEntry;
    use crate::rotation::from_yaw_pitch_roll;
    use crate::synth::{render_view, Scene};

    /// A flat grey world, so the only change across the seam is the exposure step.
    struct Grey;
    impl Scene for Grey {
        fn color(&self, d: glam::DVec3) -> [f32; 3] {
            let _ = d;
            [160.0, 160.0, 160.0]
        }
    }

    fn two_exposures(scene: &dyn Scene) -> (Vec<RgbaImage>, CameraSet) {
        let (w, h) = (96, 72);
        let k = Intrinsics::from_hfov(60.0, w, h).unwrap();
        let qs = [
            from_yaw_pitch_roll(0.0, 0.0, 0.0),
            from_yaw_pitch_roll(40f64.to_radians(), 0.0, 0.0),
        ];
        let mut images: Vec<RgbaImage> = qs
            .iter()
            .map(|&q| render_view(scene, q, &k, w, h, 1))
            .collect();
        // The second photo is exposed 0.6×.
        for p in images[1].data.chunks_exact_mut(4) {
            for c in &mut p[..3] {
                *c = (*c as f32 * 0.6).round() as u8;
            }
        }
        let cams = CameraSet {
            intrinsics: k,
            images: qs
                .iter()
                .enumerate()
                .map(|(i, &q)| CameraEntry {
                    name: format!("{i}.png"),
                    width: w,
                    height: h,
                    q,
                    extra: Default::default(),
                })
                .collect(),
            adjacency: None,
            extra: Default::default(),
        };
        (images, cams)
    }

    /// Luminance along the horizon (mean of the 9 rows about it) over longitudes [lo, hi] degrees.
    fn horizon(img: &RgbaImage, lo: f64, hi: f64) -> Vec<f32> {
        let w = img.width;
        let rows = img.height / 2 - 4..img.height / 2 + 5;
        (0..w)
            .filter(|&x| {
                let lon = ((x as f64 + 0.5) / w as f64 - 0.5) * 360.0;
                lon >= lo && lon <= hi
            })
            .map(|x| {
                rows.clone()
                    .map(|y| {
                        let p = &img.data[(y * w + x) * 4..][..4];
                        assert_eq!(p[3], 255);
                        (p[0] as f32 + p[1] as f32 + p[2] as f32) / 3.0
                    })
                    .sum::<f32>()
                    / 9.0
            })
            .collect()
    }

    #[test]
    fn multiband_seam_is_smoother_than_feather() {
        let (images, cams) = two_exposures(&Grey);
        let opts = RenderOptions {
            width: 360,
            projection: Projection::Equirectangular,
        };
        let fe = render_blended(&images, &cams, &opts, Blend::Feather).unwrap();
        let mb = render_blended(&images, &cams, &opts, Blend::MultiBand).unwrap();
        // Across the seam region (the overlap is lon 10°..30°), with wide margins: multi-band
        // spreads the exposure step's low frequencies beyond the overlap, feather cannot.
        let stats = |img: &RgbaImage| {
            let l = horizon(img, -20.0, 60.0);
            let g: Vec<f32> = l.windows(2).map(|p| p[1] - p[0]).collect();
            let max_g = g.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            let kink = g.windows(2).fold(0.0f32, |m, p| m.max((p[1] - p[0]).abs()));
            (max_g, kink, l[0] - l[l.len() - 1])
        };
        let (gf, kf, stepf) = stats(&fe);
        let (gm, km, stepm) = stats(&mb);
        eprintln!(
            "F {:?}\nM {:?}",
            horizon(&fe, 0.0, 40.0),
            horizon(&mb, 0.0, 40.0)
        );
        eprintln!("feather: max |∂L| {gf:.2}, max |∂²L| {kf:.2}, step {stepf:.1}");
        eprintln!("multiband: max |∂L| {gm:.2}, max |∂²L| {km:.2}, step {stepm:.1}");
        assert!((stepf - stepm).abs() < 3.0, "both reach the two exposures");
        assert!(
            gm < 0.85 * gf,
            "max gradient: multiband {gm} vs feather {gf}"
        );
        assert!(km < kf, "gradient kink: multiband {km} vs feather {kf}");
    }

    #[test]
    fn tiled_render_matches_the_full_render_and_multiband_wraps() {
        let scene = crate::synth::ProceduralScene { seed: 4 };
        let grid = crate::adjacency::Grid::parse("0:6").unwrap();
        let o = crate::synth::SynthOptions {
            width: 64,
            height: 48,
            hfov_deg: 80.0,
            supersample: 1,
            ..Default::default()
        };
        let set = crate::synth::synth_set(&scene, &grid, &o).unwrap();
        let opts = RenderOptions {
            width: 200,
            projection: Projection::Equirectangular,
        };
        let full = crate::render::render(&set.images, &set.truth, &opts).unwrap();
        let mut tiled = vec![0u8; full.data.len()];
        let mut calls = 0;
        let (w, h) = render_tiled(&set.images, &set.truth, &opts, 7, &mut |y0, band| {
            tiled[y0 * 200 * 4..][..band.len()].copy_from_slice(band);
            calls += 1;
            Ok(())
        })
        .unwrap();
        assert_eq!((w, h, calls), (200, 100, 15));
        assert!(tiled == full.data);
        let m = render_tiled_rgb(&set.images, &set.truth, &opts, 16).unwrap();
        assert!(m.rows.0 > 0 && m.rows.1 < 100 && m.rows.0 < m.rows.1);
        // Multi-band: no seam at ±180° (the first and last columns continue each other).
        let mb = render_blended(&set.images, &set.truth, &opts, Blend::MultiBand).unwrap();
        let y = 50;
        let px = |x: usize| mb.data[(y * 200 + x) * 4] as i32;
        let wrap = (px(0) - px(199)).abs();
        let inner: i32 = (1..199).map(|x| (px(x) - px(x - 1)).abs()).max().unwrap();
        assert!(
            wrap <= inner,
            "wrap step {wrap} vs largest inner step {inner}"
        );
        let err = full
            .data
            .iter()
            .zip(&mb.data)
            .map(|(a, b)| (*a as f64 - *b as f64).abs())
            .sum::<f64>()
            / full.data.len() as f64;
        assert!(
            err < 6.0,
            "multiband differs from feather by {err} on exact cameras"
        );
    }
}
