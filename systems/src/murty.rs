//! Murty's m-best assignments: the m cheapest complete assignments of rows
//! to distinct columns, in non-decreasing cost, by partitioning the
//! solution space around each solution found (Murty 1968) and solving every
//! part with [`assign::solve`]. JPDA uses it to approximate the marginal
//! association probabilities by the m most likely joint events when there
//! are too many to enumerate (Rezatofighi et al. 2015).
//!
//! A part fixes the first k pairs of its parent's solution (every other
//! cell of their rows and columns forbidden) and forbids the (k+1)-th. Only
//! complete assignments (every row assigned, no forbidden cell) count.
//! Ties are broken by the order parts were created, so results are
//! deterministic.

use crate::assign::{self, AssignScratch, FORBIDDEN};

/// A part of the solution space: pairs fixed and cells forbidden, with
/// its best solution (column per row) and that solution's cost.
#[derive(Clone, Debug, Default)]
struct Part {
    cost: f64,
    order: u64,
    fixed: Vec<(usize, usize)>,
    forbidden: Vec<(usize, usize)>,
    solution: Vec<usize>,
}

/// Buffers reused between calls.
#[derive(Clone, Debug, Default)]
pub struct MurtyScratch {
    assign: AssignScratch,
    rows_to_col: Vec<Option<usize>>,
    queue: Vec<Part>,
    reduced: Vec<f64>,
    free_rows: Vec<usize>,
    free_cols: Vec<usize>,
}

/// Best solution of a part, on the matrix reduced to its free rows and
/// columns (fixed pairs removed: a part deep in the search solves a small
/// problem). None when no complete assignment exists.
fn solve_part(
    cost: &[f64],
    rows: usize,
    cols: usize,
    fixed: &[(usize, usize)],
    forbidden: &[(usize, usize)],
    s: &mut MurtyScratch,
) -> Option<(f64, Vec<usize>)> {
    let mut sol = vec![usize::MAX; rows];
    let mut total = 0.0;
    let mut col_used = vec![false; cols];
    for &(r, c) in fixed {
        sol[r] = c;
        col_used[c] = true;
        total += cost[r * cols + c];
    }
    s.free_rows.clear();
    s.free_rows.extend((0..rows).filter(|&r| sol[r] == usize::MAX));
    s.free_cols.clear();
    s.free_cols.extend((0..cols).filter(|&c| !col_used[c]));
    let (nr, nc) = (s.free_rows.len(), s.free_cols.len());
    s.reduced.clear();
    for &r in &s.free_rows {
        for &c in &s.free_cols {
            s.reduced.push(cost[r * cols + c]);
        }
    }
    for &(r, c) in forbidden {
        if let (Some(a), Some(b)) = (s.free_rows.iter().position(|&x| x == r), s.free_cols.iter().position(|&x| x == c))
        {
            s.reduced[a * nc + b] = FORBIDDEN;
        }
    }
    assign::solve(&s.reduced, nr, nc, &mut s.assign, &mut s.rows_to_col);
    for (a, c) in s.rows_to_col.iter().enumerate() {
        let b = (*c)?;
        let x = s.reduced[a * nc + b];
        if x.is_nan() || x >= FORBIDDEN {
            return None;
        }
        total += x;
        sol[s.free_rows[a]] = s.free_cols[b];
    }
    Some((total, sol))
}

/// Writes up to `m` best assignments into `out` as (total cost, column of
/// each row), cheapest first. `cost` is row-major `rows × cols` with
/// `rows ≤ cols`; cells at or above [`FORBIDDEN`] (or not finite) are not
/// allowed. Fewer than `m` come back when fewer complete assignments exist.
pub fn m_best(
    cost: &[f64],
    rows: usize,
    cols: usize,
    m: usize,
    s: &mut MurtyScratch,
    out: &mut Vec<(f64, Vec<usize>)>,
) {
    out.clear();
    s.queue.clear();
    if m == 0 || rows > cols || cost.len() != rows * cols {
        return;
    }
    if rows == 0 {
        out.push((0.0, Vec::new()));
        return;
    }
    let clean: Vec<f64> = cost.iter().map(|&c| if c.is_finite() && c < FORBIDDEN { c } else { FORBIDDEN }).collect();
    let Some((c0, sol0)) = solve_part(&clean, rows, cols, &[], &[], s) else { return };
    let mut order = 0u64;
    s.queue.push(Part { cost: c0, order, solution: sol0, ..Part::default() });
    while out.len() < m {
        // The cheapest pending part (earliest created among equals).
        let Some(best) = (0..s.queue.len()).min_by(|&a, &b| {
            let (qa, qb) = (&s.queue[a], &s.queue[b]);
            qa.cost.total_cmp(&qb.cost).then(qa.order.cmp(&qb.order))
        }) else {
            break;
        };
        let part = s.queue.swap_remove(best);
        out.push((part.cost, part.solution.clone()));
        if out.len() == m {
            break;
        }
        // Partition the rest of this part around its solution: the k-th
        // child fixes the part's first k−1 free pairs and forbids the k-th.
        let mut fixed = part.fixed.clone();
        for r in 0..rows {
            if part.fixed.iter().any(|&(fr, _)| fr == r) {
                continue;
            }
            let pair = (r, part.solution[r]);
            let mut forbidden = part.forbidden.clone();
            forbidden.push(pair);
            if let Some((pc, psol)) = solve_part(&clean, rows, cols, &fixed, &forbidden, s) {
                order += 1;
                s.queue.push(Part { cost: pc, order, fixed: fixed.clone(), forbidden, solution: psol });
            }
            fixed.push(pair);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Every complete assignment's cost, sorted.
    fn brute_force(cost: &[f64], rows: usize, cols: usize) -> Vec<f64> {
        fn rec(r: usize, used: &mut Vec<bool>, acc: f64, cost: &[f64], rows: usize, cols: usize, out: &mut Vec<f64>) {
            if r == rows {
                out.push(acc);
                return;
            }
            for c in 0..cols {
                let x = cost[r * cols + c];
                if !used[c] && x < FORBIDDEN {
                    used[c] = true;
                    rec(r + 1, used, acc + x, cost, rows, cols, out);
                    used[c] = false;
                }
            }
        }
        let mut out = Vec::new();
        rec(0, &mut vec![false; cols], 0.0, cost, rows, cols, &mut out);
        out.sort_by(f64::total_cmp);
        out
    }

    #[test]
    fn equals_brute_force_on_small_random_matrices() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut s = MurtyScratch::default();
        let mut out = Vec::new();
        for trial in 0..300 {
            let rows = rng.random_range(1..=4);
            let cols = rng.random_range(rows..=6);
            let cost: Vec<f64> = (0..rows * cols)
                .map(|_| if rng.random_bool(0.2) { FORBIDDEN } else { rng.random_range(0.0..10.0) })
                .collect();
            let all = brute_force(&cost, rows, cols);
            let m = rng.random_range(1..=40);
            m_best(&cost, rows, cols, m, &mut s, &mut out);
            assert_eq!(out.len(), all.len().min(m), "trial {trial}: count");
            for (k, ((c, sol), want)) in out.iter().zip(&all).enumerate() {
                assert!((c - want).abs() < 1e-9, "trial {trial}, solution {k}: {c} vs {want}");
                let sum: f64 = sol.iter().enumerate().map(|(r, &col)| cost[r * cols + col]).sum();
                assert!((sum - c).abs() < 1e-9, "the cost is the solution's");
                let mut seen = sol.clone();
                seen.sort();
                seen.dedup();
                assert_eq!(seen.len(), rows, "distinct columns");
            }
            for w in out.windows(2) {
                assert!(w[0].0 <= w[1].0 + 1e-12, "non-decreasing");
                assert_ne!(w[0].1, w[1].1, "distinct solutions");
            }
        }
    }

    #[test]
    fn infeasible_and_empty() {
        let mut s = MurtyScratch::default();
        let mut out = Vec::new();
        m_best(&[FORBIDDEN, FORBIDDEN], 1, 2, 5, &mut s, &mut out);
        assert!(out.is_empty());
        m_best(&[], 0, 3, 5, &mut s, &mut out);
        assert_eq!(out, vec![(0.0, vec![])]);
        m_best(&[1.0, f64::NAN], 1, 2, 5, &mut s, &mut out);
        assert_eq!(out, vec![(1.0, vec![0])]);
    }
}
