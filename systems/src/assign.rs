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
}
