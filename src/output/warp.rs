//! The per-pixel machinery every blend shares: each output direction is mapped into every photo
//! that covers it (exposure compensated, through its lens), with a feather weight falling to 0 at
//! the photo's border; rows are rendered in parallel natively.

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::geometry::rotation::quat_to_mat;
use crate::imaging::image::RgbaImage;
use crate::output::projection::{covered_tan_lat, output_size, Projection, RenderOptions};
use glam::{Mat3, Vec3};

/// Projection of each photo into the output, shared by every blender here.
pub(crate) struct Warper<'a> {
    pub(super) views: Vec<View<'a>>,
    /// The plane rendered: `width × height` pixels from column `x_off` (modulo the mosaic's
    /// width, so it may wrap at ±180°) and row `y_off` of the whole `full` mosaic; the whole
    /// mosaic unless made by [`Warper::window`].
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) x_off: usize,
    pub(super) y_off: usize,
    pub(super) full: (usize, usize),
    pub(super) projection: Projection,
    pub(super) tan_max: f32,
    /// Per output column the longitude's `(sin, cos)`.
    pub(super) lon_sc: Vec<(f32, f32)>,
}

pub(super) struct View<'a> {
    pub(super) img: &'a RgbaImage,
    pub(super) r: Mat3,
    pub(super) axis: Vec3,
    pub(super) cos_limit: f32,
    pub(super) f: f32,
    pub(super) cx: f32,
    pub(super) cy: f32,
    /// Exposure compensation ([`crate::photometric`]): 1 / gain per channel, the vignetting β and
    /// `1 / half-diagonal²` of the image as given.
    pub(super) gain_inv: [f32; 3],
    pub(super) vignetting: Option<[f64; 3]>,
    pub(super) inv_half_diag2: f32,
    /// Radial distortion (see [`crate::geometry::camera`]): applied after projection, so a photo taken
    /// through a distorting lens lands straight; `fold2` bounds the rays that project.
    pub(super) k1: f32,
    pub(super) k2: f32,
    pub(super) fold2: f32,
    /// A fisheye's or an image circle's camera at this image's size: projected through
    /// [`crate::geometry::Intrinsics`] (the pinhole lines below are for the rectilinear lens).
    pub(super) lens: Option<crate::geometry::Intrinsics>,
}

impl View<'_> {
    /// Pixel of world direction `d` in this photo, `None` outside it.
    #[inline]
    pub(super) fn pixel(&self, d: Vec3) -> Option<(f32, f32)> {
        if d.dot(self.axis) < self.cos_limit {
            return None;
        }
        let r = self.r * d;
        if let Some(k) = &self.lens {
            // Through the lens, and lit: within the image circle's texture disc.
            let (u, v) = k.project(r.as_dvec3())?;
            let (iw, ih) = ((self.img.width - 1) as f64, (self.img.height - 1) as f64);
            let inside = u >= 0.0 && v >= 0.0 && u <= iw && v <= ih && k.sees(u, v, 0.0);
            return inside.then_some((u as f32, v as f32));
        }
        if r.z <= 1e-6 {
            return None;
        }
        let (mut x, mut y) = (r.x / r.z, r.y / r.z);
        if self.k1 != 0.0 || self.k2 != 0.0 {
            let r2 = x * x + y * y;
            if r2 >= self.fold2 {
                return None;
            }
            let l = 1.0 + r2 * (self.k1 + self.k2 * r2);
            (x, y) = (x * l, y * l);
        }
        let u = self.f * x + self.cx;
        let vv = self.f * y + self.cy;
        let (iw, ih) = ((self.img.width - 1) as f32, (self.img.height - 1) as f32);
        (u >= 0.0 && vv >= 0.0 && u <= iw && vv <= ih).then_some((u, vv))
    }
}

impl<'a> Warper<'a> {
    pub(crate) fn new(
        images: &'a [RgbaImage],
        cams: &CameraSet,
        opts: &RenderOptions,
    ) -> Result<Self> {
        let (w, h) = output_size(cams, opts);
        Self::window(images, cams, opts, [0, 0, w, h])
    }

    /// The warper of the `[x, y, width, height]` window of the mosaic (columns wrap at ±180°;
    /// rows within the mosaic): every blend then works on that plane as if it were the whole.
    pub(crate) fn window(
        images: &'a [RgbaImage],
        cams: &CameraSet,
        opts: &RenderOptions,
        [x_off, y_off, width, height]: [usize; 4],
    ) -> Result<Self> {
        cams.check_count(images.len())?;
        cams.intrinsics.validate()?;
        let vignetting = cams.vignetting.filter(|b| b.iter().any(|&v| v != 0.0));
        let mut views = Vec::with_capacity(images.len());
        for (i, (img, e)) in images.iter().zip(&cams.images).enumerate() {
            if img.width < 2 || img.height < 2 || img.data.len() != img.width * img.height * 4 {
                return Err(Error::BadImage {
                    name: e.name.clone(),
                    reason: format!("{}×{} RGBA buffer is inconsistent", img.width, img.height),
                });
            }
            let r = quat_to_mat(e.q).as_mat3();
            let k = cams.intrinsics_of(i);
            let s = img.width as f64 / e.width as f64;
            let f = (k.f * s) as f32;
            // Half-angle of the view cone: the undistorted radius of the corner.
            let rd = (img.width as f64 / 2.0).hypot(img.height as f64 / 2.0) / (k.f * s);
            let ru = k
                .undistort(glam::DVec2::new(rd, 0.0))
                .map_or(k.fold_radius2().sqrt(), |n| n.x);
            let ks = k.scaled(s);
            let lens = (!k.lens.is_rectilinear() || k.circle.is_some()).then_some(ks);
            // Through a fisheye the cone is that of the farthest corner's ray.
            let half = match lens {
                Some(ks) => [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
                    .iter()
                    .map(|&(a, b)| {
                        let ray =
                            ks.unproject(a * (img.width - 1) as f64, b * (img.height - 1) as f64);
                        ray.z.atan2(ray.truncate().length())
                    })
                    .fold(0.0f64, |m, elev| m.max(std::f64::consts::FRAC_PI_2 - elev))
                    as f32,
                None => ru.atan() as f32,
            };
            // A photo the alignment could not place ("placed": false) is left out: no direction
            // is within its view cone.
            let placed = e.is_placed();
            views.push(View {
                img,
                r,
                axis: r.transpose() * Vec3::Z,
                cos_limit: if placed {
                    (half + 0.01)
                        .min(if lens.is_some() {
                            std::f32::consts::PI
                        } else {
                            std::f32::consts::FRAC_PI_2
                        })
                        .cos()
                } else {
                    2.0
                },
                f,
                cx: ((k.cx + 0.5) * s - 0.5) as f32,
                cy: ((k.cy + 0.5) * img.height as f64 / e.height as f64 - 0.5) as f32,
                gain_inv: e.gain.unwrap_or([1.0; 3]).map(|g| (1.0 / g) as f32),
                vignetting,
                inv_half_diag2: crate::photometric::inv_half_diag2(img.width, img.height) as f32,
                k1: k.k1 as f32,
                k2: k.k2 as f32,
                fold2: k.fold_radius2() as f32,
                lens,
            });
        }
        let full = output_size(cams, opts);
        if width == 0 || height == 0 || width > full.0 || y_off + height > full.1 {
            return Err(Error::BadOption(format!(
                "the window {width}×{height} at ({x_off}, {y_off}) is not inside the {}×{} mosaic",
                full.0, full.1
            )));
        }
        Ok(Self {
            views,
            width,
            height,
            x_off: x_off % full.0,
            y_off,
            full,
            projection: opts.projection,
            tan_max: covered_tan_lat(cams) as f32,
            lon_sc: (0..width)
                .map(|x| {
                    let x = (x_off + x) % full.0;
                    let lon = ((x as f32 + 0.5) / full.0 as f32 - 0.5) * std::f32::consts::TAU;
                    lon.sin_cos()
                })
                .collect(),
        })
    }

    /// Latitude `(sin, cos)` of row `y` of the plane.
    #[inline]
    pub(super) fn row_lat(&self, y: usize) -> (f32, f32) {
        let (y, h) = (y + self.y_off, self.full.1 as f32);
        let lat = match self.projection {
            Projection::Equirectangular => (0.5 - (y as f32 + 0.5) / h) * std::f32::consts::PI,
            Projection::Cylindrical => (self.tan_max * (1.0 - 2.0 * (y as f32 + 0.5) / h)).atan(),
        };
        lat.sin_cos()
    }

    /// The mosaic pixel of plane pixel `(x, y)`.
    #[inline]
    pub(super) fn global(&self, x: usize, y: usize) -> (usize, usize) {
        ((x + self.x_off) % self.full.0, y + self.y_off)
    }

    /// World direction of plane pixel `(x, y)`, given the row's latitude.
    #[inline]
    pub(super) fn dir(&self, x: usize, (sl, cl): (f32, f32)) -> Vec3 {
        let (so, co) = self.lon_sc[x];
        Vec3::new(cl * so, -sl, cl * co)
    }

    /// Colour (0–255) and feather weight of photo `i` in direction `d`.
    #[inline]
    pub(super) fn sample(&self, i: usize, d: Vec3) -> Option<([f32; 3], f32)> {
        let v = &self.views[i];
        let (u, vv) = v.pixel(d)?;
        let (iw, ih) = ((v.img.width - 1) as f32, (v.img.height - 1) as f32);
        let wgt = (1.0 - (2.0 * u / iw - 1.0).abs()) * (1.0 - (2.0 * vv / ih - 1.0).abs()) + 1e-6;
        let c = v.img.bilinear(u, vv)?;
        let mut s = v.gain_inv;
        if let Some(b) = &v.vignetting {
            let (du, dv) = (u - 0.5 * iw, vv - 0.5 * ih);
            let rho2 = ((du * du + dv * dv) * v.inv_half_diag2) as f64;
            let inv = (1.0 / crate::photometric::vignetting_factor(b, rho2)) as f32;
            s = s.map(|g| g * inv);
        }
        Some(([c[0] * s[0], c[1] * s[1], c[2] * s[2]], wgt))
    }

    /// Feather-blended RGBA of one output row into `line` (`4·W` bytes), as [`crate::output::render`].
    pub(crate) fn feather_row(&self, y: usize, line: &mut [u8]) {
        self.feather_span(y, 0, line);
    }

    /// Pixels `x0 ..` of row `y` (as many as `line` holds, RGBA): a window of the mosaic.
    pub(crate) fn feather_span(&self, y: usize, x0: usize, line: &mut [u8]) {
        let lat = self.row_lat(y);
        for (j, px) in line.chunks_exact_mut(4).enumerate() {
            let x = x0 + j;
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
pub(crate) fn for_rows<T: Send>(
    data: &mut [T],
    row_len: usize,
    f: impl Fn(usize, &mut [T]) + Sync + Send,
) {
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
