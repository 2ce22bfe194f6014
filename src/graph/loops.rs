//! Loop-closure figures for any set of relative rotations on the adjacency graph.
//!
//! The cycle basis is the set of *fundamental cycles* of the breadth-first spanning tree from the base
//! image: one cycle per pair not in the tree (so `pairs − images + 1` cycles for a connected graph).
//! For each cycle the relative rotations are composed around it; the angle of the product is the loop
//! gap (exactly 0, up to rounding, when the relative rotations come from absolute ones, as in the
//! global method; the pairwise estimates' inconsistency for the local method).
//!
//! The seam misalignment in pixels is measured where the chain closes: for the closing pair `(a, b)`
//! the pixels of `a` (a 32×24 grid) are mapped into `b` once by the direct estimate `R_ab` and once by
//! the rotation composed along the tree path from a to b; the figure is the mean distance between the
//! two, over the samples whose direct image lands inside `b`.
//!
//! Relative rotations follow [`crate::geometry::rotation`]: `R_ab = R_b R_aᵀ` maps a ray of camera a to camera b.

use glam::DMat3;

use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{angle_of, quat_to_mat, Quat};

/// A breadth-first spanning tree of the pair graph.
#[derive(Clone, Debug, PartialEq)]
pub struct SpanningTree {
    /// Per image `(parent image, pair index)`; `None` for the root and for unreachable images.
    pub parent: Vec<Option<(usize, usize)>>,
    /// Images in the order they were reached (root first).
    pub order: Vec<usize>,
    /// Depth (edges from the root); `usize::MAX` when unreachable.
    pub depth: Vec<usize>,
    /// Per pair whether it is a tree edge.
    pub in_tree: Vec<bool>,
}

/// Breadth-first spanning tree from `root`. Neighbours are visited in ascending image order, so the
/// tree is deterministic. Pairs naming images `≥ n` are ignored.
pub fn bfs_tree(n: usize, pairs: &[[usize; 2]], root: usize) -> SpanningTree {
    let mut adj: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
    for (e, &[a, b]) in pairs.iter().enumerate() {
        if a < n && b < n && a != b {
            adj[a].push((b, e));
            adj[b].push((a, e));
        }
    }
    for l in &mut adj {
        l.sort_unstable();
    }
    let mut parent = vec![None; n];
    let mut depth = vec![usize::MAX; n];
    let mut in_tree = vec![false; pairs.len()];
    let mut order = Vec::with_capacity(n);
    if root < n {
        depth[root] = 0;
        order.push(root);
        let mut head = 0;
        while head < order.len() {
            let x = order[head];
            head += 1;
            for &(y, e) in &adj[x] {
                if depth[y] == usize::MAX {
                    depth[y] = depth[x] + 1;
                    parent[y] = Some((x, e));
                    in_tree[e] = true;
                    order.push(y);
                }
            }
        }
    }
    SpanningTree {
        parent,
        order,
        depth,
        in_tree,
    }
}

/// One fundamental cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct Cycle {
    /// Images around the cycle: `nodes[0] = a` … `nodes[last] = b` along the tree, closed by the pair
    /// `b → a`.
    pub nodes: Vec<usize>,
    /// Pair indices of the steps `nodes[k] → nodes[k+1]` (tree edges).
    pub tree_edges: Vec<usize>,
    /// Index of the closing (non-tree) pair.
    pub closing: usize,
}

/// The fundamental cycles of the BFS spanning tree from `root` (one per non-tree pair between
/// reachable images), in pair order.
pub fn fundamental_cycles(n: usize, pairs: &[[usize; 2]], root: usize) -> Vec<Cycle> {
    let t = bfs_tree(n, pairs, root);
    let mut out = Vec::new();
    for (e, &[a, b]) in pairs.iter().enumerate() {
        if t.in_tree[e] || a >= n || b >= n || a == b {
            continue;
        }
        if t.depth[a] == usize::MAX || t.depth[b] == usize::MAX {
            continue;
        }
        // Climb both ends to the lowest common ancestor.
        let (mut x, mut y) = (a, b);
        let (mut up, mut down) = (vec![], vec![]); // (node, edge) steps
        while t.depth[x] > t.depth[y] {
            let (p, pe) = t.parent[x].unwrap_or((x, e));
            up.push((x, pe));
            x = p;
        }
        while t.depth[y] > t.depth[x] {
            let (p, pe) = t.parent[y].unwrap_or((y, e));
            down.push((y, pe));
            y = p;
        }
        while x != y {
            let (px, pex) = t.parent[x].unwrap_or((x, e));
            let (py, pey) = t.parent[y].unwrap_or((y, e));
            up.push((x, pex));
            down.push((y, pey));
            x = px;
            y = py;
        }
        let mut nodes: Vec<usize> = up.iter().map(|s| s.0).collect();
        let mut tree_edges: Vec<usize> = up.iter().map(|s| s.1).collect();
        nodes.push(x);
        for &(node, edge) in down.iter().rev() {
            tree_edges.push(edge);
            nodes.push(node);
        }
        out.push(Cycle {
            nodes,
            tree_edges,
            closing: e,
        });
    }
    out
}

/// `R_b R_aᵀ` for every pair `[a, b]`, from absolute world→camera rotations.
pub fn relative_from_absolute(q: &[Quat], pairs: &[[usize; 2]]) -> Vec<DMat3> {
    pairs
        .iter()
        .map(|&[a, b]| quat_to_mat(q[b]) * quat_to_mat(q[a]).transpose())
        .collect()
}

/// The rotation taking camera `from` to camera `to` across pair `e` (`R_e` or its transpose).
#[inline]
fn step(pairs: &[[usize; 2]], rel: &[DMat3], e: usize, from: usize) -> DMat3 {
    if pairs[e][0] == from {
        rel[e]
    } else {
        rel[e].transpose()
    }
}

/// Loop-closure figures of one cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopClosure {
    pub cycle: Cycle,
    /// The closing pair `[a, b]` as walked (a = first node, b = last node).
    pub closing_pair: [usize; 2],
    /// Angle of the rotation composed around the cycle, degrees.
    pub angle_deg: f64,
    /// Mean seam displacement at the closing pair, pixels (`None`: no sample landed inside b).
    pub gap_px: Option<f64>,
}

/// Loop-closure figures for every fundamental cycle. `rel[e]` is `R_ab` for `pairs[e] = [a, b]`;
/// `k`, `width`, `height` are the cameras' intrinsics and image size (for the pixel figure).
pub fn loop_closures(
    n: usize,
    pairs: &[[usize; 2]],
    rel: &[DMat3],
    root: usize,
    k: &Intrinsics,
    width: usize,
    height: usize,
) -> Vec<LoopClosure> {
    if rel.len() != pairs.len() {
        return Vec::new();
    }
    fundamental_cycles(n, pairs, root)
        .into_iter()
        .map(|c| {
            let mut path = DMat3::IDENTITY; // camera nodes[0] → camera nodes[k]
            for (s, &e) in c.tree_edges.iter().enumerate() {
                path = step(pairs, rel, e, c.nodes[s]) * path;
            }
            let a = c.nodes[0];
            let b = *c.nodes.last().unwrap_or(&a);
            let direct = step(pairs, rel, c.closing, a); // a → b
            let around = direct.transpose() * path; // a → … → b → a
            let angle_deg = angle_of(around).to_degrees();
            let gap_px = seam_gap_px(&direct, &path, k, width, height);
            LoopClosure {
                cycle: c,
                closing_pair: [a, b],
                angle_deg,
                gap_px,
            }
        })
        .collect()
}

/// Mean distance in image b between pixels of a mapped by two rotations a → b (samples whose first
/// image lands inside b).
pub fn seam_gap_px(
    direct: &DMat3,
    composed: &DMat3,
    k: &Intrinsics,
    width: usize,
    height: usize,
) -> Option<f64> {
    let (nx, ny) = (32, 24);
    let (mut sum, mut cnt) = (0.0, 0usize);
    for j in 0..ny {
        for i in 0..nx {
            let u = (i as f64 + 0.5) * width as f64 / nx as f64 - 0.5;
            let v = (j as f64 + 0.5) * height as f64 / ny as f64 - 0.5;
            let r = k.unproject(u, v);
            let (Some(p), Some(q)) = (k.project(*direct * r), k.project(*composed * r)) else {
                continue;
            };
            if p.0 < -0.5 || p.1 < -0.5 || p.0 > width as f64 - 0.5 || p.1 > height as f64 - 0.5 {
                continue;
            }
            sum += (p.0 - q.0).hypot(p.1 - q.1);
            cnt += 1;
        }
    }
    (cnt > 0).then(|| sum / cnt as f64)
}

/// Summary over all cycles: `(cycles, max angle deg, max gap px)` (zeros when there is no cycle;
/// cycles without a pixel figure count as 0 px).
pub fn summary(closures: &[LoopClosure]) -> (usize, f64, f64) {
    let ang = closures.iter().map(|c| c.angle_deg).fold(0.0, f64::max);
    let px = closures
        .iter()
        .map(|c| c.gap_px.unwrap_or(0.0))
        .fold(0.0, f64::max);
    (closures.len(), ang, px)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation::{axis_angle, from_yaw_pitch_roll};
    use glam::DVec3;

    fn ring(n: usize) -> Vec<[usize; 2]> {
        let mut p: Vec<[usize; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
        p.push([0, n - 1]);
        p
    }

    #[test]
    fn cycle_basis_has_the_right_size_and_closes() {
        let mut pairs = ring(6);
        pairs.push([1, 4]);
        let cycles = fundamental_cycles(6, &pairs, 0);
        assert_eq!(cycles.len(), pairs.len() - 6 + 1);
        for c in &cycles {
            let [a, b] = pairs[c.closing];
            let (first, last) = (c.nodes[0], *c.nodes.last().unwrap());
            assert!((first, last) == (a, b) || (first, last) == (b, a));
            assert_eq!(c.tree_edges.len(), c.nodes.len() - 1);
            for (s, &e) in c.tree_edges.iter().enumerate() {
                let [x, y] = pairs[e];
                let (u, v) = (c.nodes[s], c.nodes[s + 1]);
                assert!((x, y) == (u, v) || (x, y) == (v, u));
            }
        }
        let t = bfs_tree(6, &pairs, 0);
        assert_eq!(t.in_tree.iter().filter(|&&b| b).count(), 5);
    }

    #[test]
    fn absolute_rotations_close_and_a_perturbed_pair_does_not() {
        let n = 8;
        let q: Vec<Quat> = (0..n)
            .map(|i| from_yaw_pitch_roll(i as f64 * std::f64::consts::TAU / n as f64, 0.02, 0.0))
            .collect();
        let pairs = ring(n);
        let k = Intrinsics::from_hfov(70.0, 320, 240).unwrap();
        let mut rel = relative_from_absolute(&q, &pairs);
        let lc = loop_closures(n, &pairs, &rel, 0, &k, 320, 240);
        assert_eq!(lc.len(), 1);
        assert!(lc[0].angle_deg < 1e-9 && lc[0].gap_px.unwrap() < 1e-9);
        // Perturb one tree pair by 0.5° about the vertical: the loop opens by 0.5°, ≈ f·0.5° px.
        rel[2] = axis_angle(DVec3::Y, 0.5f64.to_radians()) * rel[2];
        let lc = loop_closures(n, &pairs, &rel, 0, &k, 320, 240);
        assert!((lc[0].angle_deg - 0.5).abs() < 1e-6, "{}", lc[0].angle_deg);
        let px = lc[0].gap_px.unwrap();
        let approx = k.f * 0.5f64.to_radians();
        assert!(px > 0.8 * approx && px < 1.5 * approx, "{px} vs {approx}");
        assert_eq!(summary(&lc).0, 1);
    }
}
