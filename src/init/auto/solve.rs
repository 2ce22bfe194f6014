//! The stage's steps put together: a photo's features, one photo's matches, and the placement
//! (focal length, pair rotations, graph, bundle adjustment, verification, adjacency, reasons).

use super::bundle::{self, BundleOptions, Obs, State};
use super::dense::{self, DenseView};
use super::descriptor::Pattern;
use super::focal;
use super::geometry::mat_to_quat;
use super::graph::{self, Edge};
use super::matching::match_pair;
use super::overlap::{self, PlacedView};
use super::pairs::{self, HomPair, RotPair, View};
use super::plane::{gaussian, normalise, resample_area, Plane};
use super::PhotoInput;
use super::{
    features, AutoError, Clock, FocalMethod, Options, Placement, Report, StageTimes, Unplaced,
};

use glam::{DMat3, DVec3};

use crate::geometry::Lens;

/// Working copy, corners and descriptors of one photo; the flag is true when the photo is too
/// small to describe.
pub fn describe_photo(
    p: &PhotoInput,
    scale: f64,
    opt: &Options,
    pattern: &Pattern,
) -> (View, bool) {
    let nw = ((p.width as f64 * scale).round() as usize).max(1);
    let nh = ((p.height as f64 * scale).round() as usize).max(1);
    let mut plane = if nw == p.width && nh == p.height {
        Plane {
            width: nw,
            height: nh,
            data: p
                .luma
                .iter()
                .map(|&v| if v.is_finite() { v } else { 0.0 })
                .collect(),
        }
    } else {
        resample_area(p.luma, p.width, p.height, nw, nh)
    };
    let mut view = View {
        width: p.width,
        height: p.height,
        sx: nw as f64 / p.width as f64,
        sy: nh as f64 / p.height as f64,
        pts: Vec::new(),
        desc: Vec::new(),
        n_screen: 0,
        texture: 0.0,
        lens: Lens::Rectilinear,
        f_trials: Vec::new(),
    };
    let m = opt.detect.margin;
    if nw < 2 * m + 16 || nh < 2 * m + 16 {
        return (view, true);
    }
    let sd = normalise(&mut plane);
    let smooth = gaussian(&plane, 1.6);
    view.texture = texture_fraction(&smooth, sd);
    let (corners, n_screen) = features::detect(&plane, &smooth, &opt.detect, sd);
    view.n_screen = n_screen;
    view.desc = pattern.describe(&smooth, &corners);
    let (cx, cy) = ((p.width as f64 - 1.0) / 2.0, (p.height as f64 - 1.0) / 2.0);
    view.pts = corners
        .iter()
        .map(|c| {
            [
                (c.x as f64 + 0.5) / view.sx - 0.5 - cx,
                (c.y as f64 + 0.5) / view.sy - 0.5 - cy,
            ]
        })
        .collect();
    (view, false)
}

/// Below this [`texture_fraction`] a photo is not matched beyond the screening (plain sky).
pub const MIN_TEXTURE: f64 = 0.03;

/// Fraction of 16×16-pixel cells of the smoothed, normalised plane `s` whose mean gradient
/// exceeds 0.004 luminance levels (0..1) per pixel: sky, haze and blur are below, and a photo
/// mostly below can only be placed by what little it has (or not at all).
pub fn texture_fraction(s: &Plane, sd: f64) -> f64 {
    let (w, h) = (s.width, s.height);
    let c = 16;
    if w < c + 2 || h < c + 2 {
        return 0.0;
    }
    let thr = (0.004 / sd.max(1e-12)) as f32;
    let (mut cells, mut textured) = (0usize, 0usize);
    for cy in 0..(h - 2) / c {
        for cx in 0..(w - 2) / c {
            let mut acc = 0.0f32;
            for y in cy * c + 1..cy * c + c + 1 {
                let r = y * w;
                for x in cx * c + 1..cx * c + c + 1 {
                    acc += (s.data[r + x + 1] - s.data[r + x - 1]).abs()
                        + (s.data[r + w + x] - s.data[r - w + x]).abs();
                }
            }
            cells += 1;
            if acc / (2 * c * c) as f32 > thr {
                textured += 1;
            }
        }
    }
    textured as f64 / cells.max(1) as f64
}

/// Where the screening placement puts a pair: `R_b R_aᵀ` and the lens, so that only the corners
/// of each photo that can land in the other are matched (a third of each at a typical overlap:
/// a ninth of the comparisons).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Guide {
    pub relative: DMat3,
    pub fa: f64,
    pub fb: f64,
    pub kappa: f64,
}

/// Indices of `from`'s corners whose rays, turned by `m`, land inside `to`'s frame enlarged by
/// 15 % (the screening placement is a degree or two off at worst).
fn landing(from: &View, to: &View, m: DMat3, f_from: f64, f_to: f64, kappa: f64) -> Vec<usize> {
    let (hx, hy) = (0.575 * to.width as f64, 0.575 * to.height as f64);
    from.pts
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            let c = m * super::geometry::ray_lens(from.lens, p[0], p[1], f_from, kappa);
            super::geometry::project_lens(to.lens, c, f_to).is_some_and(|q| {
                (!to.lens.is_rectilinear() || c.z > 0.05) && q[0].abs() <= hx && q[1].abs() <= hy
            })
        })
        .map(|(k, _)| k)
        .collect()
}

/// Matches of a pair, restricted to the corners that can overlap when a guide is given
/// (indices into the full corner lists).
fn guided_matches(va: &View, vb: &View, guide: Option<&Guide>, opt: &Options) -> Vec<(u32, u32)> {
    let Some(g) = guide else {
        return match_pair(&va.desc, &vb.desc, &opt.matching);
    };
    let ia = landing(va, vb, g.relative, g.fa, g.fb, g.kappa);
    let ib = landing(vb, va, g.relative.transpose(), g.fb, g.fa, g.kappa);
    let da: Vec<_> = ia.iter().map(|&k| va.desc[k]).collect();
    let db: Vec<_> = ib.iter().map(|&k| vb.desc[k]).collect();
    match_pair(&da, &db, &opt.matching)
        .into_iter()
        .map(|(x, y)| (ia[x as usize] as u32, ib[y as usize] as u32))
        .collect()
}

/// How a pair is matched in full.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Plan {
    /// All corners against all.
    Full,
    /// Only the corners that can overlap at the screening placement.
    Guided(Guide),
}

/// Matches photo i against the photos `js`, each by its [`Plan`]: `(j, matches, homography
/// consensus, homography pair if it passes)`.
pub fn match_against(
    i: usize,
    js: &[(usize, Plan)],
    views: &[View],
    opt: &Options,
    norm: f64,
) -> Vec<(usize, usize, usize, Option<HomPair>)> {
    let one = |&(j, plan): &(usize, Plan)| {
        let (va, vb) = (&views[i], &views[j]);
        let guide = match plan {
            Plan::Guided(g) => Some(g),
            _ => None,
        };
        let m = guided_matches(va, vb, guide.as_ref(), opt);
        let count = m.len();
        let (hp, inl) = pairs::homography_pair(views, i, j, m, norm, opt.tau_px, opt.min_inliers);
        (j, count, inl, hp)
    };
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        js.par_iter().map(one).collect()
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    {
        js.iter().map(one).collect()
    }
}

/// Everything the placement needs from the earlier steps.
pub struct Context<'a> {
    pub views: &'a [View],
    pub hom: &'a [HomPair],
    pub too_small: &'a [bool],
    pub best_matches: &'a [(usize, usize)],
    pub opt: &'a Options,
    pub f_range: (f64, f64),
    pub norm: f64,
    /// A rough placement only (the screening's): one pass, no per-photo focal lengths, no dense
    /// fallback.
    pub quick: bool,
    /// The photos, for the dense fallback ([`dense`]; empty: none).
    pub photos: &'a [PhotoInput<'a>],
}

/// A solved group.
struct Solution {
    state: State,
    placed: Vec<bool>,
    edges: Vec<RotPair>,
    /// Edges dropped by verification (pairs `(a, b)`).
    dropped: Vec<(usize, usize)>,
    root: usize,
    rms_px: f64,
    matches: usize,
}

/// Matches per pair in the bundle adjustment: beyond ~100 a pair's rotation is pinned far below
/// the 0.3° the dense aligner needs, and the cost of each iteration is linear in them.
const MAX_OBS_PER_PAIR: usize = 100;

/// Median working scale of the set.
fn median_scale(views: &[View]) -> f64 {
    let mut s: Vec<f64> = views.iter().map(|v| v.scale()).collect();
    s.sort_by(f64::total_cmp);
    s.get(s.len() / 2).copied().unwrap_or(1.0)
}

/// The bundle adjustment's matches: up to [`MAX_OBS_PER_PAIR`] of each edge's inliers (evenly
/// taken), and the edge each came from.
fn obs_of(views: &[View], edges: &[RotPair], placed: &[bool]) -> (Vec<Obs>, Vec<usize>) {
    let mut obs = Vec::new();
    let mut owner = Vec::new();
    for (k, e) in edges.iter().enumerate() {
        if !(placed[e.a] && placed[e.b]) {
            continue;
        }
        let step = e.inliers.len().div_ceil(MAX_OBS_PER_PAIR).max(1);
        for &(ia, ib) in e.inliers.iter().step_by(step) {
            obs.push(Obs {
                a: e.a,
                b: e.b,
                pa: views[e.a].pts[ia as usize],
                pb: views[e.b].pts[ib as usize],
            });
            owner.push(k);
        }
    }
    (obs, owner)
}

/// The largest group of `edges`: spanning-tree start, bundle adjustment, and removal of edges
/// the adjusted cameras do not explain, until none is removed.
fn solve_group(
    views: &[View],
    mut edges: Vec<RotPair>,
    f: f64,
    dlog_f: &[f64],
    kappa: f64,
    lens: bool,
    opt: &Options,
) -> Option<Solution> {
    let n = views.len();
    let s_med = median_scale(views);
    let mut dropped = Vec::new();
    for _round in 0..6 {
        let gedges: Vec<Edge> = edges
            .iter()
            .map(|e| Edge {
                a: e.a,
                b: e.b,
                weight: e.inliers.len() as f64,
                relative: e.relative,
            })
            .collect();
        let comps = graph::components(n, &gedges);
        let main = comps.into_iter().next().filter(|c| c.len() >= 2)?;
        let mut placed = vec![false; n];
        for &i in &main {
            placed[i] = true;
        }
        let mut weight = vec![0.0; n];
        for e in &gedges {
            weight[e.a] += e.weight;
            weight[e.b] += e.weight;
        }
        let root = *main
            .iter()
            .max_by(|&&a, &&b| weight[a].total_cmp(&weight[b]).then(b.cmp(&a)))?;
        let tree = graph::spanning_tree_rotations(n, &gedges, root);
        let mut state = State {
            rotations: tree.iter().map(|r| r.unwrap_or(DMat3::IDENTITY)).collect(),
            f,
            dlog_f: dlog_f.to_vec(),
            kappa,
            lens: views.first().map_or(Lens::Rectilinear, |v| v.lens),
        };
        let (obs, owner) = obs_of(views, &edges, &placed);
        let bo = BundleOptions {
            huber_px: 1.0 / s_med,
            refine_kappa: lens,
            ..Default::default()
        };
        let rep = bundle::adjust(&mut state, &obs, &placed, root, &bo);
        // Verification: an edge most of whose matches the cameras do not explain is wrong.
        let res = bundle::residuals(&state, &obs, state.f);
        let mut good = vec![0usize; edges.len()];
        let mut total = vec![0usize; edges.len()];
        for ((r, &k), o) in res.iter().zip(&owner).zip(&obs) {
            total[k] += 1;
            let tau = 2.0 * opt.tau_px / views[o.b].scale();
            if *r < tau {
                good[k] += 1;
            }
        }
        let bad: Vec<usize> = (0..edges.len())
            .filter(|&k| total[k] > 0 && (good[k] as f64) < 0.5 * total[k] as f64)
            .collect();
        if bad.is_empty() {
            return Some(Solution {
                state,
                placed,
                edges,
                dropped,
                root,
                rms_px: rep.rms_px,
                matches: obs.len(),
            });
        }
        // Drop the worst-explained half of the bad edges (at least one): a wrong edge pulls its
        // neighbours' edges off too, and those come back once it is gone.
        let mut bad = bad;
        bad.sort_by(|&x, &y| {
            (good[x] as f64 / total[x] as f64).total_cmp(&(good[y] as f64 / total[y] as f64))
        });
        bad.truncate(bad.len().div_ceil(2));
        bad.sort_unstable();
        for &k in bad.iter().rev() {
            let e = edges.remove(k);
            dropped.push((e.a, e.b));
        }
    }
    None
}

/// Fits every homography pair's rotation at the focal lengths of `f` and `dlog_f`.
fn rotation_edges(ctx: &Context, f: f64, dlog_f: &[f64], kappa: f64) -> (Vec<RotPair>, Vec<usize>) {
    let mut best_rot = vec![0usize; ctx.views.len()];
    let edges = ctx
        .hom
        .iter()
        .filter_map(|h| {
            let fa = f * dlog_f[h.a].exp();
            let fb = f * dlog_f[h.b].exp();
            let (r, c) = pairs::rotation_pair(
                ctx.views,
                h,
                fa,
                fb,
                kappa,
                ctx.opt.tau_px,
                ctx.opt.min_inliers,
            );
            best_rot[h.a] = best_rot[h.a].max(c);
            best_rot[h.b] = best_rot[h.b].max(c);
            r
        })
        .collect();
    (edges, best_rot)
}

/// Focal length per photo where one clearly differs (a bundle adjustment with a prior on each
/// photo's offset, gauged to the median photo); then the flagged photos' offsets free and the
/// rest shared.
fn per_photo_focal(ctx: &Context, sol: &mut Solution, lens: bool) {
    let views = ctx.views;
    let n = views.len();
    let opt = ctx.opt;
    let s_med = median_scale(views);
    let (obs, _) = obs_of(views, &sol.edges, &sol.placed);
    let mut per = sol.state.clone();
    bundle::adjust(
        &mut per,
        &obs,
        &sol.placed,
        sol.root,
        &BundleOptions {
            huber_px: 1.0 / s_med,
            per_photo_focal: true,
            refine_kappa: lens,
            ..Default::default()
        },
    );
    // The offsets' gauge: the median placed photo has the shared focal length.
    let mut ds: Vec<f64> = (0..n)
        .filter(|&i| sol.placed[i])
        .map(|i| per.dlog_f[i])
        .collect();
    ds.sort_by(f64::total_cmp);
    let med = ds.get(ds.len() / 2).copied().unwrap_or(0.0);
    per.f *= med.exp();
    for d in &mut per.dlog_f {
        *d -= med;
    }
    let own: Vec<bool> = per
        .dlog_f
        .iter()
        .zip(&sol.placed)
        .map(|(d, &p)| p && d.abs() >= opt.per_photo_focal_min)
        .collect();
    let mut fin = per;
    for (d, &o) in fin.dlog_f.iter_mut().zip(&own) {
        if !o {
            *d = 0.0;
        }
    }
    // Last: the flagged photos' focal lengths free with no prior to speak of (the shared f is
    // fixed by the others), the rest shared.
    let rep = bundle::adjust_masked(
        &mut fin,
        &obs,
        &sol.placed,
        sol.root,
        &BundleOptions {
            huber_px: 1.0 / s_med,
            per_photo_focal: own.iter().any(|&o| o),
            refine_kappa: lens,
            prior_sigma: 1.0,
            ..Default::default()
        },
        Some(&own),
    );
    sol.rms_px = rep.rms_px;
    sol.state = fin;
}

/// The placement step.
pub fn place_all(ctx: &Context, times: &mut StageTimes) -> Result<Placement, AutoError> {
    let clock = Clock::start();
    let views = ctx.views;
    let n = views.len();
    let opt = ctx.opt;
    let rays: Vec<focal::PairRays> = ctx
        .hom
        .iter()
        .map(|h| h.rays(views, opt.tau_px, 40))
        .collect();
    // One pair cannot tell a lens's distortion from its focal length: the lens term is only
    // estimated from two pairs on.
    let lens = opt.lens && ctx.hom.len() >= 2;
    let sw = if lens {
        focal::sweep_with_lens(&rays, ctx.f_range.0, ctx.f_range.1)
    } else {
        focal::sweep(&rays, ctx.f_range.0, ctx.f_range.1, 0.03, 0.0)
    };
    let sweep = sw.as_ref().map(|s| s.f);
    let hs: Vec<DMat3> = ctx.hom.iter().map(|h| h.h).collect();
    let from_h = focal::from_homographies(&hs)
        .map(|f| f * ctx.norm)
        .filter(|f| f.is_finite() && *f > 0.0);
    let (f0, kappa0) = match opt.focal_method {
        FocalMethod::Sweep => match &sw {
            Some(s) => (Some(s.f), s.kappa),
            None => (from_h, 0.0),
        },
        FocalMethod::Homographies => (from_h.or(sweep), 0.0),
    };
    let Some(f0) = f0 else {
        return Err(AutoError::NothingPlaced(reasons(ctx, &[], &[], &[], None)));
    };
    let mut dlog: Vec<f64> = (0..n)
        .map(|i| pairs::focal_factor(i, ctx.hom, views, f0, kappa0, opt.tau_px).ln())
        .collect();
    times.focal += clock.seconds();
    let clock = Clock::start();

    // Two passes: pairs fitted at the first focal length, then again at the adjusted one.
    let mut f = f0;
    let mut kappa = kappa0;
    let mut sol: Option<Solution> = None;
    let mut best_rot = vec![0; n];
    let mut n_rot = 0;
    let mut last_edges: Vec<RotPair> = Vec::new();
    for _pass in 0..if ctx.quick { 1 } else { 2 } {
        let (edges, br) = rotation_edges(ctx, f, &dlog, kappa);
        n_rot = edges.len();
        last_edges = edges.clone();
        best_rot = br;
        let Some(s) = solve_group(views, edges, f, &dlog, kappa, lens, opt) else {
            break;
        };
        f = s.state.f;
        kappa = s.state.kappa;
        dlog = s.state.dlog_f.clone();
        sol = Some(s);
    }
    let Some(mut sol) = sol else {
        return Err(AutoError::NothingPlaced(reasons(
            ctx,
            &best_rot,
            &[],
            &[],
            None,
        )));
    };

    // Photos the features left out of the largest group: pairs searched by their pixels.
    let joined_views;
    let joined_ctx;
    let orig = ctx;
    let ctx = match (!ctx.quick && opt.dense && sol.placed.iter().any(|&p| !p))
        .then(|| dense_join(ctx, &sol, lens))
        .flatten()
    {
        Some((v, s)) => {
            sol = s;
            joined_views = v;
            joined_ctx = Context {
                views: &joined_views,
                ..*ctx
            };
            &joined_ctx
        }
        None => ctx,
    };

    if !ctx.quick {
        per_photo_focal(ctx, &mut sol, lens);
    }

    let placed_views: Vec<Option<PlacedView>> = (0..n)
        .map(|i| {
            sol.placed[i].then(|| PlacedView {
                r: sol.state.rotations[i],
                f: sol.state.focal_of(i),
                width: views[i].width,
                height: views[i].height,
                lens: views[i].lens,
            })
        })
        .collect();
    let mut adjacency = overlap::adjacency(&placed_views, 0.1);
    for e in &sol.edges {
        let p = [e.a.min(e.b), e.a.max(e.b)];
        if sol.placed[e.a] && sol.placed[e.b] && !adjacency.contains(&p) {
            adjacency.push(p);
        }
    }
    adjacency.sort_unstable();
    let pair_table = ctx
        .hom
        .iter()
        .map(|h| {
            let rot = last_edges
                .iter()
                .find(|e| e.a == h.a && e.b == h.b)
                .map_or(0, |e| e.inliers.len());
            let kept = sol.edges.iter().any(|e| e.a == h.a && e.b == h.b);
            (h.a, h.b, h.matches.len(), h.inliers.len(), rot, kept)
        })
        .collect();
    let unplaced = reasons(orig, &best_rot, &sol.edges, &sol.dropped, Some(&sol.placed));
    times.placement += clock.seconds();
    let report = Report {
        corners: views.iter().map(|v| v.pts.len()).collect(),
        pairs_full: 0,
        pairs_guided: 0,
        screen_placed: 0,
        texture: views.iter().map(|v| v.texture).collect(),
        pairs_homography: ctx.hom.len(),
        pairs_rotation: n_rot,
        pairs_kept: sol.edges.len(),
        focal_sweep: sweep,
        focal_homographies: from_h,
        focal_initial: f0,
        rms_px: sol.rms_px,
        matches: sol.matches,
        root: sol.root,
        pairs: pair_table,
        times: *times,
    };
    let (w0, h0) = {
        let mut sz: Vec<(usize, usize)> = views.iter().map(|v| (v.width, v.height)).collect();
        sz.sort_unstable();
        sz[sz.len() / 2]
    };
    let r_max = (w0 as f64 / 2.0).hypot(h0 as f64 / 2.0) / sol.state.f;
    Ok(Placement {
        lens: sol.state.lens,
        kappa: sol.state.kappa,
        k1: super::geometry::k1_from_kappa(sol.state.kappa, r_max),
        rotations: (0..n)
            .map(|i| {
                if sol.placed[i] {
                    mat_to_quat(sol.state.rotations[i])
                } else {
                    [1.0, 0.0, 0.0, 0.0]
                }
            })
            .collect(),
        placed: sol.placed.clone(),
        focal: sol.state.f,
        focal_per_photo: (0..n)
            .map(|i| (sol.placed[i] && sol.state.dlog_f[i] != 0.0).then(|| sol.state.focal_of(i)))
            .collect(),
        adjacency,
        unplaced,
        report,
    })
}

/// Most pairs the dense fallback searches in one placement (each about 0.1 s): a photo left out
/// is tried against every photo outside its group, the largest group's first.
const MAX_DENSE_PAIRS: usize = 64;

/// The dense fallback ([`dense`]): the pairs between photos the feature pairs left in different
/// groups (of textured photos, rectilinear) searched by their pixels at the solved focal length;
/// the trusted ones join the feature pairs as matches (added to copies of the views) and the
/// group is solved again. The views and the solution when that places more photos.
fn dense_join(ctx: &Context, sol: &Solution, lens: bool) -> Option<(Vec<View>, Solution)> {
    let views = ctx.views;
    let n = views.len();
    if ctx.photos.len() != n || !views.iter().all(|v| v.lens.is_rectilinear()) {
        return None;
    }
    let f = sol.state.f;
    let gedges: Vec<Edge> = sol
        .edges
        .iter()
        .map(|e| Edge {
            a: e.a,
            b: e.b,
            weight: 1.0,
            relative: e.relative,
        })
        .collect();
    let mut comp = vec![0usize; n];
    for (k, c) in graph::components(n, &gedges).iter().enumerate() {
        for &i in c {
            comp[i] = k;
        }
    }
    let main = comp[sol.root];
    let usable = |i: usize| !ctx.too_small[i] && views[i].texture >= MIN_TEXTURE;
    let mut todo: Vec<(usize, usize)> = (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .filter(|&(i, j)| comp[i] != comp[j] && usable(i) && usable(j))
        .collect();
    todo.sort_by_key(|&(i, j)| comp[i] != main && comp[j] != main);
    todo.truncate(MAX_DENSE_PAIRS);
    if todo.is_empty() {
        return None;
    }
    let dv: Vec<Option<DenseView>> = (0..n)
        .map(|i| todo.iter().any(|&(a, b)| a == i || b == i))
        .zip(ctx.photos)
        .map(|(used, p)| used.then(|| DenseView::new(p)))
        .collect();
    let mut out = views.to_vec();
    let mut edges = sol.edges.clone();
    // The groups joined so far (union-find over the groups) and each group's trusted pairs: a
    // pair is not searched once its two groups are joined and each has two trusted pairs (two
    // pairs per photo close the loops that check them; more cost time and add nothing).
    let mut parent: Vec<usize> = (0..n).collect();
    let find = graph::find;
    let mut links = vec![0usize; n];
    for &(a, b) in &todo {
        let (ca, cb) = (comp[a], comp[b]);
        let (ra, rb) = (find(&mut parent, ca), find(&mut parent, cb));
        if ra == rb && links[ca] >= 2 && links[cb] >= 2 {
            continue;
        }
        let (Some(da), Some(db)) = (&dv[a], &dv[b]) else {
            continue;
        };
        let Some(p) = dense::search(da, db, f).filter(|p| p.trusted()) else {
            continue;
        };
        let gm = dense::grid_matches(
            p.relative,
            f,
            (views[a].width, views[a].height),
            (views[b].width, views[b].height),
        );
        let mut inliers = Vec::with_capacity(gm.len());
        for (pa, pb) in gm {
            inliers.push((out[a].pts.len() as u32, out[b].pts.len() as u32));
            out[a].pts.push(pa);
            out[b].pts.push(pb);
        }
        parent[ra] = rb;
        links[ca] += 1;
        links[cb] += 1;
        edges.push(RotPair {
            a,
            b,
            relative: p.relative,
            n_matches: inliers.len(),
            inliers,
        });
    }
    if edges.len() == sol.edges.len() {
        return None;
    }
    let placed = |s: &Solution| s.placed.iter().filter(|&&p| p).count();
    let s = solve_group(
        &out,
        edges,
        f,
        &sol.state.dlog_f,
        sol.state.kappa,
        lens,
        ctx.opt,
    )?;
    (placed(&s) > placed(sol)).then_some((out, s))
}

fn list(v: &[usize]) -> String {
    let s: Vec<String> = v.iter().map(|i| i.to_string()).collect();
    match s.len() {
        0 => String::new(),
        1 => format!("photo {}", s[0]),
        _ => format!("photos {}", s.join(", ")),
    }
}

/// Plain-words reasons for the photos not placed (all photos when `placed` is None).
fn reasons(
    ctx: &Context,
    best_rot: &[usize],
    edges: &[RotPair],
    dropped: &[(usize, usize)],
    placed: Option<&[bool]>,
) -> Vec<Unplaced> {
    let n = ctx.views.len();
    (0..n)
        .filter(|&i| !placed.is_some_and(|p| p[i]))
        .map(|i| {
            let v = &ctx.views[i];
            let reason = if ctx.too_small[i] {
                format!(
                    "too small to find features in ({}×{} pixels)",
                    v.width, v.height
                )
            } else if v.pts.len() < 20 {
                format!("too little texture: only {} corners found", v.pts.len())
            } else if v.texture < MIN_TEXTURE && !ctx.hom.iter().any(|h| h.a == i || h.b == i) {
                format!(
                    "too little detail to match: {:.0} % of it has texture (plain sky, haze or \
                     blur)",
                    100.0 * v.texture
                )
            } else if !ctx.hom.iter().any(|h| h.a == i || h.b == i) {
                let (m, j) = ctx.best_matches[i];
                if j == usize::MAX || m == 0 {
                    "no other photo shares any matching features with it".to_string()
                } else {
                    format!(
                        "no other photo shares enough matching features with it (at most {m} \
                         candidate matches, with photo {j}, and no consistent view between them)"
                    )
                }
            } else if !edges.iter().any(|e| e.a == i || e.b == i)
                && !dropped.iter().any(|&(a, b)| a == i || b == i)
            {
                let others: Vec<usize> = ctx
                    .hom
                    .iter()
                    .filter(|h| h.a == i || h.b == i)
                    .map(|h| if h.a == i { h.b } else { h.a })
                    .collect();
                format!(
                    "its matches with {} fit no camera turning about one point (at most {} \
                     agree)",
                    list(&others),
                    best_rot.get(i).copied().unwrap_or(0)
                )
            } else if !edges.iter().any(|e| e.a == i || e.b == i) {
                let others: Vec<usize> = dropped
                    .iter()
                    .filter(|&&(a, b)| a == i || b == i)
                    .map(|&(a, b)| if a == i { b } else { a })
                    .collect();
                format!(
                    "its matches with {} disagree with where the other photos were placed",
                    list(&others)
                )
            } else {
                let mut others: Vec<usize> = edges
                    .iter()
                    .filter(|e| e.a == i || e.b == i)
                    .map(|e| if e.a == i { e.b } else { e.a })
                    .collect();
                others.sort_unstable();
                others.dedup();
                format!(
                    "it overlaps only {}, which do not connect to the largest group of photos",
                    list(&others)
                )
            };
            Unplaced { index: i, reason }
        })
        .collect()
}

/// Pairs worth matching in full, per photo i the later photos j: all pairs for a small set;
/// otherwise every pair of a photo the screening could not place but which has some detail, a
/// pair whose screening found a consensus of `min_screen` matches (and at least 15 %
/// of them: skies match skies by chance, but not consistently), a pair the screening placement
/// predicts to overlap (2 % of the views), and for a photo with at most one screening neighbour
/// (the end of a chain: a loop the screening could not close has its gap there) every pair whose
/// view cones come within 20° of touching.
pub fn candidates(
    views: &[View],
    screen_counts: &[(usize, usize, usize, usize)],
    first: Option<&Placement>,
    min_screen: usize,
) -> Vec<Vec<(usize, Plan)>> {
    let n = views.len();
    let all = || {
        (0..n)
            .map(|i| (i + 1..n).map(|j| (j, Plan::Full)).collect())
            .collect()
    };
    if n <= 8 {
        return all();
    }
    let Some(pl) = first else {
        return all();
    };
    let mut c: Vec<Vec<Option<Plan>>> = vec![vec![None; n]; n];
    for &(i, j, m, inl) in screen_counts {
        if inl >= min_screen && inl as f64 >= 0.15 * m as f64 {
            c[i][j] = Some(Plan::Full);
        }
    }
    let pv: Vec<Option<PlacedView>> = (0..n)
        .map(|i| {
            pl.placed[i].then(|| PlacedView {
                r: super::geometry::quat_to_mat(pl.rotations[i]),
                f: pl.focal_per_photo[i].unwrap_or(pl.focal),
                width: views[i].width,
                height: views[i].height,
                lens: views[i].lens,
            })
        })
        .collect();
    let mut degree = vec![0usize; n];
    for &(a, b, _, _, _, kept) in &pl.report.pairs {
        if kept {
            degree[a] += 1;
            degree[b] += 1;
        }
    }
    let cone = |v: &PlacedView| {
        let half = ((v.width as f64 / 2.0).hypot(v.height as f64 / 2.0) / v.f).atan();
        (v.r.transpose() * DVec3::Z, half)
    };
    let margin = 20f64.to_radians();
    for i in 0..n {
        for j in i + 1..n {
            let (Some(a), Some(b)) = (&pv[i], &pv[j]) else {
                // A photo the screening could not place, with some detail: every pair.
                let weak = |k: usize| !pl.placed[k] && views[k].texture >= MIN_TEXTURE;
                // (Matching its corners against the other's screening set first, a third of the
                // work, lost two partly textured photos of 280 on the 3-row sets: not worth it.)
                if weak(i) || weak(j) {
                    c[i][j] = Some(Plan::Full);
                }
                continue;
            };
            let ((za, ha), (zb, hb)) = (cone(a), cone(b));
            let ang = za.dot(zb).clamp(-1.0, 1.0).acos();
            if ang >= ha + hb + margin {
                continue;
            }
            let chain_end = degree[i] <= 1 || degree[j] <= 1;
            if chain_end {
                c[i][j] = Some(Plan::Full);
            } else if 0.5 * (overlap::fraction(a, b) + overlap::fraction(b, a)) > 0.02 {
                // Placed within a closed network: the prediction is good enough to guide.
                let guide = Guide {
                    relative: b.r * a.r.transpose(),
                    fa: a.f,
                    fb: b.f,
                    kappa: pl.kappa,
                };
                c[i][j] = Some(Plan::Guided(guide));
            }
        }
    }
    (0..n)
        .map(|i| (i + 1..n).filter_map(|j| c[i][j].map(|g| (j, g))).collect())
        .collect()
}
