//! Minimum s–t cut of a sparse graph by the Boykov–Kolmogorov algorithm (two search trees grown
//! from the terminals, augmenting paths found where they meet, orphans re-adopted; Boykov &
//! Kolmogorov, *An Experimental Comparison of Min-Cut/Max-Flow Algorithms for Energy Minimization
//! in Vision*, PAMI 2004). Made for the seam finder's grid graphs, where it is much faster than
//! the general-purpose algorithms (figures in `docs/output.md`).
//!
//! Capacities are integers (the seam costs are quantised), so the result does not depend on
//! floating-point rounding and is the same natively and in wasm. A node on the source side of the
//! cut is one the source still reaches in the residual graph; every other node is on the sink side.

use std::collections::VecDeque;

const NONE: u32 = u32::MAX;
const TERMINAL: u32 = u32::MAX - 1;
const ORPHAN: u32 = u32::MAX - 2;

/// A graph being built: `n` nodes, terminal links and undirected pairs of arcs.
pub(crate) struct Graph {
    tr: Vec<i64>,
    edges: Vec<(u32, u32, i32, i32)>,
    flow: i64,
}

impl Graph {
    pub(crate) fn new(n: usize) -> Self {
        Self {
            tr: vec![0; n],
            edges: Vec::new(),
            flow: 0,
        }
    }

    /// Cost `to_sink` if node `i` ends on the source side, `to_source` if on the sink side.
    pub(crate) fn add_terminal(&mut self, i: usize, to_source: i64, to_sink: i64) {
        self.tr[i] += to_source - to_sink;
        self.flow += to_source.min(to_sink);
    }

    /// Arcs `i → j` (cut when `i` is on the source side and `j` on the sink side) and `j → i`.
    pub(crate) fn add_edge(&mut self, i: usize, j: usize, cap_ij: i32, cap_ji: i32) {
        debug_assert!(i != j && cap_ij >= 0 && cap_ji >= 0);
        self.edges.push((i as u32, j as u32, cap_ij, cap_ji));
    }

    /// Solves; returns the cut's cost and, per node, whether it is on the source side.
    pub(crate) fn solve(self) -> (i64, Vec<bool>) {
        let mut s = Solver::new(self);
        s.run();
        let side = (0..s.parent.len())
            .map(|i| s.parent[i] != NONE && !s.is_sink[i])
            .collect();
        (s.flow, side)
    }
}

/// The search state (compressed-row arcs; an arc's sister is its reverse).
struct Solver {
    first: Vec<u32>,
    head: Vec<u32>,
    rcap: Vec<i32>,
    sister: Vec<u32>,
    tr: Vec<i64>,
    parent: Vec<u32>,
    is_sink: Vec<bool>,
    active: Vec<bool>,
    ts: Vec<u32>,
    dist: Vec<u32>,
    queue: VecDeque<u32>,
    orphans: VecDeque<u32>,
    time: u32,
    flow: i64,
}

impl Solver {
    fn new(g: Graph) -> Self {
        let n = g.tr.len();
        let mut deg = vec![0u32; n + 1];
        for &(i, j, _, _) in &g.edges {
            deg[i as usize] += 1;
            deg[j as usize] += 1;
        }
        let mut first = vec![0u32; n + 1];
        for i in 0..n {
            first[i + 1] = first[i] + deg[i];
        }
        let m = first[n] as usize;
        let (mut head, mut rcap, mut sister) = (vec![0u32; m], vec![0i32; m], vec![0u32; m]);
        let mut fill = first.clone();
        for &(i, j, cij, cji) in &g.edges {
            let a = fill[i as usize] as usize;
            fill[i as usize] += 1;
            let b = fill[j as usize] as usize;
            fill[j as usize] += 1;
            (head[a], rcap[a], sister[a]) = (j, cij, b as u32);
            (head[b], rcap[b], sister[b]) = (i, cji, a as u32);
        }
        Self {
            first,
            head,
            rcap,
            sister,
            tr: g.tr,
            parent: vec![NONE; n],
            is_sink: vec![false; n],
            active: vec![false; n],
            ts: vec![0; n],
            dist: vec![0; n],
            queue: VecDeque::new(),
            orphans: VecDeque::new(),
            time: 0,
            flow: g.flow,
        }
    }

    fn arcs(&self, i: usize) -> std::ops::Range<usize> {
        self.first[i] as usize..self.first[i + 1] as usize
    }

    fn set_active(&mut self, i: usize) {
        if !self.active[i] {
            self.active[i] = true;
            self.queue.push_back(i as u32);
        }
    }

    fn next_active(&mut self) -> Option<usize> {
        while let Some(i) = self.queue.pop_front() {
            let i = i as usize;
            self.active[i] = false;
            if self.parent[i] != NONE {
                return Some(i);
            }
        }
        None
    }

    fn run(&mut self) {
        for i in 0..self.tr.len() {
            if self.tr[i] != 0 {
                self.is_sink[i] = self.tr[i] < 0;
                self.parent[i] = TERMINAL;
                self.dist[i] = 1;
                self.set_active(i);
            }
        }
        let mut current: Option<usize> = None;
        loop {
            let i = match current.take() {
                Some(i) => {
                    self.active[i] = false;
                    (self.parent[i] != NONE).then_some(i)
                }
                None => None,
            };
            let Some(i) = i.or_else(|| self.next_active()) else {
                break;
            };
            if let Some(a) = self.grow(i) {
                // Keep growing from `i` next: mark it active so adoption does not queue it.
                self.active[i] = true;
                current = Some(i);
                self.time += 1;
                self.augment(a);
                while let Some(o) = self.orphans.pop_front() {
                    self.adopt(o as usize);
                }
            }
        }
    }

    /// Grows the tree of `i` by its free neighbours; returns an arc from the source tree to the
    /// sink tree when the trees meet.
    fn grow(&mut self, i: usize) -> Option<usize> {
        let sink = self.is_sink[i];
        for a in self.arcs(i) {
            let open = if sink {
                self.rcap[self.sister[a] as usize] > 0
            } else {
                self.rcap[a] > 0
            };
            if !open {
                continue;
            }
            let j = self.head[a] as usize;
            if self.parent[j] == NONE {
                self.is_sink[j] = sink;
                self.parent[j] = self.sister[a];
                self.ts[j] = self.ts[i];
                self.dist[j] = self.dist[i] + 1;
                self.set_active(j);
            } else if self.is_sink[j] != sink {
                return Some(if sink { self.sister[a] as usize } else { a });
            } else if self.ts[j] <= self.ts[i] && self.dist[j] > self.dist[i] {
                // A shorter path to the terminal through `i`.
                self.parent[j] = self.sister[a];
                self.ts[j] = self.ts[i];
                self.dist[j] = self.dist[i] + 1;
            }
        }
        None
    }

    fn orphan(&mut self, i: usize) {
        self.parent[i] = ORPHAN;
        self.orphans.push_front(i as u32);
    }

    /// Pushes the bottleneck along source → `a` → sink; saturated tree arcs make orphans.
    fn augment(&mut self, a: usize) {
        let mut b = self.rcap[a] as i64;
        let mut i = self.head[self.sister[a] as usize] as usize;
        while self.parent[i] != TERMINAL {
            let p = self.parent[i] as usize;
            b = b.min(self.rcap[self.sister[p] as usize] as i64);
            i = self.head[p] as usize;
        }
        b = b.min(self.tr[i]);
        let mut i = self.head[a] as usize;
        while self.parent[i] != TERMINAL {
            let p = self.parent[i] as usize;
            b = b.min(self.rcap[p] as i64);
            i = self.head[p] as usize;
        }
        b = b.min(-self.tr[i]);
        let b32 = b as i32;
        let sa = self.sister[a] as usize;
        self.rcap[sa] += b32;
        self.rcap[a] -= b32;
        let mut i = self.head[sa] as usize;
        while self.parent[i] != TERMINAL {
            let p = self.parent[i] as usize;
            let sp = self.sister[p] as usize;
            self.rcap[p] += b32;
            self.rcap[sp] -= b32;
            if self.rcap[sp] == 0 {
                self.orphan(i);
            }
            i = self.head[p] as usize;
        }
        self.tr[i] -= b;
        if self.tr[i] == 0 {
            self.orphan(i);
        }
        let mut i = self.head[a] as usize;
        while self.parent[i] != TERMINAL {
            let p = self.parent[i] as usize;
            let sp = self.sister[p] as usize;
            self.rcap[sp] += b32;
            self.rcap[p] -= b32;
            if self.rcap[p] == 0 {
                self.orphan(i);
            }
            i = self.head[p] as usize;
        }
        self.tr[i] += b;
        if self.tr[i] == 0 {
            self.orphan(i);
        }
        self.flow += b;
    }

    /// Distance from `j` to its tree's terminal through valid parents, `None` when the chain
    /// ends at an orphan; marks the chain with the current time.
    fn origin(&mut self, j0: usize) -> Option<u32> {
        let mut d = 0u32;
        let mut j = j0;
        loop {
            if self.ts[j] == self.time {
                d += self.dist[j];
                break;
            }
            let p = self.parent[j];
            d += 1;
            if p == TERMINAL {
                self.ts[j] = self.time;
                self.dist[j] = 1;
                break;
            }
            if p == ORPHAN {
                return None;
            }
            j = self.head[p as usize] as usize;
        }
        let (mut j, mut dd) = (j0, d);
        while self.ts[j] != self.time {
            self.ts[j] = self.time;
            self.dist[j] = dd;
            dd -= 1;
            j = self.head[self.parent[j] as usize] as usize;
        }
        Some(d)
    }

    /// Finds orphan `i` a new parent in its tree, or frees it (its children become orphans).
    fn adopt(&mut self, i: usize) {
        let sink = self.is_sink[i];
        let (mut best, mut d_min) = (NONE, u32::MAX);
        for a in self.arcs(i) {
            let open = if sink {
                self.rcap[a] > 0
            } else {
                self.rcap[self.sister[a] as usize] > 0
            };
            let j = self.head[a] as usize;
            if !open || self.is_sink[j] != sink || self.parent[j] == NONE {
                continue;
            }
            if let Some(d) = self.origin(j) {
                if d < d_min {
                    best = a as u32;
                    d_min = d;
                }
            }
        }
        if best != NONE {
            self.parent[i] = best;
            self.ts[i] = self.time;
            self.dist[i] = d_min + 1;
            return;
        }
        self.parent[i] = NONE;
        self.ts[i] = 0;
        for a in self.arcs(i) {
            let j = self.head[a] as usize;
            let p = self.parent[j];
            if self.is_sink[j] != sink || p == NONE {
                continue;
            }
            let open = if sink {
                self.rcap[a] > 0
            } else {
                self.rcap[self.sister[a] as usize] > 0
            };
            if open {
                self.set_active(j);
            }
            if p != TERMINAL && p != ORPHAN && self.head[p as usize] as usize == i {
                self.parent[j] = ORPHAN;
                self.orphans.push_back(j as u32);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (the tests need no crate for it).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self, n: u64) -> u64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 33) % n
        }
    }

    #[test]
    fn the_cut_is_the_minimum_over_every_labelling() {
        let mut rng = Lcg(7);
        for case in 0..300 {
            let n = 1 + rng.next(11) as usize;
            let mut terms = Vec::new();
            let mut edges = Vec::new();
            let mut g = Graph::new(n);
            for i in 0..n {
                let (s, t) = (rng.next(20) as i64, rng.next(20) as i64);
                terms.push((s, t));
                g.add_terminal(i, s, t);
            }
            for _ in 0..rng.next(3 * n as u64 + 1) {
                let (i, j) = (rng.next(n as u64) as usize, rng.next(n as u64) as usize);
                if i != j {
                    let (a, b) = (rng.next(15) as i32, rng.next(15) as i32);
                    edges.push((i, j, a, b));
                    g.add_edge(i, j, a, b);
                }
            }
            // Energy of a labelling (true = source side).
            let energy = |src: &dyn Fn(usize) -> bool| {
                let mut e = 0i64;
                for (i, &(s, t)) in terms.iter().enumerate() {
                    e += if src(i) { t } else { s };
                }
                for &(i, j, a, b) in &edges {
                    if src(i) && !src(j) {
                        e += a as i64;
                    }
                    if src(j) && !src(i) {
                        e += b as i64;
                    }
                }
                e
            };
            let best = (0..1u32 << n)
                .map(|m| energy(&|i| m >> i & 1 == 1))
                .min()
                .unwrap();
            let (flow, side) = g.solve();
            assert_eq!(flow, best, "case {case}: flow vs brute force");
            assert_eq!(energy(&|i| side[i]), best, "case {case}: the cut's energy");
        }
    }

    #[test]
    fn a_grid_cut_follows_the_cheap_column() {
        // 12×8 grid, source on the left column, sink on the right; vertical-cut edges are cheap
        // only between columns 6 and 7.
        let (w, h) = (12, 8);
        let mut g = Graph::new(w * h);
        for y in 0..h {
            g.add_terminal(y * w, 1000, 0);
            g.add_terminal(y * w + w - 1, 0, 1000);
            for x in 0..w {
                if x + 1 < w {
                    let c = if x == 6 { 1 } else { 50 };
                    g.add_edge(y * w + x, y * w + x + 1, c, c);
                }
                if y + 1 < h {
                    g.add_edge(y * w + x, (y + 1) * w + x, 3, 3);
                }
            }
        }
        let (flow, side) = g.solve();
        assert_eq!(flow, h as i64);
        for y in 0..h {
            for x in 0..w {
                assert_eq!(side[y * w + x], x <= 6, "({x}, {y})");
            }
        }
    }

    /// A graph's edges `(from, to, capacity)` and terminal links `(node, source, sink)`.
    type SeamGraph = (Vec<(usize, usize, i32)>, Vec<(usize, i64, i64)>);

    /// A seam-like graph: a `w × h` grid whose left column is tied to the source and right column
    /// to the sink, with smooth random costs and a cheap winding valley (as a seam's).
    fn seam_graph(w: usize, h: usize, seed: u64) -> SeamGraph {
        let mut rng = Lcg(seed);
        let valley = |y: usize| (w / 2) as f64 + (w / 4) as f64 * (y as f64 / 17.0).sin();
        let mut edges = Vec::new();
        let mut terms = Vec::new();
        for y in 0..h {
            terms.push((y * w, 1 << 20, 0));
            terms.push((y * w + w - 1, 0, 1 << 20));
            for x in 0..w {
                let mut c =
                    |xx: f64| 2 + ((xx - valley(y)).abs() * 3.0) as i32 + rng.next(5) as i32;
                if x + 1 < w {
                    edges.push((y * w + x, y * w + x + 1, c(x as f64 + 0.5)));
                }
                if y + 1 < h {
                    edges.push((y * w + x, (y + 1) * w + x, c(x as f64)));
                }
            }
        }
        (edges, terms)
    }

    /// Boykov–Kolmogorov against petgraph's Dinic on seam-sized graphs: the same cut value, and the
    /// times (`cargo test --release --lib maxflow -- --ignored --nocapture`; docs/output.md).
    #[test]
    #[ignore]
    fn bk_against_petgraph_dinics() {
        use petgraph::graph::{DiGraph, NodeIndex};
        for (w, h) in [(85, 130), (170, 260)] {
            let (edges, terms) = seam_graph(w, h, 3);
            let t = std::time::Instant::now();
            let mut g = Graph::new(w * h);
            for &(i, s, k) in &terms {
                g.add_terminal(i, s, k);
            }
            for &(i, j, c) in &edges {
                g.add_edge(i, j, c, c);
            }
            let (bk, _) = g.solve();
            let t_bk = t.elapsed().as_secs_f64();
            let t = std::time::Instant::now();
            let mut pg = DiGraph::<(), u64>::new();
            let nodes: Vec<NodeIndex> = (0..w * h + 2).map(|_| pg.add_node(())).collect();
            let (src, snk) = (nodes[w * h], nodes[w * h + 1]);
            for &(i, s, k) in &terms {
                if s > 0 {
                    pg.add_edge(src, nodes[i], s as u64);
                }
                if k > 0 {
                    pg.add_edge(nodes[i], snk, k as u64);
                }
            }
            for &(i, j, c) in &edges {
                pg.add_edge(nodes[i], nodes[j], c as u64);
                pg.add_edge(nodes[j], nodes[i], c as u64);
            }
            let (dinic, _) = petgraph::algo::dinics(&pg, src, snk);
            let t_pg = t.elapsed().as_secs_f64();
            eprintln!(
                "{w}×{h} grid: cut {bk}; Boykov–Kolmogorov {:.2} ms, petgraph dinics {:.2} ms (×{:.1})",
                t_bk * 1e3,
                t_pg * 1e3,
                t_pg / t_bk
            );
            assert_eq!(bk as u64, dinic);
        }
    }
}
