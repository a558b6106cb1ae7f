//! Minimum-cost assignment on a rectangular cost matrix (the Hungarian
//! method in its shortest-augmenting-path form, O(n²m)).
//!
//! Written by hand because the tracker, the metrics and Murty's m-best
//! search call it every frame: it works on caller-owned scratch so that the
//! steady state allocates nothing, and it takes `f64` costs (the crates on
//! crates.io either want integer weights or allocate per call).

/// Cost given to forbidden pairs (outside a gate). Large enough to dominate
/// any sum of real costs, small enough to keep the potentials finite.
pub const FORBIDDEN: f64 = 1.0e12;

/// Reusable buffers for [`solve`].
#[derive(Clone, Debug, Default)]
pub struct AssignScratch {
    u: Vec<f64>,
    v: Vec<f64>,
    way: Vec<usize>,
    matched_row: Vec<usize>,
    minv: Vec<f64>,
    used: Vec<bool>,
    transposed: Vec<f64>,
}

/// Solves `min Σ cost[r, c]` over assignments where each row gets at most
/// one column and vice versa, and as many rows (or columns, whichever are
/// fewer) as possible are assigned. `cost` is row-major `rows × cols`.
/// Writes `row_to_col[r] = Some(c)` for assigned rows.
///
/// Non-finite costs are treated as [`FORBIDDEN`]; callers that gate should
/// drop returned pairs whose cost is `FORBIDDEN` or above their gate.
pub fn solve(cost: &[f64], rows: usize, cols: usize, scratch: &mut AssignScratch, row_to_col: &mut Vec<Option<usize>>) {
    debug_assert_eq!(cost.len(), rows * cols);
    row_to_col.clear();
    row_to_col.resize(rows, None);
    if rows == 0 || cols == 0 {
        return;
    }
    if rows <= cols {
        solve_wide(|r, c| cost[r * cols + c], rows, cols, scratch, |r, c| row_to_col[r] = Some(c));
    } else {
        // Solve the transpose so that the row side is the smaller one.
        let mut t = std::mem::take(&mut scratch.transposed);
        t.clear();
        t.resize(rows * cols, 0.0);
        for r in 0..rows {
            for c in 0..cols {
                t[c * rows + r] = cost[r * cols + c];
            }
        }
        solve_wide(|r, c| t[r * rows + c], cols, rows, scratch, |c, r| row_to_col[r] = Some(c));
        scratch.transposed = t;
    }
}

fn sanitize(c: f64) -> f64 {
    if c.is_finite() { c.min(FORBIDDEN) } else { FORBIDDEN }
}

/// e-maxx formulation, 1-based internally; requires n ≤ m.
fn solve_wide(
    cost: impl Fn(usize, usize) -> f64,
    n: usize,
    m: usize,
    s: &mut AssignScratch,
    mut emit: impl FnMut(usize, usize),
) {
    s.u.clear();
    s.u.resize(n + 1, 0.0);
    s.v.clear();
    s.v.resize(m + 1, 0.0);
    s.way.clear();
    s.way.resize(m + 1, 0);
    s.matched_row.clear();
    s.matched_row.resize(m + 1, 0);
    s.minv.resize(m + 1, 0.0);
    s.used.resize(m + 1, false);
    for i in 1..=n {
        s.matched_row[0] = i;
        let mut j0 = 0usize;
        s.minv.iter_mut().for_each(|x| *x = f64::INFINITY);
        s.used.iter_mut().for_each(|x| *x = false);
        loop {
            s.used[j0] = true;
            let i0 = s.matched_row[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0usize;
            for j in 1..=m {
                if !s.used[j] {
                    let cur = sanitize(cost(i0 - 1, j - 1)) - s.u[i0] - s.v[j];
                    if cur < s.minv[j] {
                        s.minv[j] = cur;
                        s.way[j] = j0;
                    }
                    if s.minv[j] < delta {
                        delta = s.minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if s.used[j] {
                    s.u[s.matched_row[j]] += delta;
                    s.v[j] -= delta;
                } else {
                    s.minv[j] -= delta;
                }
            }
            j0 = j1;
            if s.matched_row[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = s.way[j0];
            s.matched_row[j0] = s.matched_row[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    for j in 1..=m {
        if s.matched_row[j] != 0 {
            emit(s.matched_row[j] - 1, j - 1);
        }
    }
}

/// Reusable buffers for [`solve_sparse`].
#[derive(Clone, Debug, Default)]
pub struct SparseScratch {
    parent: Vec<u32>,
    /// (component root, node) for grouping, sorted.
    members: Vec<(u32, u32)>,
    /// Node → index inside its component's sub-matrix.
    local: Vec<u32>,
    sub_rows: Vec<u32>,
    sub_cols: Vec<u32>,
    sub_cost: Vec<f64>,
    sub_assigned: Vec<Option<usize>>,
    edge_order: Vec<u32>,
    assign: AssignScratch,
    /// Rows × columns of the largest dense problem the last call solved.
    largest: (usize, usize),
}

impl SparseScratch {
    /// Rows × columns of the largest dense problem the last
    /// [`solve_sparse`] solved: what its cost grows with.
    pub fn largest_solved(&self) -> (usize, usize) {
        self.largest
    }
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let up = parent[parent[x as usize] as usize];
        parent[x as usize] = up;
        x = up;
    }
    x
}

/// [`solve`] for problems where only `edges` (row, column, cost) can be
/// worth assigning: rows and columns fall into the connected components of
/// the edges, each component is solved on its own dense matrix (its pairs
/// without an edge cost `fill`), and only edges are returned. With
/// `fill = FORBIDDEN` (a gate) this is the dense problem's answer, since no
/// optimal assignment needs a forbidden pair to help another component;
/// with `fill` = the cost of a worthless pair (the IDF1 assignment) it is
/// too. The cost is O(E log E) plus each component's own O(k²l), instead of
/// O(n²m) for all rows and columns: crowds of thousands stay linear-ish as
/// long as each gate holds a few candidates.
pub fn solve_sparse(
    rows: usize,
    cols: usize,
    edges: &[(u32, u32, f64)],
    fill: f64,
    s: &mut SparseScratch,
    row_to_col: &mut Vec<Option<usize>>,
) {
    row_to_col.clear();
    row_to_col.resize(rows, None);
    s.largest = (0, 0);
    if rows == 0 || cols == 0 || edges.is_empty() {
        return;
    }
    let nodes = rows + cols;
    s.parent.clear();
    s.parent.extend(0..nodes as u32);
    for &(r, c, _) in edges {
        let (a, b) = (find(&mut s.parent, r), find(&mut s.parent, rows as u32 + c));
        if a != b {
            // The smaller root wins, so that components do not depend on edge order.
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            s.parent[hi as usize] = lo;
        }
    }
    s.members.clear();
    for node in 0..nodes as u32 {
        let root = find(&mut s.parent, node);
        s.members.push((root, node));
    }
    s.members.sort_unstable();
    s.local.clear();
    s.local.resize(nodes, 0);
    // Edges grouped by component (their row's root), in input order within one.
    s.edge_order.clear();
    s.edge_order.extend(0..edges.len() as u32);
    let parent = &mut s.parent;
    s.edge_order.sort_by_key(|&e| (find(parent, edges[e as usize].0), e));
    let mut e_at = 0;
    let mut k = 0;
    while k < s.members.len() {
        let root = s.members[k].0;
        let mut end = k;
        s.sub_rows.clear();
        s.sub_cols.clear();
        while end < s.members.len() && s.members[end].0 == root {
            let node = s.members[end].1;
            if (node as usize) < rows {
                s.local[node as usize] = s.sub_rows.len() as u32;
                s.sub_rows.push(node);
            } else {
                s.local[node as usize] = s.sub_cols.len() as u32;
                s.sub_cols.push(node - rows as u32);
            }
            end += 1;
        }
        k = end;
        let (nr, nc) = (s.sub_rows.len(), s.sub_cols.len());
        let e_end = e_at
            + s.edge_order[e_at..].iter().take_while(|&&e| find(&mut s.parent, edges[e as usize].0) == root).count();
        if nr == 0 || nc == 0 {
            continue;
        }
        if nr == 1 && nc == 1 {
            // One edge (or parallel ones): the cheapest, if it beats the fill.
            let best = s.edge_order[e_at..e_end].iter().map(|&e| edges[e as usize].2).fold(f64::INFINITY, f64::min);
            if best < fill {
                row_to_col[s.sub_rows[0] as usize] = Some(s.sub_cols[0] as usize);
            }
            e_at = e_end;
            continue;
        }
        if nr * nc > s.largest.0 * s.largest.1 {
            s.largest = (nr, nc);
        }
        s.sub_cost.clear();
        s.sub_cost.resize(nr * nc, fill);
        for &e in &s.edge_order[e_at..e_end] {
            let (r, c, cost) = edges[e as usize];
            let at = s.local[r as usize] as usize * nc + s.local[rows + c as usize] as usize;
            s.sub_cost[at] = s.sub_cost[at].min(cost);
        }
        e_at = e_end;
        solve(&s.sub_cost, nr, nc, &mut s.assign, &mut s.sub_assigned);
        for (lr, lc) in s.sub_assigned.iter().enumerate() {
            if let Some(lc) = *lc
                && s.sub_cost[lr * nc + lc] < fill
            {
                row_to_col[s.sub_rows[lr] as usize] = Some(s.sub_cols[lc] as usize);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn brute(cost: &[f64], rows: usize, cols: usize) -> f64 {
        // Best total over all injective maps of the smaller side.
        fn rec(cost: &[f64], rows: usize, cols: usize, r: usize, used: &mut Vec<bool>) -> f64 {
            if r == rows {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for c in 0..cols {
                if !used[c] {
                    used[c] = true;
                    best = best.min(cost[r * cols + c] + rec(cost, rows, cols, r + 1, used));
                    used[c] = false;
                }
            }
            best
        }
        if rows <= cols {
            rec(cost, rows, cols, 0, &mut vec![false; cols])
        } else {
            let mut t = vec![0.0; rows * cols];
            for r in 0..rows {
                for c in 0..cols {
                    t[c * rows + r] = cost[r * cols + c];
                }
            }
            rec(&t, cols, rows, 0, &mut vec![false; rows])
        }
    }

    #[test]
    fn matches_brute_force_on_random_matrices() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut scratch = AssignScratch::default();
        let mut out = Vec::new();
        for _ in 0..300 {
            let rows = rng.random_range(1..=6);
            let cols = rng.random_range(1..=6);
            let cost: Vec<f64> = (0..rows * cols).map(|_| rng.random_range(0.0..10.0)).collect();
            solve(&cost, rows, cols, &mut scratch, &mut out);
            let total: f64 = out.iter().enumerate().filter_map(|(r, c)| c.map(|c| cost[r * cols + c])).sum();
            let assigned = out.iter().filter(|c| c.is_some()).count();
            assert_eq!(assigned, rows.min(cols));
            let mut seen = vec![false; cols];
            for c in out.iter().flatten() {
                assert!(!seen[*c], "column assigned twice");
                seen[*c] = true;
            }
            assert!((total - brute(&cost, rows, cols)).abs() < 1e-9, "{rows}x{cols}");
        }
    }

    #[test]
    fn forbidden_pairs_are_avoided_when_possible() {
        // Row 0 may only take column 1; row 1 prefers column 1 but can take 0.
        let cost = [FORBIDDEN, 5.0, 1.0, 0.5];
        let mut out = Vec::new();
        solve(&cost, 2, 2, &mut AssignScratch::default(), &mut out);
        assert_eq!(out, vec![Some(1), Some(0)]);
        let nan = [f64::NAN, 1.0];
        solve(&nan, 1, 2, &mut AssignScratch::default(), &mut out);
        assert_eq!(out, vec![Some(1)]);
    }

    #[test]
    fn empty_sides() {
        let mut out = vec![Some(3)];
        solve(&[], 0, 4, &mut AssignScratch::default(), &mut out);
        assert!(out.is_empty());
        solve(&[], 3, 0, &mut AssignScratch::default(), &mut out);
        assert_eq!(out, vec![None, None, None]);
    }

    /// The dense answer restricted to pairs below `fill`.
    fn dense_edges(cost: &[f64], rows: usize, cols: usize, fill: f64) -> Vec<Option<usize>> {
        let mut out = Vec::new();
        solve(cost, rows, cols, &mut AssignScratch::default(), &mut out);
        out.iter().enumerate().map(|(r, c)| c.filter(|&c| cost[r * cols + c] < fill)).collect()
    }

    #[test]
    fn sparse_components_give_the_dense_answer() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut s = SparseScratch::default();
        let mut out = Vec::new();
        for _ in 0..300 {
            let rows = rng.random_range(0..14);
            let cols = rng.random_range(0..14);
            // Points on a 6 m × 3 m patch; pairs within 1 m are edges (a gate).
            // (On a line, sums of distances tie and either answer is optimal.)
            let mut at = |_| glam::DVec2::new(rng.random_range(0.0..6.0), rng.random_range(0.0..3.0));
            let r_at: Vec<glam::DVec2> = (0..rows).map(&mut at).collect();
            let c_at: Vec<glam::DVec2> = (0..cols).map(&mut at).collect();
            let mut cost = vec![FORBIDDEN; rows * cols];
            let mut edges = Vec::new();
            for r in 0..rows {
                for c in 0..cols {
                    let d = r_at[r].distance(c_at[c]);
                    if d <= 1.0 {
                        cost[r * cols + c] = d;
                        edges.push((r as u32, c as u32, d));
                    }
                }
            }
            solve_sparse(rows, cols, &edges, FORBIDDEN, &mut s, &mut out);
            let dense = dense_edges(&cost, rows, cols, FORBIDDEN);
            let total = |a: &[Option<usize>]| -> (usize, f64) {
                let pairs: Vec<f64> = a.iter().enumerate().filter_map(|(r, c)| c.map(|c| cost[r * cols + c])).collect();
                (pairs.len(), pairs.iter().sum())
            };
            assert_eq!(out, dense, "{rows}×{cols}: sparse {:?} dense {:?}", total(&out), total(&dense));
        }
    }

    #[test]
    fn sparse_with_a_worthless_fill_maximises_weight_not_cardinality() {
        // IDF1: o1–h1 together 10 frames, o1–h2 and o2–h1 one frame each.
        // The best is o1–h1 alone (10), not the two weak pairs (2).
        let top = 10.0;
        let edges = [(0, 0, top - 10.0), (0, 1, top - 1.0), (1, 0, top - 1.0)];
        let mut out = Vec::new();
        solve_sparse(2, 2, &edges, top, &mut SparseScratch::default(), &mut out);
        assert_eq!(out, vec![Some(0), None]);
        let dense = [0.0, 9.0, 9.0, 10.0];
        assert_eq!(dense_edges(&dense, 2, 2, top), out);
    }
}
