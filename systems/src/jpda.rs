//! Joint probabilistic data association (BRIEF §6): the marginal
//! probability β_ij that detection j belongs to track i, and β_i0 that
//! track i was not detected, over the joint events "at most one detection
//! per track, each detection one track's or clutter".
//!
//! P(θ) ∝ ∏_{(i,j)∈θ} P_D·L_ij/λ_c · ∏_{i missed} (1 − P_D·P_G). Tracks
//! that share no gated detection are independent, so the tracks are split
//! into clusters first; in each, Murty's m-best assignments on the
//! T × (M + T) cost matrix (c_ij = −ln(P_D·L_ij/λ_c), one "missed" column
//! per track with −ln(1 − P_D·P_G)) give the m most likely events. When a
//! cluster has fewer than m events, that is every event and β is exact.

use crate::assign::FORBIDDEN;
use crate::murty::{MurtyScratch, m_best};

/// JPDA's detection probability, clutter density, gate and the size of its joint-event enumeration.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JpdaParams {
    /// P_D: probability that a track's object is detected in a frame.
    pub p_detect: f64,
    /// λ_c: clutter (false detection) density, per m².
    pub clutter_density: f64,
    /// Mahalanobis² gate γ (9.21: P_G = 0.99 for 2 degrees of freedom).
    pub gate_chi2: f64,
    /// m of Murty's m-best events per cluster.
    pub m_best: usize,
    /// Clusters with at most this many joint events are enumerated (exact
    /// marginals, cheaper than Murty there); larger ones use the m best.
    pub exact_events: usize,
    /// Most assignment work (cells visited by the Hungarian solves, about
    /// m · rows³ · (rows + columns) for a cluster) of one frame's m-best
    /// searches. A cluster that would exceed what is left uses fewer events,
    /// down to the single best assignment (nearest neighbour), and is
    /// counted in [`JpdaScratch::degraded_clusters`]: the particle tracker's
    /// cost per frame stays bounded however crowded the gates get.
    pub max_frame_work: f64,
}

impl Default for JpdaParams {
    fn default() -> Self {
        Self {
            p_detect: 0.9,
            clutter_density: 0.05,
            gate_chi2: 9.21,
            m_best: 50,
            exact_events: 1000,
            max_frame_work: 2e8,
        }
    }
}

impl JpdaParams {
    /// P_G of the gate for a 2D Gaussian: 1 − e^(−γ/2).
    pub fn gate_probability(&self) -> f64 {
        1.0 - (-self.gate_chi2 / 2.0).exp()
    }
}

/// Buffers reused between frames.
#[derive(Clone, Debug, Default)]
pub struct JpdaScratch {
    murty: MurtyScratch,
    parent: Vec<usize>,
    /// (cluster root, node), sorted.
    members: Vec<(usize, usize)>,
    rows: Vec<usize>,
    cols: Vec<usize>,
    cost: Vec<f64>,
    /// Murty's events (large clusters).
    events: Vec<(f64, Vec<usize>)>,
    /// Enumerated events (small clusters), flat: costs, and `rows` columns per event.
    event_cost: Vec<f64>,
    event_cols: Vec<usize>,
    sol: Vec<usize>,
    used: Vec<bool>,
    /// Clusters so far that used fewer than `m_best` events for the frame's
    /// work budget (`JpdaParams::max_frame_work`).
    pub degraded_clusters: u64,
}

fn find(p: &mut [usize], mut i: usize) -> usize {
    while p[i] != i {
        p[i] = p[p[i]];
        i = p[i];
    }
    i
}

/// Computes β for `t` tracks and `m` detections. `lik[i*m + j]` is L_ij, the
/// likelihood of detection j under track i, or `None`-like (≤ 0 or not
/// finite) outside the gate. Writes `beta[i*(m+1)]` = β_i0 and
/// `beta[i*(m+1) + 1 + j]` = β_ij; each track's row sums to 1.
pub fn marginals(lik: &[f64], t: usize, m: usize, params: &JpdaParams, s: &mut JpdaScratch, beta: &mut Vec<f64>) {
    beta.clear();
    beta.resize(t * (m + 1), 0.0);
    let gated = |i: usize, j: usize| {
        let l = lik[i * m + j];
        l.is_finite() && l > 0.0
    };
    // Clusters: tracks joined through shared gated detections (nodes 0..t
    // are tracks, t..t+m detections).
    s.parent.clear();
    s.parent.extend(0..t + m);
    for i in 0..t {
        for j in 0..m {
            if gated(i, j) {
                let (a, b) = (find(&mut s.parent, i), find(&mut s.parent, t + j));
                if a != b {
                    s.parent[a.max(b)] = a.min(b);
                }
            }
        }
    }
    let pd = params.p_detect.clamp(1e-9, 1.0 - 1e-9);
    let miss_cost = -(1.0 - pd * params.gate_probability()).max(1e-300).ln();
    let lambda = params.clutter_density.max(1e-300);
    let mut work_left = params.max_frame_work;
    // Nodes grouped by cluster root (sorted once, not a scan of every node
    // per cluster); a cluster's root is its smallest node, a track.
    s.members.clear();
    for node in 0..t + m {
        let root = find(&mut s.parent, node);
        s.members.push((root, node));
    }
    s.members.sort_unstable();
    let mut at = 0;
    while at < s.members.len() {
        let root = s.members[at].0;
        let end = at + s.members[at..].iter().take_while(|(r, _)| *r == root).count();
        s.rows.clear();
        s.cols.clear();
        for &(_, node) in &s.members[at..end] {
            if node < t { s.rows.push(node) } else { s.cols.push(node - t) }
        }
        at = end;
        if root >= t {
            continue; // detections no track gates
        }
        let (nr, nc) = (s.rows.len(), s.cols.len());
        let width = nc + nr;
        s.cost.clear();
        s.cost.resize(nr * width, FORBIDDEN);
        for (a, &i) in s.rows.iter().enumerate() {
            for (b, &j) in s.cols.iter().enumerate() {
                if gated(i, j) {
                    s.cost[a * width + b] = -(pd * lik[i * m + j] / lambda).ln();
                }
            }
            s.cost[a * width + nc + a] = miss_cost;
        }
        // At most ∏(gated detections + 1) events: enumerate when that is small.
        let bound = (0..nr).try_fold(1usize, |acc, a| {
            let deg = (0..nc).filter(|&b| s.cost[a * width + b] < FORBIDDEN).count();
            acc.checked_mul(deg + 1).filter(|&n| n <= params.exact_events)
        });
        let cost = std::mem::take(&mut s.cost);
        let exact = bound.is_some() && enumerate(&cost, nr, width, params.exact_events, s);
        s.cost = cost;
        if !exact {
            // Each event found costs up to `nr` Hungarian solves of nr² · width.
            let per_event = (nr as f64).powi(3) * width as f64;
            let affordable = (work_left / per_event).floor().max(1.0);
            let m = (params.m_best.max(1) as f64).min(affordable) as usize;
            if m < params.m_best.max(1) {
                s.degraded_clusters += 1;
            }
            work_left -= m as f64 * per_event;
            m_best(&s.cost, nr, width, m, &mut s.murty, &mut s.events);
            s.event_cost.clear();
            s.event_cols.clear();
            for (c, sol) in &s.events {
                s.event_cost.push(*c);
                s.event_cols.extend_from_slice(sol);
            }
        }
        let Some(c0) = s.event_cost.iter().copied().min_by(f64::total_cmp) else { continue };
        let total: f64 = s.event_cost.iter().map(|c| (c0 - c).exp()).sum();
        for (e, c) in s.event_cost.iter().enumerate() {
            let w = (c0 - c).exp() / total;
            for (a, &col) in s.event_cols[e * nr..(e + 1) * nr].iter().enumerate() {
                let i = s.rows[a];
                let k = if col < nc { 1 + s.cols[col] } else { 0 };
                beta[i * (m + 1) + k] += w;
            }
        }
    }
}

/// Every joint event of a cluster (depth-first over its rows) into the
/// scratch's flat event lists, if there are at most `cap`; false (lists
/// unspecified) when there are more. Allocation-free once the lists have grown.
fn enumerate(cost: &[f64], rows: usize, cols: usize, cap: usize, s: &mut JpdaScratch) -> bool {
    struct Ctx<'a> {
        cost: &'a [f64],
        rows: usize,
        cols: usize,
        cap: usize,
    }
    fn rec(r: usize, acc: f64, ctx: &Ctx, s: &mut JpdaScratch) -> bool {
        if r == ctx.rows {
            if s.event_cost.len() == ctx.cap {
                return false;
            }
            s.event_cost.push(acc);
            s.event_cols.extend_from_slice(&s.sol);
            return true;
        }
        for c in 0..ctx.cols {
            let x = ctx.cost[r * ctx.cols + c];
            if s.used[c] || x >= FORBIDDEN {
                continue;
            }
            s.used[c] = true;
            s.sol.push(c);
            let ok = rec(r + 1, acc + x, ctx, s);
            s.sol.pop();
            s.used[c] = false;
            if !ok {
                return false;
            }
        }
        true
    }
    s.event_cost.clear();
    s.event_cols.clear();
    if cap == 0 {
        return false;
    }
    s.sol.clear();
    s.used.clear();
    s.used.resize(cols, false);
    rec(0, 0.0, &Ctx { cost, rows, cols, cap }, s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn one_track_one_detection_is_analytic() {
        let p = JpdaParams::default();
        let l = 0.8;
        let mut beta = Vec::new();
        marginals(&[l], 1, 1, &p, &mut JpdaScratch::default(), &mut beta);
        let a = p.p_detect * l / p.clutter_density;
        let b = 1.0 - p.p_detect * p.gate_probability();
        assert!((beta[1] - a / (a + b)).abs() < 1e-12);
        assert!((beta[0] - b / (a + b)).abs() < 1e-12);
    }

    /// Every joint event enumerated, for the exact marginals.
    fn brute_force(lik: &[f64], t: usize, m: usize, p: &JpdaParams) -> Vec<f64> {
        let miss = 1.0 - p.p_detect * p.gate_probability();
        let mut beta = vec![0.0; t * (m + 1)];
        let mut total = 0.0;
        let mut choice = vec![0usize; t]; // 0 = missed, 1 + j = detection j
        loop {
            let mut used = vec![false; m];
            let mut w = 1.0;
            for (i, &c) in choice.iter().enumerate() {
                if c == 0 {
                    w *= miss;
                } else if used[c - 1] || lik[i * m + c - 1] <= 0.0 {
                    w = 0.0;
                } else {
                    used[c - 1] = true;
                    w *= p.p_detect * lik[i * m + c - 1] / p.clutter_density;
                }
            }
            total += w;
            for (i, &c) in choice.iter().enumerate() {
                beta[i * (m + 1) + c] += w;
            }
            // Next event.
            let mut k = 0;
            while k < t {
                choice[k] += 1;
                if choice[k] <= m {
                    break;
                }
                choice[k] = 0;
                k += 1;
            }
            if k == t {
                break;
            }
        }
        beta.iter().map(|b| b / total).collect()
    }

    #[test]
    fn marginals_sum_to_one_and_match_enumeration() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let p = JpdaParams { m_best: 10_000, ..JpdaParams::default() };
        // The same through Murty's m-best (no enumeration).
        let murty = JpdaParams { exact_events: 0, ..p };
        let mut s = JpdaScratch::default();
        let mut beta = Vec::new();
        for trial in 0..200 {
            let t = rng.random_range(1..=4);
            let m = rng.random_range(0..=4);
            let lik: Vec<f64> =
                (0..t * m).map(|_| if rng.random_bool(0.3) { 0.0 } else { rng.random_range(0.01..3.0) }).collect();
            let exact = brute_force(&lik, t, m, &p);
            for params in [p, murty] {
                marginals(&lik, t, m, &params, &mut s, &mut beta);
                for i in 0..t {
                    let row = &beta[i * (m + 1)..(i + 1) * (m + 1)];
                    assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-9, "trial {trial}: track {i} sums to 1");
                    for (k, (a, b)) in row.iter().zip(&exact[i * (m + 1)..(i + 1) * (m + 1)]).enumerate() {
                        assert!((a - b).abs() < 1e-9, "trial {trial}: β[{i}][{k}] {a} vs exact {b}");
                    }
                }
            }
            // With few events kept, rows still sum to 1.
            let few = JpdaParams { m_best: 2, exact_events: 0, ..p };
            marginals(&lik, t, m, &few, &mut s, &mut beta);
            for i in 0..t {
                let sum: f64 = beta[i * (m + 1)..(i + 1) * (m + 1)].iter().sum();
                assert!((sum - 1.0).abs() < 1e-9);
            }
        }
    }
}
