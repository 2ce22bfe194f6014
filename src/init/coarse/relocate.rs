//! A photo left out, placed again anywhere against the aligned photos (after the dense
//! alignment; module doc, step 8).
//!
//! Feature matching finds nothing in a photo of plain sky with a hill top along one edge, yet
//! dense correlation, which uses every pixel, can. The photo's rotation is searched over the
//! whole sphere — the optical axis on a grid one coarsest-level pixel apart, yaw all around,
//! pitch −90°…90° about the aligned photos' horizon ([`level_up`]), the roll within the aligned
//! photos' own (hand-held: a few degrees) — scored by the ZNCC of its band-passed coarsest level
//! against a cube map of the aligned photos' ([`SearchMaps`]), where they cover between
//! [`MIN_COVER`] and [`MAX_COVER`] of it (every fourth pixel first, the best eighth again on
//! every second). The best distinct peaks are climbed on the map of the next level, the best few
//! of those against the photos themselves on the level after ([`pooled_zncc`]); places 5° off
//! the best are climbed too. The photo goes to the best place only when it lines up well
//! ([`MIN_ZNCC`]) and clearly better ([`MARGIN`]) than every place more than 3° from it, and
//! every place 1.5–3° from it that fits about as well (a plain view's peak is wide) leads, refined
//! by LM on the fine objective, to where the best leads. Otherwise it stays out: a wrong place
//! is worse than a gap.
//! (Measured on 10 synthetic three-row sets, the thresholds separate with little room: wrong
//! places reached 0.72, right ones went down to 0.64; see docs/accuracy.md.)

use glam::{DMat3, DVec3};

use super::*;
use crate::geometry::rotation::{angle_of, exp_so3, level_up};
use crate::imaging::image::GradPlane;

/// A place must have at least this fraction of the photo's samples covered by aligned photos
/// (a sky view of a three-row set overlaps the row below by about a fifth of its height).
pub const MIN_COVER: f64 = 0.15;

/// … and at most this fraction: a photo left out fills a gap in the mosaic (where the aligned
/// photos already cover nearly all of it, it would add nothing, and on the sky of a three-row
/// set a plain view correlates by chance with the plain parts of the mosaic's middle).
pub const MAX_COVER: f64 = 0.9;

/// The refined best place must line up at least this well (pooled ZNCC on the finer level).
pub const MIN_ZNCC: f64 = 0.75;

/// … and at least this much better than the best other place.
pub const MARGIN: f64 = 0.15;

/// Peaks of the sphere search refined.
const PEAKS: usize = 24;

/// Of those, climbed again on the finer level.
const FINALISTS: usize = 6;

/// Two peaks of the search closer than this are one.
const DISTINCT_DEG: f64 = 4.0;

/// The best place is probed from this far off it (degrees) …
const PROBE_DEG: f64 = 5.0;

/// … and a place further from it than this is a rival: within [`BROAD_DEG`] it must lead,
/// refined by LM, to where the best leads (within [`SAME_END_DEG`]); further it must fit
/// [`MARGIN`] worse.
const NEAR_DEG: f64 = 1.5;
const BROAD_DEG: f64 = 3.0;
const SAME_END_DEG: f64 = 0.2;

/// What [`relocate`] looks at: the photos' pyramids, the aligned rotations (world → camera;
/// those of the photos not in `aligned` are ignored) and the shared intrinsics.
pub struct RelocateInput<'a> {
    pub pyramids: &'a [Pyramid],
    pub rot: &'a [DMat3],
    pub aligned: &'a [bool],
    pub k: &'a Intrinsics,
}

/// One place tried: its rotation (world → camera) and its pooled ZNCC on the finer level.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Place {
    pub rotation: DMat3,
    pub zncc: f64,
}

/// What [`relocate`] found for one photo.
#[derive(Clone, Debug, PartialEq)]
pub enum Relocation {
    /// One place lines up clearly better than any other.
    Placed {
        best: Place,
        runner_up: Option<Place>,
    },
    /// No place lines up clearly, or another lines up about as well.
    Unclear {
        best: Option<Place>,
        runner_up: Option<Place>,
    },
}

impl Relocation {
    /// Why the photo stays out, in a photographer's words (`None` when placed).
    pub fn reason(&self) -> Option<String> {
        match self {
            Relocation::Placed { .. } => None,
            Relocation::Unclear {
                best: Some(b),
                runner_up: Some(r),
            } if b.zncc >= MIN_ZNCC => Some(format!(
                "a search of the whole sphere against the aligned photos found two places that \
                 fit about as well (correlation {:.2} and {:.2})",
                b.zncc, r.zncc
            )),
            Relocation::Unclear { best: Some(b), .. } => Some(format!(
                "a search of the whole sphere against the aligned photos found no place where it \
                 clearly fits (best correlation {:.2})",
                b.zncc
            )),
            Relocation::Unclear { best: None, .. } => Some(
                "a search of the whole sphere against the aligned photos found no place where \
                 they overlap it enough"
                    .to_string(),
            ),
        }
    }
}

/// The world → camera rotation looking along `d` (unit, world) with its x axis level about `up`
/// and then rolled by `roll` radians about the optical axis; `None` straight up or down.
fn looking(d: DVec3, up: DVec3, roll: f64) -> Option<DMat3> {
    let x = d.cross(up);
    if x.length() < 1e-6 {
        return None;
    }
    let x = x.normalize();
    let y = d.cross(x);
    let (s, c) = roll.sin_cos();
    let (xr, yr) = (c * x + s * y, c * y - s * x);
    Some(DMat3::from_cols(xr, yr, d).transpose())
}

/// The rotations tried: optical axes `step` radians apart over the sphere about `up`, each with
/// the rolls `rolls`.
pub(super) fn sphere_grid(up: DVec3, step: f64, rolls: &[f64]) -> Vec<DMat3> {
    let h1 = if up.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let h1 = (h1 - up * h1.dot(up)).normalize();
    let h2 = up.cross(h1);
    let rows = (std::f64::consts::FRAC_PI_2 / step).floor() as i64;
    let mut out = Vec::new();
    for r in -rows..=rows {
        let pitch = r as f64 * step;
        let n = ((std::f64::consts::TAU * pitch.cos() / step).ceil() as i64).max(1);
        for c in 0..n {
            let yaw = c as f64 * std::f64::consts::TAU / n as f64;
            let d = pitch.cos() * (yaw.cos() * h1 + yaw.sin() * h2) + pitch.sin() * up;
            out.extend(rolls.iter().filter_map(|&ro| looking(d, up, ro)));
        }
    }
    out
}

/// The aligned photos whose views can overlap photo `i` at rotation `r`: optical axes closer
/// than the view's diagonal.
fn overlapping(inp: &RelocateInput, i: usize, r: &DMat3, diagonal: f64) -> Vec<usize> {
    let d = r.row(2);
    (0..inp.rot.len())
        .filter(|&j| j != i && inp.aligned[j] && d.dot(inp.rot[j].row(2)).acos() < diagonal)
        .collect()
}

/// The mean value that the views `which` (of `views`: world → camera rotation, width, height,
/// seen through `kl`) see along `d`, summed in their order; NaN where none sees it.
fn mean_seen(
    d: DVec3,
    views: &[(DMat3, usize, usize)],
    which: impl Iterator<Item = usize>,
    kl: &Intrinsics,
    sample: &impl Fn(usize, f32, f32) -> Option<f32>,
) -> f32 {
    let (mut sum, mut cnt) = (0.0f64, 0u32);
    for v in which {
        let (r, w, h) = views[v];
        let Some((x, y)) = kl.project(r * d) else {
            continue;
        };
        if x < 0.0 || y < 0.0 || x > (w - 1) as f64 || y > (h - 1) as f64 {
            continue;
        }
        if let Some(s) = sample(v, x as f32, y as f32) {
            sum += s as f64;
            cnt += 1;
        }
    }
    if cnt > 0 {
        (sum / cnt as f64) as f32
    } else {
        f32::NAN
    }
}

/// Cells a side of the blocks of a [`CubeMap`] whose views are found together.
const TILE: usize = 32;

/// The widest angle from the optical axis that a pixel of a `w × h` photo seen through `kl`
/// sees, radians: at a corner (the lenses are radial and fold back nowhere inside the photo),
/// its border sampled all round to be sure; π when a border pixel has no ray.
fn reach(kl: &Intrinsics, w: usize, h: usize) -> f64 {
    const ALONG: usize = 16;
    let (wm, hm) = ((w.max(1) - 1) as f64, (h.max(1) - 1) as f64);
    let mut widest: f64 = 0.0;
    for k in 0..=ALONG {
        let t = k as f64 / ALONG as f64;
        for (x, y) in [(t * wm, 0.0), (t * wm, hm), (0.0, t * hm), (wm, t * hm)] {
            let Some(ray) = kl.try_unproject(x, y) else {
                return std::f64::consts::PI;
            };
            widest = widest.max(ray.normalize().z.clamp(-1.0, 1.0).acos());
        }
    }
    // (A pixel's width more, for the sampling between the corners.)
    (widest + 2.0 / kl.f).min(std::f64::consts::PI)
}

/// The aligned photos' band-passed luminance on one pyramid level resampled onto a cube about
/// the world (each cell the mean of the photos that see it), so that scoring a rotation of the
/// photo sought costs one look-up per sample, not one projection per sample and neighbour.
pub(super) struct CubeMap {
    n: usize,
    /// Per face, row by row: the mean value, NaN where no aligned photo sees the cell.
    cells: Vec<f32>,
}

impl CubeMap {
    /// Cells `cell` radians apart at the cube's faces' centres, of pyramid level `level`.
    fn new(inp: &RelocateInput, level: usize, cell: f64) -> Self {
        let views: Vec<(DMat3, &GradPlane)> = (0..inp.rot.len())
            .filter(|&j| inp.aligned[j])
            .map(|j| (inp.rot[j], &inp.pyramids[j].levels[level]))
            .collect();
        let sizes: Vec<(DMat3, usize, usize)> =
            views.iter().map(|(r, p)| (*r, p.width, p.height)).collect();
        Self::of_views(&sizes, &inp.k.at_level(level), cell, |v, x, y| {
            views[v].1.sample(x, y).map(|s| s[0])
        })
    }

    /// Cells `cell` radians apart of `views` (world → camera rotation, width, height; all seen
    /// through `kl`), `sample(view, x, y)` giving a view's value at a pixel position.
    ///
    /// A cell is seen by the few views about it, not by all: the cells are taken [`TILE`] ×
    /// [`TILE`] at a time, and only the views whose reach (the widest angle from the optical
    /// axis any pixel sees, [`reach`]) meets the tile are projected into (thousands of photos
    /// made this quadratic: 3000 photos, 99.9 % of the time). A view left aside cannot see the
    /// tile's cells, and the others are summed in their order, so the map is the same.
    pub(super) fn of_views(
        views: &[(DMat3, usize, usize)],
        kl: &Intrinsics,
        cell: f64,
        sample: impl Fn(usize, f32, f32) -> Option<f32>,
    ) -> Self {
        let n = ((2.0 / cell.tan()).ceil() as usize).max(8);
        let mut cells = vec![f32::NAN; 6 * n * n];
        // Per view: its optical axis (world), its reach and the reach's cosine and sine.
        let axes: Vec<(DVec3, f64, f64, f64)> = views
            .iter()
            .map(|&(r, w, h)| {
                let a = reach(kl, w, h);
                (r.row(2), a, a.cos(), a.sin())
            })
            .collect();
        let to_face = |i: usize| i as f64 / n as f64 * 2.0 - 1.0;
        let mut near = Vec::new();
        for face in 0..6 {
            for v0 in (0..n).step_by(TILE) {
                for u0 in (0..n).step_by(TILE) {
                    let (u1, v1) = ((u0 + TILE).min(n), (v0 + TILE).min(n));
                    let centre = Self::face_direction(
                        face,
                        0.5 * (to_face(u0) + to_face(u1)),
                        0.5 * (to_face(v0) + to_face(v1)),
                    );
                    // (The tile is convex on the sphere: its farthest point is a corner.)
                    let radius = [(u0, v0), (u1, v0), (u0, v1), (u1, v1)]
                        .into_iter()
                        .map(|(u, v)| {
                            let c = Self::face_direction(face, to_face(u), to_face(v));
                            c.dot(centre).clamp(-1.0, 1.0).acos()
                        })
                        .fold(0.0, f64::max)
                        + 1e-9;
                    let (cr, sr) = (radius.cos(), radius.sin());
                    near.clear();
                    // angle(axis, centre) ≤ reach + radius (its cosine from the sum's)
                    near.extend((0..views.len()).filter(|&v| {
                        let (axis, a, ca, sa) = axes[v];
                        a + radius >= std::f64::consts::PI || axis.dot(centre) >= ca * cr - sa * sr
                    }));
                    for cv in v0..v1 {
                        for cu in u0..u1 {
                            let c = (face * n + cv) * n + cu;
                            let d = Self::direction(n, c);
                            cells[c] = mean_seen(d, views, near.iter().copied(), kl, &sample);
                        }
                    }
                }
            }
        }
        Self { n, cells }
    }

    /// The unit direction of cell `c`.
    fn direction(n: usize, c: usize) -> DVec3 {
        let (face, rest) = (c / (n * n), c % (n * n));
        let u = ((rest % n) as f64 + 0.5) / n as f64 * 2.0 - 1.0;
        let v = ((rest / n) as f64 + 0.5) / n as f64 * 2.0 - 1.0;
        Self::face_direction(face, u, v)
    }

    /// The unit direction through `(u, v)` (each −1…1) of cube face `face`.
    fn face_direction(face: usize, u: f64, v: f64) -> DVec3 {
        let s = if face.is_multiple_of(2) { 1.0 } else { -1.0 };
        match face / 2 {
            0 => DVec3::new(s, u, v),
            1 => DVec3::new(u, s, v),
            _ => DVec3::new(u, v, s),
        }
        .normalize()
    }

    /// The value seen along `d` (any length), NaN where no aligned photo sees it.
    #[inline]
    pub(super) fn at(&self, d: DVec3) -> f32 {
        let a = d.abs();
        let (axis, m, u, v) = if a.x >= a.y && a.x >= a.z {
            (0, d.x, d.y, d.z)
        } else if a.y >= a.z {
            (1, d.y, d.x, d.z)
        } else {
            (2, d.z, d.x, d.y)
        };
        let face = 2 * axis + usize::from(m < 0.0);
        let inv = 1.0 / m.abs();
        let n = self.n as f64;
        let cu = (((u * inv + 1.0) * 0.5 * n) as usize).min(self.n - 1);
        let cv = (((v * inv + 1.0) * 0.5 * n) as usize).min(self.n - 1);
        self.cells[(face * self.n + cv) * self.n + cu]
    }

    /// ZNCC of `samples` (rays of the photo's camera and values) at world → camera rotation `r`
    /// against the map, and the number of samples the map covers.
    fn zncc(&self, samples: &[(DVec3, f64)], r: &DMat3) -> (f64, usize) {
        let rt = r.transpose();
        let mut m = Moments::default();
        for &(ray, a) in samples {
            let b = self.at(rt * ray);
            if b.is_finite() {
                m.add(a, b as f64);
            }
        }
        (m.zncc(), m.n)
    }
}

/// The aligned photos as the search sees them: [`CubeMap`]s of the coarsest level and the one
/// below, built once for all the photos sought (again when one is placed).
pub struct SearchMaps {
    top: CubeMap,
    next: CubeMap,
}

impl SearchMaps {
    /// Cells half a level pixel apart, so a look-up is about as sharp as a projection.
    pub fn new(inp: &RelocateInput) -> Self {
        let top = inp.pyramids[0].levels.len() - 1;
        let next = top.saturating_sub(1);
        let cell = |l: usize| 0.5 / inp.k.at_level(l).f;
        Self {
            top: CubeMap::new(inp, top, cell(top)),
            next: CubeMap::new(inp, next, cell(next)),
        }
    }
}

/// The rotation climbed from `r0` to the nearest peak of `score`: turns about the camera's own
/// axes by `step` (x, y) and `roll` (z) radians, the best kept, both halved when none helps,
/// down to a quarter. Returns it and its score.
pub(super) fn climb(
    score: &dyn Fn(&DMat3) -> f64,
    r0: DMat3,
    step: f64,
    roll: f64,
) -> (DMat3, f64) {
    let (mut r, mut best) = (r0, score(&r0));
    let (mut s, mut sr) = (step, roll);
    for _ in 0..40 {
        if s < step / 4.0 {
            break;
        }
        let moves = [
            DVec3::X * s,
            -DVec3::X * s,
            DVec3::Y * s,
            -DVec3::Y * s,
            DVec3::Z * sr,
            -DVec3::Z * sr,
        ];
        let found = moves
            .iter()
            .map(|m| {
                let t = exp_so3(*m) * r;
                (score(&t), t)
            })
            .max_by(|a, b| a.0.total_cmp(&b.0));
        match found {
            Some((v, t)) if v > best => {
                best = v;
                r = t;
            }
            _ => {
                s *= 0.5;
                sr *= 0.5;
            }
        }
    }
    (r, best)
}

/// The best few rotations of `scored` (score, rotation; any order) more than [`DISTINCT_DEG`]
/// apart, best first.
pub(super) fn distinct_peaks(mut scored: Vec<(f64, DMat3)>, count: usize) -> Vec<DMat3> {
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let distinct = DISTINCT_DEG.to_radians();
    let mut peaks: Vec<DMat3> = Vec::new();
    for (_, r) in scored {
        if peaks
            .iter()
            .all(|p| angle_of(*p * r.transpose()) > distinct)
        {
            peaks.push(r);
            if peaks.len() == count {
                break;
            }
        }
    }
    peaks
}

/// The range of covered samples a place of a photo with `n` samples must have: between
/// [`MIN_COVER`] and [`MAX_COVER`] of them, widened by `slack` for a rough count.
pub(super) fn cover_range(n: usize, slack: f64) -> std::ops::RangeInclusive<usize> {
    let n = n as f64;
    ((MIN_COVER - slack) * n).ceil() as usize..=((MAX_COVER + slack) * n).floor() as usize
}

/// Keeps the best eighth of `scored` (score, rotation; higher is better), at least `min` of
/// them, in no particular order.
pub(super) fn keep_best_eighth(scored: &mut Vec<(f64, DMat3)>, min: usize) {
    let keep = (scored.len() / 8).max(min).min(scored.len());
    if keep > 0 {
        scored.select_nth_unstable_by(keep - 1, |a, b| b.0.total_cmp(&a.0));
        scored.truncate(keep);
    }
}

/// Eight rotations `deg` degrees off `r` about the camera's own x and y axes and the diagonals
/// between them: starts for climbs that find where the ground around a place leads.
pub(super) fn around(r: DMat3, deg: f64) -> impl Iterator<Item = DMat3> {
    let d = deg.to_radians();
    [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)]
        .into_iter()
        .chain([(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)])
        .map(move |(x, y)| exp_so3(DVec3::new(x, y, 0.0).normalize() * d) * r)
}

/// The rolls searched: within the aligned photos' own about `up`, two degrees more, `step`
/// radians apart at most.
pub(super) fn rolls_about(aligned: &[DMat3], up: DVec3, step: f64) -> Vec<f64> {
    let roll_of = |r: &DMat3| r.row(0).dot(up).clamp(-1.0, 1.0).asin().abs();
    let range = aligned.iter().map(roll_of).fold(0.0, f64::max) + 2f64.to_radians();
    let nr = (range / step).ceil().max(1.0) as i64;
    (-nr..=nr).map(|j| j as f64 * range / nr as f64).collect()
}

/// Photo `i` placed against the aligned photos (module doc; `maps` of them): the sphere
/// search, the refinement of its best peaks, and the verdict on them.
pub fn relocate(inp: &RelocateInput, maps: &SearchMaps, i: usize) -> Relocation {
    let unclear = Relocation::Unclear {
        best: None,
        runner_up: None,
    };
    let aligned: Vec<DMat3> = (0..inp.rot.len())
        .filter(|&j| inp.aligned[j])
        .map(|j| inp.rot[j])
        .collect();
    let Some(up) = level_up(aligned.iter().copied()) else {
        return unclear;
    };
    let pyramids = inp.pyramids;
    let top = pyramids[i].levels.len() - 1;
    let (w, h) = (pyramids[i].levels[0].width, pyramids[i].levels[0].height);
    let diagonal = 2.0 * ((w as f64).hypot(h as f64) / (2.0 * inp.k.f)).atan();
    // One coarsest pixel apart; the roll one at the half-width.
    let step = 1.0 / inp.k.at_level(top).f;
    let roll_step = 1.0 / (0.5 * pyramids[i].levels[top].width as f64).max(1.0);
    // (The cover's range widened by `slack` for a rough count.)
    let sampled = |level: usize, stride: usize, slack: f64| {
        let s = ZnccSamples::new(pyramids, i, &inp.k.at_level(level), level, stride);
        let cover = cover_range(s.len(), slack);
        (s, cover)
    };
    let samples = |level: usize, stride: usize| sampled(level, stride, 0.0);
    // Every rotation on every fourth pixel first; the best eighth again on every second.
    let (s_rough, c_rough) = sampled(top, 4, 0.05);
    let mut rough: Vec<(f64, DMat3)> = sphere_grid(up, step, &rolls_about(&aligned, up, roll_step))
        .into_iter()
        .filter_map(|r| {
            let (z, n) = maps.top.zncc(&s_rough.rays, &r);
            (z.is_finite() && c_rough.contains(&n)).then_some((z, r))
        })
        .collect();
    keep_best_eighth(&mut rough, 50 * PEAKS);
    let (s_top, c_top) = samples(top, 2);
    let scored: Vec<(f64, DMat3)> = rough
        .into_iter()
        .filter_map(|(_, r)| {
            let (z, n) = maps.top.zncc(&s_top.rays, &r);
            (z.is_finite() && c_top.contains(&n)).then_some((z, r))
        })
        .collect();
    // Each peak climbed on the map of the level below; the best few distinct ones climbed again
    // against the photos themselves on the next, and judged there.
    let (s_next, c_next) = samples(top.saturating_sub(1), 1);
    let on_next = |r: &DMat3| match maps.next.zncc(&s_next.rays, r) {
        (z, n) if z.is_finite() && c_next.contains(&n) => z,
        _ => f64::NEG_INFINITY,
    };
    let climbed: Vec<(f64, DMat3)> = distinct_peaks(scored, PEAKS)
        .into_iter()
        .map(|r0| {
            let (r, z) = climb(&on_next, r0, step, roll_step);
            (z, r)
        })
        .filter(|p| p.0.is_finite())
        .collect();
    let check = top.saturating_sub(2);
    let kc = inp.k.at_level(check);
    let (s_check, c_check) = samples(check, 2);
    let on_check = |r: &DMat3| {
        let nb = overlapping(inp, i, r, diagonal);
        match pooled_zncc(&s_check, pyramids, *r, &nb, inp.rot, &kc, check) {
            p if p.score.is_finite() && c_check.contains(&p.covered) => p.score,
            _ => f64::NEG_INFINITY,
        }
    };
    let finish = |r0: DMat3| {
        let (r, z) = climb(&on_check, r0, 0.5 * step, 0.5 * roll_step);
        Place {
            rotation: r,
            zncc: z,
        }
    };
    let mut places: Vec<Place> = distinct_peaks(climbed, FINALISTS)
        .into_iter()
        .map(finish)
        .filter(|p| p.zncc.is_finite())
        .collect();
    places.sort_by(|a, b| b.zncc.total_cmp(&a.zncc));
    let Some(&best) = places.first() else {
        return unclear;
    };
    // Around the best, from 5° off it every way: a place a little off that fits about as well
    // (a sky view's hill top matched in part) is as much a rival as one far away.
    let probes =
        around(best.rotation, PROBE_DEG).map(|r0| finish(climb(&on_next, r0, step, roll_step).0));
    places.extend(probes.filter(|p| p.zncc.is_finite()));
    places.sort_by(|a, b| b.zncc.total_cmp(&a.zncc));
    let mut best = places[0];
    let apart = |p: &Place| angle_of(p.rotation * best.rotation.transpose());
    let (near, broad) = (NEAR_DEG.to_radians(), BROAD_DEG.to_radians());
    // A rival further than the peak is broad must fit clearly worse; one within it (a plain
    // view's peak is wide and flat: the climbs stop on it here and there) must lead where the
    // best leads when both are refined on the fine objective.
    let rivals: Vec<Place> = places.iter().filter(|p| apart(p) > near).copied().collect();
    let far = rivals.iter().find(|p| apart(p) > broad).copied();
    let runner_up = rivals.first().copied();
    let mut settled = best.zncc >= MIN_ZNCC && far.is_none_or(|r| best.zncc - r.zncc >= MARGIN);
    if settled && rivals.iter().any(|r| apart(r) <= broad) {
        let nb = overlapping(inp, i, &best.rotation, diagonal);
        let levels = [top.saturating_sub(2), top.saturating_sub(3)];
        let end = |r: DMat3| place_alone(pyramids, i, &nb, inp.rot, r, inp.k, &levels).0;
        let e0 = end(best.rotation);
        let same = SAME_END_DEG.to_radians();
        settled = rivals
            .iter()
            .filter(|p| apart(p) <= broad)
            .all(|p| angle_of(end(p.rotation) * e0.transpose()) < same);
        best.rotation = e0;
    }
    if settled {
        Relocation::Placed { best, runner_up }
    } else {
        Relocation::Unclear {
            best: Some(best),
            runner_up,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::camera::Lens;
    use crate::geometry::rotation::axis_angle;
    use crate::synth::Rng;

    /// The map as it was built before the tiles: every cell projected into every view.
    fn every_view(
        views: &[(DMat3, usize, usize)],
        kl: &Intrinsics,
        cell: f64,
        sample: impl Fn(usize, f32, f32) -> Option<f32>,
    ) -> Vec<f32> {
        let n = ((2.0 / cell.tan()).ceil() as usize).max(8);
        (0..6 * n * n)
            .map(|c| mean_seen(CubeMap::direction(n, c), views, 0..views.len(), kl, &sample))
            .collect()
    }

    /// The tiled map is the map of every view, bit for bit: narrow photos, a distorted lens
    /// with its centre off the middle, a 150° fisheye, photos of two sizes.
    #[test]
    fn tiled_cube_map_is_every_views() {
        let narrow = Intrinsics::from_hfov(20.0, 40, 30).unwrap();
        let distorted = Intrinsics {
            k1: -0.05,
            k2: 0.01,
            cx: 24.0,
            cy: 12.5,
            ..Intrinsics::from_hfov(60.0, 40, 30).unwrap()
        };
        let fisheye = Intrinsics::from_hfov_lens(Lens::Equidistant, 150.0, 40, 30).unwrap();
        for (seed, kl) in [narrow, distorted, fisheye].into_iter().enumerate() {
            let mut rng = Rng::new(seed as u64 + 7);
            let views: Vec<(DMat3, usize, usize)> = (0..40)
                .map(|v| {
                    let r = axis_angle(rng.unit_vector(), 3.0 * rng.uniform());
                    (r, 40 - 8 * (v % 2), 30)
                })
                .collect();
            let sample = |v: usize, x: f32, y: f32| {
                (v % 5 != 4).then(|| (v as f32 * 0.7 + x * 0.31 + y * 0.17).sin())
            };
            let cell = 0.5 / kl.f;
            let tiled = CubeMap::of_views(&views, &kl, cell, sample);
            let want = every_view(&views, &kl, cell, sample);
            assert_eq!(tiled.cells.len(), want.len());
            let seen = want.iter().filter(|c| c.is_finite()).count();
            assert!(seen > want.len() / 50, "lens {seed}: {seen} cells seen");
            for (c, (a, b)) in tiled.cells.iter().zip(&want).enumerate() {
                assert_eq!(
                    a.to_bits(),
                    b.to_bits(),
                    "lens {seed}, cell {c}: {a} vs {b}"
                );
            }
        }
    }

    /// This thread's CPU seconds (the machine is shared: wall time says little).
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn cpu_s() -> f64 {
        let mut t = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `t` is a valid timespec for the call to write.
        unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
        t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
    }

    /// The figures of docs/limits.md: the coarsest level's map of 1000 and 3000 photos as the
    /// relocation builds it for the procedural grid set there (64×48 photos, 6° across, rows of
    /// 100 photos 3.6° apart; the coarsest level 16×12), every view against the tiles.
    /// `cargo test --release --lib relocate::tests::cube_map_cost -- --ignored --nocapture`
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    #[ignore]
    fn cube_map_cost() {
        let k = Intrinsics::from_hfov(6.0, 64, 48).unwrap().at_level(2);
        for rows in [10, 30] {
            let views: Vec<(DMat3, usize, usize)> = (0..rows)
                .flat_map(|r| {
                    let pitch = ((r as f64 - (rows as f64 - 1.0) / 2.0) * 3.6).to_radians();
                    (0..100).map(move |c| {
                        let yaw = (c as f64 * 3.6).to_radians();
                        let r = axis_angle(DVec3::X, pitch) * axis_angle(DVec3::Y, yaw);
                        (r, 16, 12)
                    })
                })
                .collect();
            let sample = |v: usize, x: f32, y: f32| Some((v as f32 + x * 0.3 + y * 0.2).sin());
            let cell = 0.5 / k.f;
            let t = cpu_s();
            let tiled = CubeMap::of_views(&views, &k, cell, sample);
            let t_tiled = cpu_s() - t;
            let t = cpu_s();
            let want = every_view(&views, &k, cell, sample);
            let t_every = cpu_s() - t;
            let same = tiled
                .cells
                .iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            println!(
                "{} photos, {} cells: every view {t_every:.2} s, tiled {t_tiled:.3} s CPU; same: {same}",
                views.len(),
                want.len()
            );
            assert!(same);
        }
    }
}
