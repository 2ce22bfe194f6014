//! The multi-band render of the part of a mosaic the photos cover, at any size up to
//! [`COVERED_MAX_PIXELS`], with each photo warped and its pyramid built once.
//!
//! Pixel for pixel the whole-plane blend ([`crate::output::multiband`], whose module doc gives
//! the method), computed with less: the seams are found once over the covered window (one label
//! per pixel); each photo's finest level is warped in blocks of rows straight into its next
//! coarser level (never stored whole); its pyramid from that level up covers only its own
//! window; the accumulated bands cover the covered window at each level, from level 1 up. The
//! finest band needs no accumulator: its weights are the seam mask, so each pixel's band is its
//! own photo's, `colour − ↑G₁`, and the last pass takes the colour again from the photo, `G₁` of
//! the photo from a copy kept over where that photo is chosen, and adds the collapsed coarser
//! levels. Every sum is taken in the whole-plane blend's order, so the pixels are the same
//! (`tests::the_covered_render_is_the_whole_render_cropped`).
//!
//! Natively the blocks of rows run in parallel (rayon, the `parallel` feature); the photos are
//! taken in order, so the result does not depend on the threads. About 22 bytes a covered pixel
//! besides the photos (the labels and the output 4 each, the accumulated bands about 5, the kept
//! `G₁` copies about 4, one photo's pyramid).

use crate::cameras::CameraSet;
use crate::error::Result;
use crate::imaging::image::RgbaImage;
use crate::output::multiband::{
    arc_window, auto_levels, covered_window, nearest_labels, Cover, Covered, Win, WinBuf,
};
use crate::output::projection::{output_size, RenderOptions};
use crate::output::seams::{Exclusion, Seams, WorkingSeams};
use crate::output::warp::{for_rows, Warper};
use std::sync::atomic::{AtomicBool, Ordering};

/// The most pixels of the covered window rendered this way (about 1.4 GB of buffers); larger
/// ones are blended band by band ([`crate::output::render_multiband_covered`]).
pub const COVERED_MAX_PIXELS: usize = 1 << 26;

/// Bytes a covered pixel of [`render_covered_multiband`] needs, besides the photos (measured on
/// the boat: see docs/performance.md).
pub const COVERED_BYTES_PER_PIXEL: u64 = 22;

/// Coarse rows of each block of the finest level's warp.
const BLOCK_ROWS: usize = 64;

/// The 5-tap binomial kernel of every pyramid level.
const K: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];

/// Wall seconds since it was started (0 in wasm, which has no clock here).
struct Stopwatch {
    #[cfg(not(target_arch = "wasm32"))]
    t: std::time::Instant,
}

impl Stopwatch {
    fn start() -> Self {
        Self {
            #[cfg(not(target_arch = "wasm32"))]
            t: std::time::Instant::now(),
        }
    }

    /// Seconds since the start (or the last lap), restarting.
    fn lap(&mut self) -> f64 {
        #[cfg(not(target_arch = "wasm32"))]
        {
            let s = self.t.elapsed().as_secs_f64();
            self.t = std::time::Instant::now();
            s
        }
        #[cfg(target_arch = "wasm32")]
        0.0
    }
}

/// Where the covered window lies: `[x, y, w, h]` of the mosaic (the whole width when the photos
/// wrap around at ±180° or nearly fill it), with two pixels of margin each side; `None` when no
/// photo covers anything.
pub(crate) fn covered_plane(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
) -> Result<Option<[usize; 4]>> {
    let (w, h) = output_size(cams, opts);
    Ok(covered_window(images, cams, opts)?.map(|c| plane_of(c, w, h)))
}

/// [`covered_plane`] of the covered part `c` of a `w × h` mosaic.
pub(crate) fn plane_of(c: Covered, w: usize, h: usize) -> [usize; 4] {
    const M: usize = 2;
    let top = c.top.saturating_sub(M);
    let bottom = (c.bottom + M).min(h);
    let (x0, cols) = if c.cols + 2 * M + 2 >= w || c.x0 < M || c.x0 + c.cols + M > w {
        (0, w)
    } else {
        (c.x0 - M, c.cols + 2 * M)
    };
    [x0, top, cols, bottom - top]
}

/// The multi-band mosaic of `opts` over the window `plane` (`[x, y, w, h]`, from
/// [`covered_plane`]): the RGBA strip (uncovered pixels transparent); `done(fraction)` as it
/// goes, `stage(name, seconds)` after each stage.
pub(crate) fn render_covered_multiband(
    images: &[RgbaImage],
    cams: &CameraSet,
    opts: &RenderOptions,
    seams: Seams,
    plane: [usize; 4],
    done: &mut dyn FnMut(f64),
    stage: &mut dyn FnMut(&str, f64),
) -> Result<RgbaImage> {
    let mut clock = Stopwatch::start();
    let wp = Warper::window(images, cams, opts, plane)?;
    let (label, cover) = nearest_labels(&wp);
    let mut label = label;
    let exclusion = match seams {
        Seams::Optimal => {
            let ws = WorkingSeams::new(images, cams, opts)?;
            ws.apply(&wp, &mut label);
            Some(ws.exclusion)
        }
        Seams::Nearest => None,
    };
    stage("seams", clock.lap());
    Ok(blend(
        &wp,
        &label,
        &cover,
        exclusion.as_ref(),
        done,
        stage,
        &mut clock,
    ))
}

/// The plane window `[x, y, w, h]` of a `(fw, fh)` mosaic as a [`Win`] of it.
fn global(wp: &Warper, pw: Win) -> Win {
    let (fw, fh) = wp.full;
    Win {
        w: fw,
        h: fh,
        x0: (pw.x0 + wp.x_off) % fw,
        y0: pw.y0 + wp.y_off,
        ..pw
    }
}

/// The blend of the labelled plane `wp` (see the module doc).
fn blend(
    wp: &Warper,
    label: &[u32],
    cover: &Cover,
    exclusion: Option<&Exclusion>,
    done: &mut dyn FnMut(f64),
    stage: &mut dyn FnMut(&str, f64),
    clock: &mut Stopwatch,
) -> RgbaImage {
    let (pw, ph) = (wp.width, wp.height);
    let (fw, fh) = wp.full;
    let n = wp.views.len();
    let levels = auto_levels(fh);
    // The plane at every level from 1: the accumulated bands, which hold everything the
    // collapse of the plane reads.
    let plane0 = global(wp, Win::full(pw, ph));
    let mut acc: Vec<WinBuf<4>> = Vec::with_capacity(levels + 1);
    let mut win = plane0;
    for _ in 0..levels {
        win = win.coarser();
        acc.push(WinBuf::zeros(win));
    }
    // Each photo's window (as the whole mosaic's coverage gives it) and where it is chosen.
    let in_plane = |x: usize| (x + fw - wp.x_off) % fw;
    let windows: Vec<Option<Win>> = (0..n)
        .map(|i| {
            let (ya, yb) = cover.rows[i];
            if ya > yb {
                return None;
            }
            let bits = &cover.cols[i * cover.words..(i + 1) * cover.words];
            arc_window(
                fw,
                fh,
                |x| {
                    let p = in_plane(x);
                    p < pw && bits[p / 64] >> (p % 64) & 1 == 1
                },
                (ya + wp.y_off, yb + wp.y_off),
            )
        })
        .collect();
    let chosen = chosen_windows(wp, label, n);
    let mut kept: Vec<Option<WinBuf<4>>> = (0..n).map(|_| None).collect();
    let mut pyramid_secs = [0.0f64; 2];
    for i in 0..n {
        let Some(win0) = windows[i] else { continue };
        let mut lap = Stopwatch::start();
        let Some((mut gp, sc)) = finest_down(wp, label, exclusion, i, win0) else {
            continue;
        };
        pyramid_secs[0] += lap.lap();
        let mut sc = vec![sc];
        for l in 1..levels {
            let to = gp[l - 1].win.coarser();
            let g = down(&gp[l - 1], to);
            let s = down(&sc[l - 1], to);
            gp.push(g);
            sc.push(s);
        }
        normalise_and_fill(&mut gp);
        if let Some(cw) = chosen[i] {
            let g1 = &gp[0];
            let mut k = WinBuf::<4>::zeros(cw.coarser());
            let kw = k.win;
            for j in 0..kw.ylen {
                for c in 0..kw.xlen {
                    k.d[j * kw.xlen + c] = g1.get(kw.col(c), kw.y0 + j);
                }
            }
            k.outside = g1.outside;
            kept[i] = Some(k);
        }
        for l in 0..levels {
            accumulate(&mut acc[l], &gp[l], gp.get(l + 1), &sc[l]);
        }
        pyramid_secs[1] += lap.lap();
        done(0.9 * (i + 1) as f64 / n as f64);
    }
    stage("warp and pyramids (finest level)", pyramid_secs[0]);
    stage("pyramids and bands (coarser levels)", pyramid_secs[1]);
    clock.lap();
    // Normalise each band and collapse from the coarsest down to level 1.
    for a in acc.iter_mut() {
        a.normalise(1e-8);
    }
    for l in (0..levels - 1).rev() {
        let (fine, coarse) = {
            let (a, b) = acc.split_at_mut(l + 1);
            (&mut a[l], &b[0])
        };
        let fwin = fine.win;
        let up = Up::new(coarse, fwin);
        for_rows(&mut fine.d, fwin.xlen, |j, line| {
            for (k, p) in line.iter_mut().enumerate() {
                let u = up.at(coarse, k, j);
                for c in 0..3 {
                    p[c] += u[c];
                }
            }
        });
    }
    acc.truncate(1);
    let c1 = acc.pop().expect("level 1");
    stage("collapse", clock.lap());
    // The finest level: each pixel's own photo's band plus the collapsed coarser levels.
    let ups: Vec<Option<Up>> = kept
        .iter()
        .map(|k| k.as_ref().map(|k| Up::new(k, plane0)))
        .collect();
    let up1 = Up::new(&c1, plane0);
    let mut out = RgbaImage {
        width: pw,
        height: ph,
        data: vec![0; pw * ph * 4],
    };
    for_rows(&mut out.data, pw * 4, |y, line| {
        let lat = wp.row_lat(y);
        for (x, o) in line.chunks_exact_mut(4).enumerate() {
            let l = label[y * pw + x];
            if l == u32::MAX {
                continue;
            }
            let u = up1.at(&c1, x, y);
            let mut p = [0.0f32; 3];
            if let (Some((c, _)), Some(k), Some(up)) = (
                wp.sample(l as usize, wp.dir(x, lat)),
                kept[l as usize].as_ref(),
                ups[l as usize].as_ref(),
            ) {
                let g = up.at(k, x, y);
                p = [c[0] - g[0], c[1] - g[1], c[2] - g[2]];
            }
            for c in 0..3 {
                o[c] = (p[c] + u[c] + 0.5).clamp(0.0, 255.0) as u8;
            }
            o[3] = 255;
        }
    });
    stage("finest level and output", clock.lap());
    done(1.0);
    out
}

/// Per photo, the window (of the whole mosaic) of the plane pixels `label` gives it.
fn chosen_windows(wp: &Warper, label: &[u32], n: usize) -> Vec<Option<Win>> {
    let (pw, ph) = (wp.width, wp.height);
    let mut c = Cover::new(n, pw);
    for (y, row) in label.chunks_exact(pw).enumerate() {
        for (x, &l) in row.iter().enumerate() {
            if l != u32::MAX {
                let i = l as usize;
                c.cols[i * c.words + x / 64] |= 1 << (x % 64);
                let r = &mut c.rows[i];
                *r = (r.0.min(y), r.1.max(y));
            }
        }
    }
    (0..n)
        .map(|i| c.window(i, pw, ph).map(|v| global(wp, v)))
        .collect()
}

/// Photo `i`'s level 1 over `win0.coarser()`, from its finest level over `win0` warped block by
/// block: the colour premultiplied by validity (holes where `exclusion` leaves it out, unless it
/// is left out everywhere) and `[seam mask, coverage]`; `None` when it covers nothing.
fn finest_down(
    wp: &Warper,
    label: &[u32],
    exclusion: Option<&Exclusion>,
    i: usize,
    win0: Win,
) -> Option<(Vec<WinBuf<4>>, WinBuf<2>)> {
    let run = |exclusion: Option<&Exclusion>| {
        let any = AtomicBool::new(false);
        let holes = AtomicBool::new(false);
        let to = win0.coarser();
        let mut g = WinBuf::<4>::zeros(to);
        let mut s = WinBuf::<2>::zeros(to);
        let taps = Taps::new(win0, to);
        let (pw, fh) = (wp.width, win0.h);
        let xl = win0.xlen;
        let cols: Vec<usize> = (0..xl)
            .map(|k| (win0.col(k) + wp.full.0 - wp.x_off) % wp.full.0)
            .collect();
        for_blocks(&mut g.d, &mut s.d, BLOCK_ROWS * to.xlen, |b, gd, sd| {
            let j0 = b * BLOCK_ROWS;
            let rows = gd.len() / to.xlen;
            let (ya, yb) = taps.fine_rows(to.y0 + j0, rows, fh);
            let mut tg = vec![[0.0f32; 4]; (yb - ya + 1) * to.xlen];
            let mut ts = vec![[0.0f32; 2]; (yb - ya + 1) * to.xlen];
            let mut rg = vec![[0.0f32; 4]; xl];
            let mut rs = vec![[0.0f32; 2]; xl];
            for y in ya..=yb {
                if y < win0.y0 || y >= win0.y0 + win0.ylen {
                    continue;
                }
                let py = y - wp.y_off;
                let lat = wp.row_lat(py);
                let (mut a, mut h) = (false, false);
                for k in 0..xl {
                    let px = cols[k];
                    let (mut c4, mut c2) = ([0.0f32; 4], [0.0f32; 2]);
                    if let Some((c, _)) = wp.sample(i, wp.dir(px, lat)) {
                        c2[1] = 1.0;
                        if exclusion.is_some_and(|e| e.excludes(i, win0.col(k), y)) {
                            h = true;
                        } else {
                            c4 = [c[0], c[1], c[2], 1.0];
                            a = true;
                        }
                    }
                    if label[py * pw + px] == i as u32 {
                        c2[0] = 1.0;
                    }
                    rg[k] = c4;
                    rs[k] = c2;
                }
                if a {
                    any.store(true, Ordering::Relaxed);
                }
                if h {
                    holes.store(true, Ordering::Relaxed);
                }
                let o = (y - ya) * to.xlen;
                taps.horizontal(&rg, &mut tg[o..o + to.xlen]);
                taps.horizontal(&rs, &mut ts[o..o + to.xlen]);
            }
            taps.vertical(&tg, ya, to.y0 + j0, gd, fh);
            taps.vertical(&ts, ya, to.y0 + j0, sd, fh);
        });
        (g, s, any.into_inner(), holes.into_inner())
    };
    let (g, s, any, holes) = run(exclusion);
    if any {
        return Some((vec![g], s));
    }
    if !holes {
        return None;
    }
    // Left out everywhere (a photo of something else): no holes then.
    let (g, s, _, _) = run(None);
    Some((vec![g], s))
}

/// The 5-tap decimation from a window `from` to its coarser window `to`, as
/// [`WinBuf::down`]: which of `from`'s columns each of `to`'s reads.
struct Taps {
    to: Win,
    /// Per column of `to`, per tap, the column of `from` (`u32::MAX`: outside, zero).
    cols: Vec<[u32; 5]>,
}

impl Taps {
    fn new(from: Win, to: Win) -> Self {
        let w = from.w;
        let cols = (0..to.xlen)
            .map(|i| {
                let x = to.col(i);
                std::array::from_fn(|t| {
                    let xs = (2 * x + w + t - 2) % w;
                    let dx = (xs + w - from.x0) % w;
                    if dx < from.xlen {
                        dx as u32
                    } else {
                        u32::MAX
                    }
                })
            })
            .collect();
        Self { to, cols }
    }

    /// The fine rows `[ya, yb]` the coarse rows `y0 .. y0 + rows` read, of `h` fine rows.
    fn fine_rows(&self, y0: usize, rows: usize, h: usize) -> (usize, usize) {
        let ya = (2 * y0).saturating_sub(2).min(h - 1);
        let yb = (2 * (y0 + rows - 1) + 2).min(h - 1);
        (ya, yb)
    }

    /// The horizontal pass of one fine row into `out` (`to`'s columns).
    #[inline]
    fn horizontal<const N: usize>(&self, row: &[[f32; N]], out: &mut [[f32; N]]) {
        for (o, taps) in out.iter_mut().zip(&self.cols) {
            let mut a = [0.0f32; N];
            for (t, k) in K.iter().enumerate() {
                if taps[t] != u32::MAX {
                    let v = row[taps[t] as usize];
                    for c in 0..N {
                        a[c] += k * v[c];
                    }
                }
            }
            *o = a;
        }
    }

    /// The vertical pass into `out` (coarse rows from `y0`), from the horizontal pass `tmp` of
    /// the fine rows from `ya`, of `h` fine rows.
    #[inline]
    fn vertical<const N: usize>(
        &self,
        tmp: &[[f32; N]],
        ya: usize,
        y0: usize,
        out: &mut [[f32; N]],
        h: usize,
    ) {
        let xl = self.to.xlen;
        for (j, orow) in out.chunks_exact_mut(xl).enumerate() {
            let y = y0 + j;
            let rows: [&[[f32; N]]; 5] = std::array::from_fn(|t| {
                let ys = (2 * y + t).saturating_sub(2).min(h - 1);
                &tmp[(ys - ya) * xl..][..xl]
            });
            for (i, o) in orow.iter_mut().enumerate() {
                let mut a = [0.0f32; N];
                for (t, k) in K.iter().enumerate() {
                    let v = rows[t][i];
                    for c in 0..N {
                        a[c] += k * v[c];
                    }
                }
                *o = a;
            }
        }
    }
}

/// [`WinBuf::down`] of `src` into `to` (its coarser window), rows in parallel.
fn down<const N: usize>(src: &WinBuf<N>, to: Win) -> WinBuf<N> {
    let from = src.win;
    let taps = Taps::new(from, to);
    let h = from.h;
    let (ya, yb) = taps.fine_rows(to.y0, to.ylen, h);
    let mut tmp = vec![[0.0f32; N]; (yb - ya + 1) * to.xlen];
    for_rows(&mut tmp, to.xlen, |r, out| {
        let y = ya + r;
        if y >= from.y0 && y < from.y0 + from.ylen {
            let row = &src.d[(y - from.y0) * from.xlen..][..from.xlen];
            taps.horizontal(row, out);
        }
    });
    let mut out = WinBuf::<N>::zeros(to);
    for_rows(&mut out.d, to.xlen, |j, orow| {
        taps.vertical(&tmp, ya, to.y0 + j, orow, h);
    });
    out
}

/// Normalises a photo's Gaussian levels by their validity and fills the holes coarse to fine
/// (the coarsest by the mean colour), as the whole-plane blend does.
fn normalise_and_fill(gp: &mut [WinBuf<4>]) {
    for g in gp.iter_mut() {
        g.normalise(1e-4);
    }
    gp.last_mut().expect("a level").fill_with_mean();
    for l in (0..gp.len() - 1).rev() {
        let (a, b) = gp.split_at_mut(l + 1);
        let (fine, coarse) = (&mut a[l], &b[0]);
        let up = Up::new(coarse, fine.win);
        let xl = fine.win.xlen;
        for_rows(&mut fine.d, xl, |j, line| {
            for (k, p) in line.iter_mut().enumerate() {
                if p[3] == 0.0 {
                    *p = up.at(coarse, k, j);
                }
            }
        });
        fine.outside = coarse.outside;
    }
}

/// Adds a photo's weighted Laplacian band of one level into the accumulated `acc`: where its
/// weight `seam · coverage` is positive, `[w·(G − ↑G'), w]` (`G'` the next coarser level, none at
/// the coarsest).
fn accumulate(acc: &mut WinBuf<4>, g: &WinBuf<4>, coarser: Option<&WinBuf<4>>, sc: &WinBuf<2>) {
    let (aw, gw) = (acc.win, g.win);
    let up = coarser.map(|c| Up::new(c, gw));
    // Per column of the photo's window, the accumulator's column (all inside it).
    let cols: Vec<usize> = (0..gw.xlen)
        .map(|k| (gw.col(k) + aw.w - aw.x0) % aw.w)
        .collect();
    debug_assert!(cols.iter().all(|&c| c < aw.xlen));
    debug_assert!(gw.y0 >= aw.y0 && gw.y0 + gw.ylen <= aw.y0 + aw.ylen);
    for_rows(&mut acc.d, aw.xlen, |r, line| {
        let y = aw.y0 + r;
        if y < gw.y0 || y >= gw.y0 + gw.ylen {
            return;
        }
        let j = y - gw.y0;
        for k in 0..gw.xlen {
            let idx = j * gw.xlen + k;
            let [s, c] = sc.d[idx];
            let wt = s * c;
            if wt <= 0.0 {
                continue;
            }
            let p = g.d[idx];
            let u = match (&up, coarser) {
                (Some(up), Some(co)) => up.at(co, k, j),
                _ => [0.0; 4],
            };
            let o = &mut line[cols[k]];
            o[0] += wt * (p[0] - u[0]);
            o[1] += wt * (p[1] - u[1]);
            o[2] += wt * (p[2] - u[2]);
            o[3] += wt;
        }
    });
}

/// [`WinBuf::up_at`] of a coarser level at every pixel of a finer window, with the per-column
/// and per-row arithmetic done once: the same values.
struct Up {
    /// Per fine column: the coarse window's columns of the two taps (`u32::MAX`: outside) and
    /// the fraction.
    cols: Vec<(u32, u32, f32)>,
    rows: Vec<(u32, u32, f32)>,
}

impl Up {
    /// For the coarser `c` at the pixels of `fine` (a window of the next finer level).
    fn new(c: &WinBuf<4>, fine: Win) -> Self {
        let cwin = c.win;
        let (cw, ch) = (cwin.w, cwin.h);
        let (w, h) = (fine.w, fine.h);
        let inside = |x: usize, x0: usize, len: usize, n: usize| {
            let d = (x + n - x0) % n;
            if d < len {
                d as u32
            } else {
                u32::MAX
            }
        };
        let cols = (0..fine.xlen)
            .map(|k| {
                let x = fine.col(k);
                let xc = (x as f32 + 0.5) * cw as f32 / w as f32 - 0.5;
                let x0f = xc.floor();
                let fx = xc - x0f;
                let x0 = (x0f as isize).rem_euclid(cw as isize) as usize;
                let x1 = (x0 + 1) % cw;
                (
                    inside(x0, cwin.x0, cwin.xlen, cw),
                    inside(x1, cwin.x0, cwin.xlen, cw),
                    fx,
                )
            })
            .collect();
        let rows = (0..fine.ylen)
            .map(|j| {
                let y = fine.y0 + j;
                let yc =
                    ((y as f32 + 0.5) * ch as f32 / h as f32 - 0.5).clamp(0.0, (ch - 1) as f32);
                let y0 = (yc as usize).min(ch - 1);
                let y1 = (y0 + 1).min(ch - 1);
                let fy = yc - y0 as f32;
                let r = |y: usize| {
                    if y >= cwin.y0 && y < cwin.y0 + cwin.ylen {
                        (y - cwin.y0) as u32
                    } else {
                        u32::MAX
                    }
                };
                (r(y0), r(y1), fy)
            })
            .collect();
        Self { cols, rows }
    }

    /// The value at the fine window's pixel `(k, j)` (its column and row).
    #[inline]
    fn at(&self, c: &WinBuf<4>, k: usize, j: usize) -> [f32; 4] {
        let (xa, xb, fx) = self.cols[k];
        let (ya, yb, fy) = self.rows[j];
        let xl = c.win.xlen;
        let get = |x: u32, y: u32| {
            if x == u32::MAX || y == u32::MAX {
                c.outside
            } else {
                c.d[y as usize * xl + x as usize]
            }
        };
        let (a, b, cc, d) = (get(xa, ya), get(xb, ya), get(xa, yb), get(xb, yb));
        let mut o = [0.0; 4];
        for q in 0..4 {
            let top = a[q] + fx * (b[q] - a[q]);
            let bot = cc[q] + fx * (d[q] - cc[q]);
            o[q] = top + fy * (bot - top);
        }
        o
    }
}

/// Runs `f(block, a, b)` over blocks of `a` and `b` (`len` and `len / 2 · …` elements: the same
/// number of pixels each), in parallel when enabled.
fn for_blocks<A: Send, B: Send>(
    a: &mut [A],
    b: &mut [B],
    len: usize,
    f: impl Fn(usize, &mut [A], &mut [B]) + Sync + Send,
) {
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        a.par_chunks_mut(len)
            .zip(b.par_chunks_mut(len))
            .enumerate()
            .for_each(|(k, (a, b))| f(k, a, b));
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    a.chunks_mut(len)
        .zip(b.chunks_mut(len))
        .enumerate()
        .for_each(|(k, (a, b))| f(k, a, b));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::blend::{render_with_seams, Blend};
    use crate::output::projection::Projection;
    use crate::output::tiled::tests::views as set;
    use crate::synth::SynthSet;

    /// A magenta disc in photo 0 near its seam with photo 1 (a mover in one shot: the optimal
    /// seams leave it out of the coarser bands), and photo 2 darker (the low bands matter).
    fn with_mover(mut s: SynthSet) -> SynthSet {
        let img = &mut s.images[0];
        let (cx, cy, r) = (
            img.width as f32 * 0.78,
            img.height as f32 * 0.5,
            img.width as f32 * 0.07,
        );
        for y in 0..img.height {
            for x in 0..img.width {
                if (x as f32 - cx).hypot(y as f32 - cy) <= r {
                    img.data[(y * img.width + x) * 4..][..3].copy_from_slice(&[255, 0, 255]);
                }
            }
        }
        if let Some(img) = s.images.get_mut(2) {
            for p in img.data.chunks_exact_mut(4) {
                for c in &mut p[..3] {
                    *c = (*c as f32 * 0.8) as u8;
                }
            }
        }
        s
    }

    /// The covered render and the whole mosaic's window at the same place.
    fn both(s: &SynthSet, width: usize, seams: Seams) -> (RgbaImage, RgbaImage, [usize; 4]) {
        let opts = RenderOptions {
            width,
            projection: Projection::Equirectangular,
        };
        let whole = render_with_seams(&s.images, &s.truth, &opts, Blend::MultiBand, seams).unwrap();
        let plane = covered_plane(&s.images, &s.truth, &opts).unwrap().unwrap();
        let strip = render_covered_multiband(
            &s.images,
            &s.truth,
            &opts,
            seams,
            plane,
            &mut |_| (),
            &mut |_, _| (),
        )
        .unwrap();
        let [x0, y0, pw, ph] = plane;
        let mut cut = RgbaImage {
            width: pw,
            height: ph,
            data: vec![0; pw * ph * 4],
        };
        for y in 0..ph {
            for x in 0..pw {
                let gx = (x0 + x) % whole.width;
                cut.data[(y * pw + x) * 4..][..4]
                    .copy_from_slice(&whole.data[((y0 + y) * whole.width + gx) * 4..][..4]);
            }
        }
        // Nothing is covered outside the window.
        let covered = whole.data.chunks_exact(4).filter(|p| p[3] > 0).count();
        let inside = cut.data.chunks_exact(4).filter(|p| p[3] > 0).count();
        assert_eq!(covered, inside, "covered pixels outside the window");
        (strip, cut, plane)
    }

    /// The oracle: the covered render is the whole-plane blend's window, byte for byte: a ring
    /// across ±180° (the whole width), a partial pan (a window of it), a zenith photo (windows
    /// that reach the top row), odd level widths, a mover that the optimal seams leave out.
    #[test]
    fn the_covered_render_is_the_whole_render_cropped() {
        let cases = [
            (set("0:6", 96, 72, 90.0, 3), 720),
            (set("0:3:0:40", 96, 72, 60.0, 5), 1000),
            (set("0:3:0:40,60:2:20:60,90:1", 80, 60, 70.0, 7), 602),
        ];
        for (k, (s, width)) in cases.into_iter().enumerate() {
            let s = with_mover(s);
            for seams in [Seams::Optimal, Seams::Nearest] {
                let (strip, cut, plane) = both(&s, width, seams);
                let differ = strip
                    .data
                    .iter()
                    .zip(&cut.data)
                    .filter(|(a, b)| a != b)
                    .count();
                eprintln!("case {k} {seams:?} {plane:?}: {differ} bytes differ");
                assert!(
                    strip.data == cut.data,
                    "case {k} {seams:?}: {differ} differ"
                );
            }
        }
    }
}
