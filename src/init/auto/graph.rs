//! The match graph: connected components and the maximum-weight spanning tree that gives the
//! first absolute rotations.
//!
//! Why a spanning tree before the bundle adjustment: chaining the best-supported pairwise
//! rotations puts every photo within a fraction of a degree of its place (drift along a 12-photo
//! chain is a few tenths), well inside the bundle adjustment's basin, with no risk of averaging a
//! wrong pair into everything. Wrong pairs are found afterwards by their residuals.

use glam::DMat3;

/// An edge `a — b` with a weight and the relative rotation `R_b R_aᵀ`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    pub a: usize,
    pub b: usize,
    pub weight: f64,
    pub relative: DMat3,
}

/// The root of `x` in the union-find forest `p` (halving the path on the way).
pub fn find(p: &mut [usize], mut x: usize) -> usize {
    while p[x] != x {
        p[x] = p[p[x]];
        x = p[x];
    }
    x
}

/// Connected components of `n` nodes under `edges`, largest first (each sorted).
pub fn components(n: usize, edges: &[Edge]) -> Vec<Vec<usize>> {
    let mut parent: Vec<usize> = (0..n).collect();
    for e in edges {
        if e.a < n && e.b < n {
            let (ra, rb) = (find(&mut parent, e.a), find(&mut parent, e.b));
            if ra != rb {
                parent[ra] = rb;
            }
        }
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut root_of: Vec<Option<usize>> = vec![None; n];
    for i in 0..n {
        let r = find(&mut parent, i);
        match root_of[r] {
            Some(g) => groups[g].push(i),
            None => {
                root_of[r] = Some(groups.len());
                groups.push(vec![i]);
            }
        }
    }
    groups.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    groups
}

/// Absolute world→camera rotations by a maximum-weight spanning tree (Prim) from `root`:
/// `R_root = I`, and along an edge `R_b = M R_a` (or `R_a = Mᵀ R_b`). Nodes the tree does not
/// reach stay `None`.
pub fn spanning_tree_rotations(n: usize, edges: &[Edge], root: usize) -> Vec<Option<DMat3>> {
    let mut r: Vec<Option<DMat3>> = vec![None; n];
    if root >= n {
        return r;
    }
    r[root] = Some(DMat3::IDENTITY);
    loop {
        let mut best: Option<(f64, usize)> = None;
        for (k, e) in edges.iter().enumerate() {
            if e.a >= n || e.b >= n {
                continue;
            }
            if r[e.a].is_some() != r[e.b].is_some() && best.is_none_or(|b| e.weight > b.0) {
                best = Some((e.weight, k));
            }
        }
        let Some((_, k)) = best else { break };
        let e = edges[k];
        match (r[e.a], r[e.b]) {
            (Some(ra), None) => r[e.b] = Some(e.relative * ra),
            (None, Some(rb)) => r[e.a] = Some(e.relative.transpose() * rb),
            _ => {}
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rotation::{angle_of, exp_so3};
    use glam::DVec3;

    #[test]
    fn tree_chains_relative_rotations() {
        let truth: Vec<DMat3> = (0..4)
            .map(|k| exp_so3(DVec3::new(0.0, 0.4 * k as f64, 0.05)))
            .collect();
        let rel = |a: usize, b: usize| truth[b] * truth[a].transpose();
        let edges = vec![
            Edge {
                a: 0,
                b: 1,
                weight: 5.0,
                relative: rel(0, 1),
            },
            Edge {
                a: 2,
                b: 1,
                weight: 3.0,
                relative: rel(2, 1),
            },
            Edge {
                a: 2,
                b: 3,
                weight: 4.0,
                relative: rel(2, 3),
            },
        ];
        let r = spanning_tree_rotations(5, &edges, 1);
        assert!(r[4].is_none());
        for i in 0..4 {
            let want = truth[i] * truth[1].transpose();
            assert!(angle_of(r[i].unwrap().transpose() * want) < 1e-12);
        }
        let c = components(5, &edges);
        assert_eq!(c, vec![vec![0, 1, 2, 3], vec![4]]);
    }
}
