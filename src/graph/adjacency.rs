//! Which photos overlap: explicit pairs, capture grids, view-cone overlap, connectivity.

use glam::DVec3;

use crate::error::{Error, Result};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{quat_to_mat, Quat};

/// Fraction of image i's view (sampled on a 24×24 grid) that falls inside image j.
pub fn overlap_fraction(qi: Quat, qj: Quat, k: &Intrinsics, w: usize, h: usize) -> f64 {
    overlap_fraction_sized(qi, qj, k, k, (w, h), (w, h))
}

/// [`overlap_fraction`] for photos of different sizes: intrinsics and `(width, height)` of each.
pub fn overlap_fraction_sized(
    qi: Quat,
    qj: Quat,
    ki: &Intrinsics,
    kj: &Intrinsics,
    (wi, hi): (usize, usize),
    (wj, hj): (usize, usize),
) -> f64 {
    let m = quat_to_mat(qj) * quat_to_mat(qi).transpose();
    let n = 24;
    let mut inside = 0;
    for a in 0..n {
        for b in 0..n {
            let u = (b as f64 + 0.5) * wi as f64 / n as f64 - 0.5;
            let v = (a as f64 + 0.5) * hi as f64 / n as f64 - 0.5;
            if let Some((x, y)) = kj.project(m * ki.unproject(u, v)) {
                if x >= -0.5 && x <= wj as f64 - 0.5 && y >= -0.5 && y <= hj as f64 - 0.5 {
                    inside += 1;
                }
            }
        }
    }
    inside as f64 / (n * n) as f64
}

/// Pairs `(i < j)` whose views overlap by more than `threshold` (mean of both directions), as
/// `../shared/bench/synth.py` defines adjacency. A cheap cone test skips pairs far apart.
pub fn from_view_overlap(
    rots: &[Quat],
    k: &Intrinsics,
    w: usize,
    h: usize,
    threshold: f64,
) -> Vec<[usize; 2]> {
    from_view_overlap_sized(rots, k, &vec![(w, h); rots.len()], threshold)
}

/// [`from_view_overlap`] for photos of different sizes: `k` is for `sizes[0]`, the others have
/// [`Intrinsics::for_image`].
pub fn from_view_overlap_sized(
    rots: &[Quat],
    k: &Intrinsics,
    sizes: &[(usize, usize)],
    threshold: f64,
) -> Vec<[usize; 2]> {
    let Some(&(w0, h0)) = sizes.first() else {
        return Vec::new();
    };
    let ks: Vec<Intrinsics> = sizes
        .iter()
        .map(|&(w, h)| k.for_image(w0, h0, w, h))
        .collect();
    // Half-angle of each view cone: the widest corner ray (through the lens's distortion).
    let half_diag: Vec<f64> = sizes
        .iter()
        .zip(&ks)
        .map(|(&(w, h), k)| {
            let (wm, hm) = (w as f64 - 1.0, h as f64 - 1.0);
            [(0.0, 0.0), (wm, 0.0), (0.0, hm), (wm, hm)]
                .iter()
                .map(|&(u, v)| k.unproject(u, v).truncate().length().atan())
                .fold(0.0, f64::max)
                .max(((w as f64 / 2.0).hypot(h as f64 / 2.0) / k.f).atan())
        })
        .collect();
    let axes: Vec<DVec3> = rots
        .iter()
        .map(|&q| quat_to_mat(q).transpose() * DVec3::Z)
        .collect();
    let mut pairs = Vec::new();
    for i in 0..rots.len() {
        for j in i + 1..rots.len() {
            if axes[i].dot(axes[j]).clamp(-1.0, 1.0).acos() >= half_diag[i] + half_diag[j] {
                continue;
            }
            let f = 0.5
                * (overlap_fraction_sized(rots[i], rots[j], &ks[i], &ks[j], sizes[i], sizes[j])
                    + overlap_fraction_sized(rots[j], rots[i], &ks[j], &ks[i], sizes[j], sizes[i]));
            if f > threshold {
                pairs.push([i, j]);
            }
        }
    }
    pairs
}

/// Checks every pair names two different existing images; removes duplicates; orders `i < j`.
pub fn validate_pairs(pairs: &[[usize; 2]], n: usize) -> Result<Vec<[usize; 2]>> {
    let mut out: Vec<[usize; 2]> = Vec::with_capacity(pairs.len());
    for &[i, j] in pairs {
        if i >= n || j >= n {
            return Err(Error::BadPair {
                i,
                j,
                reason: format!(
                    "there are only {n} images (indices 0..{})",
                    n.saturating_sub(1)
                ),
            });
        }
        if i == j {
            return Err(Error::BadPair {
                i,
                j,
                reason: "an image cannot be paired with itself".into(),
            });
        }
        out.push([i.min(j), i.max(j)]);
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// Connected components of the pair graph (each sorted; ordered by first member).
pub fn components(pairs: &[[usize; 2]], n: usize) -> Vec<Vec<usize>> {
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for &[i, j] in pairs {
        let (a, b) = (find(&mut parent, i), find(&mut parent, j));
        if a != b {
            parent[a.max(b)] = a.min(b);
        }
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut root_slot = vec![usize::MAX; n];
    for x in 0..n {
        let r = find(&mut parent, x);
        if root_slot[r] == usize::MAX {
            root_slot[r] = groups.len();
            groups.push(Vec::new());
        }
        groups[root_slot[r]].push(x);
    }
    groups
}

/// Errors with the groups (by image name) when the pair graph is not connected.
pub fn check_connected(pairs: &[[usize; 2]], names: &[String]) -> Result<()> {
    let comps = components(pairs, names.len());
    if comps.len() <= 1 {
        return Ok(());
    }
    let groups = comps
        .iter()
        .map(|g| {
            let shown: Vec<&str> = g.iter().take(6).map(|&i| names[i].as_str()).collect();
            let more = if g.len() > 6 {
                format!(" and {} more", g.len() - 6)
            } else {
                String::new()
            };
            format!("[{}{more}]", shown.join(", "))
        })
        .collect::<Vec<_>>()
        .join(" ");
    Err(Error::Disconnected {
        n: comps.len(),
        groups,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::grid::Grid;

    #[test]
    fn ring_adjacency_closes_the_loop() {
        let g = Grid::parse("0:12").unwrap();
        let k = Intrinsics::from_hfov(60.0, 640, 480).unwrap();
        let pairs = from_view_overlap(&g.rotations(), &k, 640, 480, 0.1);
        assert!(pairs.contains(&[0, 1]) && pairs.contains(&[0, 11]) && pairs.contains(&[5, 6]));
        assert!(!pairs.contains(&[0, 6]));
        assert_eq!(components(&pairs, 12).len(), 1);
    }

    #[test]
    fn disconnected_graph_names_the_groups() {
        let names: Vec<String> = (0..4).map(|i| format!("img{i}.png")).collect();
        let err = check_connected(&[[0, 1], [2, 3]], &names)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("2 separate groups") && err.contains("[img0.png, img1.png]"),
            "{err}"
        );
        assert!(validate_pairs(&[[0, 7]], 4).is_err());
        assert!(validate_pairs(&[[2, 2]], 4).is_err());
        assert_eq!(validate_pairs(&[[1, 0], [0, 1]], 4).unwrap(), vec![[0, 1]]);
    }
}
