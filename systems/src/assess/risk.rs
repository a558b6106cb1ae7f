//! The survival-analysis risk model (Eggert 2014, Puphal 2019; BRIEF §4.3)
//! in its full 2D form.
//!
//! Each object i is predicted linearly, μ_i(s) = p_i + v_i·s, with a
//! covariance that grows along and across its motion; the wearer sits at the
//! origin with an isotropic covariance. The collision term is the closed-form
//! overlap of the two Gaussians, P_i(s) = N(μ_i − μ_u; 0, Σ_u + Σ_i). All
//! objects compete through one survival function,
//! S(s) = exp(−∫ τ0⁻¹ + Σ_j P_j/Δt), and the risk of object i is
//! R_i = ∫ S(s)·P_i(s)/Δt ds over [0, s_max).
//!
//! Discretisation: P is sampled at the left end of each interval
//! [kΔs, (k+1)Δs) and the hazard is held constant over it, which integrates
//! exactly to R_i = Σ_k S_k·(1 − e^{−λ_kΔs})·(P_ik/Δt)/λ_k and keeps
//! Σ_i R_i ≤ 1.

use std::f64::consts::TAU;

use bevy_ecs::resource::Resource;
use glam::DVec2;
use pedrisk_components::{ObjectState, RiskParams};

/// Below this exponent (−½ dᵀΣ⁻¹d) the overlap is taken as zero: e^{−60}
/// is 9e−27 of the peak, far below any threshold, and skipping the `exp`
/// keeps the per-frame cost down when most objects are far away.
const NEGLIGIBLE_EXPONENT: f64 = -60.0;

/// Per-frame buffers of the risk model, reused between frames so that the
/// steady state does not allocate.
#[derive(Resource, Clone, Debug, Default)]
pub struct RiskScratch {
    /// P_{i,k}/Δt, row-major objects × steps.
    rate: Vec<f64>,
    /// Σ_i P_{i,k}/Δt per step.
    total_rate: Vec<f64>,
    /// s_k, the speed-free part of σ, and the wearer's σ², per step.
    step_s: Vec<f64>,
    step_base: Vec<f64>,
    step_user2: Vec<f64>,
    /// Gathered object states (the ECS system fills it).
    pub states: Vec<ObjectState>,
    /// Risks written by [`assess_all`], one per state.
    pub risks: Vec<f64>,
}

/// σ_lon, σ_lat of an object at prediction time s, and σ of the wearer.
#[inline]
pub fn sigmas(params: &RiskParams, speed: f64, s: f64) -> (f64, f64, f64) {
    let base = params.sigma0_m + params.growth_base_mps * s;
    let lon = (base + params.growth_lon * speed * s).min(params.sigma_max_m);
    let lat = (base + params.growth_lat * speed * s).min(params.sigma_max_m);
    let user = (params.user_sigma0_m + params.user_growth_mps * s).min(params.sigma_max_m);
    (lon, lat, user)
}

/// Σ_i(s) = R(θ)·diag(σ_lon², σ_lat²)·R(θ)ᵀ as [[a, b], [b, c]].
pub fn object_covariance(params: &RiskParams, v: DVec2, s: f64) -> [[f64; 2]; 2] {
    let speed = v.length();
    let (lon, lat, _) = sigmas(params, speed, s);
    let e = if speed > 0.0 { v / speed } else { DVec2::X };
    let (l2, t2) = (lon * lon, lat * lat);
    let a = l2 * e.x * e.x + t2 * e.y * e.y;
    let c = l2 * e.y * e.y + t2 * e.x * e.x;
    let b = (l2 - t2) * e.x * e.y;
    [[a, b], [b, c]]
}

/// N(d; 0, Σ) for a general 2×2 covariance: the overlap integral
/// ∫ N(x; μ_u, Σ_u)·N(x; μ_i, Σ_i) dx with d = μ_i − μ_u and Σ = Σ_u + Σ_i.
pub fn gaussian_overlap(d: DVec2, sigma: [[f64; 2]; 2]) -> f64 {
    let [[a, b], [_, c]] = sigma;
    let det = a * c - b * b;
    if det <= 0.0 || !det.is_finite() {
        return 0.0;
    }
    let q = (c * d.x * d.x - 2.0 * b * d.x * d.y + a * d.y * d.y) / det;
    (-0.5 * q).exp() / (TAU * det.sqrt())
}

/// Computes R_i for every state into `scratch.risks`, using
/// `scratch.states` as input. The wearer's covariance is isotropic, so
/// Σ = Σ_u + Σ_i is diagonal in the object's motion frame and no matrix is
/// inverted.
pub fn assess_all(params: &RiskParams, scratch: &mut RiskScratch) {
    let n = scratch.states.len();
    let k_steps = params.steps();
    let ds = params.interval_s;
    let inv_dt = 1.0 / params.event_duration_s;
    scratch.rate.clear();
    scratch.rate.resize(n * k_steps, 0.0);
    scratch.total_rate.clear();
    scratch.total_rate.resize(k_steps, 0.0);
    scratch.risks.clear();
    scratch.risks.resize(n, 0.0);
    // What does not depend on the object: s_k, the speed-free part of the
    // object's σ, and the wearer's σ².
    scratch.step_s.clear();
    scratch.step_base.clear();
    scratch.step_user2.clear();
    for k in 0..k_steps {
        let s = k as f64 * ds;
        let (_, _, user) = sigmas(params, 0.0, s);
        scratch.step_s.push(s);
        scratch.step_base.push(params.sigma0_m + params.growth_base_mps * s);
        scratch.step_user2.push(user * user);
    }
    let cap = params.sigma_max_m;
    let norm = inv_dt / TAU;

    for (i, st) in scratch.states.iter().enumerate() {
        let speed = st.v.length();
        let e_lon = if speed > 0.0 { st.v / speed } else { DVec2::X };
        // In the object's motion frame the offset across the motion is
        // constant and the one along it grows linearly: d(s) = p + v·s.
        let p_lon = st.p.dot(e_lon);
        let p_lat = st.p.dot(e_lon.perp());
        let (g_lon, g_lat) = (params.growth_lon * speed, params.growth_lat * speed);
        let row = &mut scratch.rate[i * k_steps..(i + 1) * k_steps];
        let steps = scratch.step_s.iter().zip(&scratch.step_base).zip(&scratch.step_user2);
        for (out, ((&s, &base), &u2)) in row.iter_mut().zip(steps) {
            let lon = (base + g_lon * s).min(cap);
            let lat = (base + g_lat * s).min(cap);
            let a = lon * lon + u2;
            let b = lat * lat + u2;
            let dl = p_lon + speed * s;
            let inv_ab = 1.0 / (a * b);
            let exponent = -0.5 * (dl * dl * b + p_lat * p_lat * a) * inv_ab;
            // Far objects are most of a busy frame: skipping their `exp` is
            // worth more than a branch-free loop (measured: 17.5 µs against
            // 20.9 µs for 50 × 30, and 29 µs with a polynomial exp).
            *out = if exponent > NEGLIGIBLE_EXPONENT { exponent.exp() * inv_ab.sqrt() * norm } else { 0.0 };
        }
        for (tot, r) in scratch.total_rate.iter_mut().zip(row.iter()) {
            *tot += r;
        }
    }

    let escape = params.escape_rate_hz;
    let mut survival = 1.0;
    for k in 0..k_steps {
        let lambda = escape + scratch.total_rate[k];
        let leave = 1.0 - (-lambda * ds).exp();
        // Share of the survivors that end in a collision during this step,
        // per unit of collision rate.
        let weight = if lambda > 0.0 { survival * leave / lambda } else { survival * ds };
        if scratch.total_rate[k] > 0.0 {
            for i in 0..n {
                scratch.risks[i] += weight * scratch.rate[i * k_steps + k];
            }
        }
        survival *= 1.0 - leave;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn risks(params: &RiskParams, states: &[ObjectState]) -> Vec<f64> {
        let mut s = RiskScratch { states: states.to_vec(), ..Default::default() };
        assess_all(params, &mut s);
        s.risks
    }

    /// ∫∫ N(x; μu, Σu)·N(x; μi, Σi) dx by the trapezoid rule on a fine grid,
    /// which converges spectrally for Gaussians.
    fn overlap_numeric(mu_u: DVec2, su: [[f64; 2]; 2], mu_i: DVec2, si: [[f64; 2]; 2]) -> f64 {
        let pdf = |x: DVec2, mu: DVec2, s: [[f64; 2]; 2]| gaussian_overlap(x - mu, s);
        let lo = mu_u.min(mu_i) - DVec2::splat(8.0);
        let hi = mu_u.max(mu_i) + DVec2::splat(8.0);
        let h = 0.01;
        let (nx, ny) = (((hi.x - lo.x) / h) as usize, ((hi.y - lo.y) / h) as usize);
        let mut sum = 0.0;
        for ix in 0..=nx {
            for iy in 0..=ny {
                let x = lo + DVec2::new(ix as f64 * h, iy as f64 * h);
                sum += pdf(x, mu_u, su) * pdf(x, mu_i, si);
            }
        }
        sum * h * h
    }

    #[test]
    fn closed_form_overlap_matches_numerical_integration() {
        let params = RiskParams::default();
        let cases = [
            (DVec2::new(1.0, 0.3), DVec2::new(-1.2, 0.1), 0.8),
            (DVec2::new(0.4, -0.7), DVec2::new(0.5, 1.0), 1.5),
            (DVec2::new(2.0, 1.0), DVec2::new(-0.8, -0.8), 0.0),
        ];
        for (p, v, s) in cases {
            let si = object_covariance(&params, v, s);
            let (_, _, user) = sigmas(&params, v.length(), s);
            let su = [[user * user, 0.0], [0.0, user * user]];
            let mu_i = p + v * s;
            let sum = [[si[0][0] + su[0][0], si[0][1]], [si[1][0], si[1][1] + su[1][1]]];
            let closed = gaussian_overlap(mu_i, sum);
            let numeric = overlap_numeric(DVec2::ZERO, su, mu_i, si);
            let rel = ((closed - numeric) / numeric).abs();
            assert!(rel < 1e-6, "relative error {rel:e} for p={p} v={v} s={s}");
        }
    }

    #[test]
    fn fast_path_equals_general_overlap() {
        let params = RiskParams { escape_rate_hz: 0.0, ..RiskParams::default() };
        let st = ObjectState::new(1.5, 0.4, -1.0, 0.3);
        let mut s = RiskScratch { states: vec![st], ..Default::default() };
        assess_all(&params, &mut s);
        for k in 0..params.steps() {
            let t = k as f64 * params.interval_s;
            let si = object_covariance(&params, st.v, t);
            let (_, _, u) = sigmas(&params, st.v.length(), t);
            let p = gaussian_overlap(st.p + st.v * t, [[si[0][0] + u * u, si[0][1]], [si[1][0], si[1][1] + u * u]]);
            let fast = s.rate[k] * params.event_duration_s;
            assert!((p - fast).abs() <= 1e-12 * p.max(1e-300), "step {k}: {p} vs {fast}");
        }
    }

    #[test]
    fn risk_grows_as_head_on_object_closes() {
        let params = RiskParams::default();
        let mut last = 0.0;
        for x in (1..=10).rev().map(|i| i as f64 * 0.8) {
            let r = risks(&params, &[ObjectState::new(x, 0.0, -1.3, 0.0)])[0];
            assert!(r > last, "risk at {x} m is {r}, not above {last}");
            last = r;
        }
    }

    #[test]
    fn risk_is_a_probability_and_a_miss_is_lower() {
        let params = RiskParams::default();
        let r = risks(
            &params,
            &[
                ObjectState::new(3.0, 0.0, -1.2, 0.0),
                ObjectState::new(3.0, 1.5, -1.2, 0.0),
                ObjectState::new(0.5, 0.0, 0.0, 0.0),
            ],
        );
        assert!(r.iter().all(|r| (0.0..=1.0).contains(r)));
        assert!(r.iter().sum::<f64>() <= 1.0 + 1e-12);
        assert!(r[1] < r[0]);
        // Competing risks: the close static object damps the others.
        let alone = risks(&params, &[ObjectState::new(3.0, 0.0, -1.2, 0.0)])[0];
        assert!(r[0] < alone);
    }

    #[test]
    fn receding_object_has_lower_risk_than_approaching() {
        let params = RiskParams::default();
        let r = risks(&params, &[ObjectState::new(2.0, 0.0, -1.0, 0.0)])[0];
        let away = risks(&params, &[ObjectState::new(2.0, 0.0, 1.0, 0.0)])[0];
        assert!(away < r * 0.5);
    }

    #[test]
    fn empty_and_far() {
        let params = RiskParams::default();
        assert!(risks(&params, &[]).is_empty());
        assert_eq!(risks(&params, &[ObjectState::new(100.0, 0.0, 0.0, 0.0)])[0], 0.0);
    }
}
