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
//! Discretisation: P is sampled once per interval [kΔs, (k+1)Δs), at its
//! left end by default (BRIEF's discrete form; `sampling = "midpoint"`: at
//! its midpoint), and the hazard is held constant over it, which
//! integrates exactly to R_i = Σ_k S_k·(1 − e^{−λ_kΔs})·(P_ik/Δt)/λ_k and
//! keeps Σ_i R_i ≤ 1. The midpoint costs the same and is second-order
//! accurate (on experiment 1 the left end runs 3.3 % below the continuous
//! integral, the midpoint 0.05 % above, medians), but it scores 0.2–0.3
//! IoU points lower with the tuned threshold, so it is an option (docs/evaluation.md).
//!
//! Uncertainty: with `uncertainty = "track"`, an object whose source knows
//! its state covariance P (a Kalman or particle track) gets, on top of the
//! fixed growth, P propagated through the constant-velocity model,
//! F(s)·P·F(s)ᵀ + Q(s); the covariance is then a general 2×2 matrix and
//! the overlap is evaluated in full.
//!
//! Collision term: with `collision = "disk"`, P_i(s) is instead the
//! probability that the object lies within r_c of the wearer,
//! P(|x| ≤ r_c) for x ~ N(μ_i − μ_u, Σ_u + Σ_i) (BRIEF §4.3's
//! dimensionless alternative; [`disk_probability`]). The density rewards
//! being near the wearer's centre; the disk asks what the ideal warning
//! asks, whether the object will be inside the bubble.

use std::f64::consts::TAU;

use bevy_ecs::resource::Resource;
use glam::DVec2;
use pedrisk_components::{CollisionTerm, ObjectState, PosVelCovariance, RiskParams, Uncertainty};

/// Below this exponent (−½ dᵀΣ⁻¹d) the overlap is taken as zero: e^{−60}
/// is 9e−27 of the peak, far below any threshold, and skipping the `exp`
/// keeps the per-frame cost down when most objects are far away.
const NEGLIGIBLE_EXPONENT: f64 = -60.0;

/// Beyond this value of erfc's argument, (|d| − r)/(σ√2), the disk term is
/// taken as zero: erfc(7.5) is 3e−26, the same cut as the density's
/// (11 σ outside the disk), skipping its `exp` for far objects.
const NEGLIGIBLE_Z: f64 = 7.5;

/// The collision term's choice and constants, read once per frame: the
/// disk's radius, 1/Δt, and the density's normalisation 1/(2π·Δt).
#[derive(Clone, Copy)]
struct Collision {
    disk: bool,
    radius: f64,
    inv_dt: f64,
    norm: f64,
}

impl Collision {
    fn of(params: &RiskParams) -> Self {
        let inv_dt = 1.0 / params.event_duration_s;
        Self {
            disk: params.collision == CollisionTerm::Disk,
            radius: params.collision_radius_m,
            inv_dt,
            norm: inv_dt / TAU,
        }
    }

    /// The disk term's P/Δt at offset d ± Σ.
    fn disk_rate(self, d: DVec2, sigma: [[f64; 2]; 2]) -> f64 {
        disk_probability(d, sigma, self.radius) * self.inv_dt
    }
}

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
    /// The predicted path's segment each step falls in, and how far along
    /// it (the same for every object: the path's points are 0.4 s apart).
    step_segment: Vec<(usize, f64)>,
    /// Gathered object states (the ECS system fills it).
    pub states: Vec<ObjectState>,
    /// Their covariances where known, one per state (may be left empty:
    /// then none is known).
    pub covariances: Vec<Option<PosVelCovariance>>,
    /// Their predicted paths where a non-linear predictor gave one, one
    /// per state (may be left empty: then every object is linear).
    pub paths: Vec<Option<PredictedPath>>,
    /// Risks written by [`assess_all`], one per state.
    pub risks: Vec<f64>,
    /// Every track as a neighbour for a learned predictor with neighbours,
    /// one per state (structure not finite, so never read); the ECS system
    /// fills it.
    pub walkers: Vec<crate::predict::Neighbour>,
    /// The neighbours of the object being predicted: the other walkers and
    /// the wearer.
    pub others: Vec<crate::predict::Neighbour>,
}

/// An object's predicted positions every [`crate::predict::STEP_S`] after
/// now (the first at 0.4 s), in the ego frame.
pub type PredictedPath = [DVec2; crate::predict::PREDICTED];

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

/// P(|x| ≤ r) for x ~ N(d, Σ), Σ = [[a, b], [b, c]]: the probability that
/// an object whose offset from the wearer is d ± Σ lies within r.
///
/// There is no closed form (for an isotropic Σ it is a Marcum Q function),
/// and this runs for every object and prediction step, so it is
/// approximated with up to three error functions (`libm`'s). In the frame of d (û along it,
/// ⊥ across), the disk is replaced by the box of the same area whose side
/// along û is the disk's diameter: the near edge, where the object enters
/// the bubble and the warning is decided, is exact, and the side across is
/// πr/4 either way so that a wide Gaussian sees the disk's area πr². The
/// correlation of the two axes is ignored. Against a Monte Carlo of
/// random offsets within 3 m and σ from 0.1 to 2 m it is within 0.10
/// (median 0.006) of the probability; a unit test pins it.
pub fn disk_probability(d: DVec2, sigma: [[f64; 2]; 2], r: f64) -> f64 {
    let [[a, b], [_, c]] = sigma;
    let dist = d.length();
    let u = if dist > 1e-12 { d / dist } else { DVec2::X };
    let var_along = a * u.x * u.x + 2.0 * b * u.x * u.y + c * u.y * u.y;
    let var_across = a * u.y * u.y - 2.0 * b * u.x * u.y + c * u.x * u.x;
    if !(var_along > 0.0 && var_across > 0.0 && (var_along + var_across).is_finite()) {
        return 0.0;
    }
    let inv_along = 1.0 / (var_along * 2.0).sqrt();
    let near = (dist - r) * inv_along;
    if near > NEGLIGIBLE_Z {
        return 0.0;
    }
    let far = (dist + r) * inv_along;
    let along = 0.5 * (libm::erfc(near) - if far > NEGLIGIBLE_Z { 0.0 } else { libm::erfc(far) });
    let across_z = std::f64::consts::FRAC_PI_4 * r / (var_across * 2.0).sqrt();
    // erf(6) is 1 − 2e−17: a narrow Gaussian across needs no error function.
    let across = if across_z > 6.0 { 1.0 } else { libm::erf(across_z) };
    along * across
}

/// Computes R_i for every state into `scratch.risks`, using
/// `scratch.states` as input. The wearer's covariance is isotropic, so
/// Σ = Σ_u + Σ_i is diagonal in the object's motion frame and no matrix is
/// inverted.
pub fn assess_all(params: &RiskParams, scratch: &mut RiskScratch) {
    let n = scratch.states.len();
    let k_steps = params.steps();
    let ds = params.interval_s;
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
    scratch.step_segment.clear();
    for k in 0..k_steps {
        let s = params.sample_time(k);
        let (_, _, user) = sigmas(params, 0.0, s);
        scratch.step_s.push(s);
        scratch.step_base.push(params.sigma0_m + params.growth_base_mps * s);
        scratch.step_user2.push(user * user);
        scratch.step_segment.push(path_segment(s));
    }
    let cap = params.sigma_max_m;

    let use_track = params.uncertainty == Uncertainty::Track;
    let collision = Collision::of(params);
    for (i, st) in scratch.states.iter().enumerate() {
        let speed = st.v.length();
        let e_lon = if speed > 0.0 { st.v / speed } else { DVec2::X };
        let track_cov = if use_track { scratch.covariances.get(i).copied().flatten() } else { None };
        if let Some(path) = scratch.paths.get(i).copied().flatten() {
            let row = &mut scratch.rate[i * k_steps..(i + 1) * k_steps];
            let cov = track_cov.filter(PosVelCovariance::is_finite);
            let steps = PathSteps {
                s: &scratch.step_s,
                base: &scratch.step_base,
                user2: &scratch.step_user2,
                segment: &scratch.step_segment,
            };
            let c = cov.unwrap_or_default();
            match (collision.disk, cov.is_some()) {
                (true, true) => path_rates::<true, true>(params, st, &path, &c, steps, collision, row),
                (true, false) => path_rates::<true, false>(params, st, &path, &c, steps, collision, row),
                (false, true) => path_rates::<false, true>(params, st, &path, &c, steps, collision, row),
                (false, false) => path_rates::<false, false>(params, st, &path, &c, steps, collision, row),
            }
            for (tot, r) in scratch.total_rate.iter_mut().zip(row.iter()) {
                *tot += r;
            }
            continue;
        }
        if let Some(cov) = track_cov.filter(PosVelCovariance::is_finite) {
            let row = &mut scratch.rate[i * k_steps..(i + 1) * k_steps];
            let steps = (&scratch.step_s[..], &scratch.step_user2[..]);
            if collision.disk {
                track_covariance_rates::<true>(params, st, e_lon, &cov, steps, collision, row);
            } else {
                track_covariance_rates::<false>(params, st, e_lon, &cov, steps, collision, row);
            }
            for (tot, r) in scratch.total_rate.iter_mut().zip(row.iter()) {
                *tot += r;
            }
            continue;
        }
        // In the object's motion frame the offset across the motion is
        // constant and the one along it grows linearly: d(s) = p + v·s.
        let object = MotionFrame {
            p_lon: st.p.dot(e_lon),
            p_lat: st.p.dot(e_lon.perp()),
            speed,
            g_lon: params.growth_lon * speed,
            g_lat: params.growth_lat * speed,
            cap,
        };
        let row = &mut scratch.rate[i * k_steps..(i + 1) * k_steps];
        let steps = (&scratch.step_s[..], &scratch.step_base[..], &scratch.step_user2[..]);
        if collision.disk {
            fixed_growth_rates::<true>(&object, steps, collision, row);
        } else {
            fixed_growth_rates::<false>(&object, steps, collision, row);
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

/// An object in its own motion frame, for [`fixed_growth_rates`].
struct MotionFrame {
    p_lon: f64,
    p_lat: f64,
    speed: f64,
    g_lon: f64,
    g_lat: f64,
    cap: f64,
}

/// P_{i,k}/Δt of one object with the fixed growth: Σ is diagonal in its
/// motion frame, so no matrix is inverted. `steps` are s_k, the speed-free
/// part of σ and the wearer's σ² per step. `DISK` picks the collision term
/// at compile time: a branch on it inside the loop cost the density form
/// 1.3× (criterion, 50 × 30).
fn fixed_growth_rates<const DISK: bool>(
    o: &MotionFrame,
    (step_s, step_base, step_user2): (&[f64], &[f64], &[f64]),
    collision: Collision,
    row: &mut [f64],
) {
    let steps = step_s.iter().zip(step_base).zip(step_user2);
    for (out, ((&s, &base), &u2)) in row.iter_mut().zip(steps) {
        let lon = (base + o.g_lon * s).min(o.cap);
        let lat = (base + o.g_lat * s).min(o.cap);
        let a = lon * lon + u2;
        let b = lat * lat + u2;
        let dl = o.p_lon + o.speed * s;
        if DISK {
            *out = collision.disk_rate(DVec2::new(dl, o.p_lat), [[a, 0.0], [0.0, b]]);
            continue;
        }
        let inv_ab = 1.0 / (a * b);
        let exponent = -0.5 * (dl * dl * b + o.p_lat * o.p_lat * a) * inv_ab;
        // Far objects are most of a busy frame: skipping their `exp` is
        // worth more than a branch-free loop (measured: 17.5 µs against
        // 20.9 µs for 50 × 30, and 29 µs with a polynomial exp).
        *out = if exponent > NEGLIGIBLE_EXPONENT { exponent.exp() * inv_ab.sqrt() * collision.norm } else { 0.0 };
    }
}

/// P_{i,k}/Δt of one object whose covariance is the fixed growth plus its
/// track covariance propagated: Σ(s) = Σ_fixed(s) + P_pp + s·(P_pv + P_pvᵀ)
/// + s²·P_vv + q·s³/3·I, with the wearer's σ² on the diagonal.
///
/// `steps` are s_k and the wearer's σ² per step.
fn track_covariance_rates<const DISK: bool>(
    params: &RiskParams,
    st: &ObjectState,
    e_lon: DVec2,
    cov: &PosVelCovariance,
    (step_s, step_user2): (&[f64], &[f64]),
    collision: Collision,
    row: &mut [f64],
) {
    let speed = st.v.length();
    let q = params.process_accel;
    let (ex2, ey2, exy) = (e_lon.x * e_lon.x, e_lon.y * e_lon.y, e_lon.x * e_lon.y);
    // `PosVelCovariance::position_after`, with P_pv + P_pvᵀ hoisted out of
    // the loop: this is the per-frame hot path (measured 38 µs against 40
    // for 50 × 30 with the call).
    let pv_sym = cov.pv + cov.pv.transpose();
    for (out, (&s, &u2)) in row.iter_mut().zip(step_s.iter().zip(step_user2)) {
        let (lon, lat, _) = sigmas(params, speed, s);
        let (l2, t2) = (lon * lon, lat * lat);
        let c = cov.pp + pv_sym * s + cov.vv * (s * s);
        let qs = q * s * s * s / 3.0;
        let a = l2 * ex2 + t2 * ey2 + c.x_axis.x + qs + u2;
        let cc = l2 * ey2 + t2 * ex2 + c.y_axis.y + qs + u2;
        let b = (l2 - t2) * exy + 0.5 * (c.x_axis.y + c.y_axis.x);
        let det = a * cc - b * b;
        if det <= 0.0 || !det.is_finite() {
            *out = 0.0;
            continue;
        }
        let d = st.p + st.v * s;
        if DISK {
            *out = collision.disk_rate(d, [[a, b], [b, cc]]);
            continue;
        }
        // One division per step, as in the fixed-growth loop.
        let inv_det = 1.0 / det;
        let exponent = -0.5 * (cc * d.x * d.x - 2.0 * b * d.x * d.y + a * d.y * d.y) * inv_det;
        *out = if exponent > NEGLIGIBLE_EXPONENT { exponent.exp() * inv_det.sqrt() * collision.norm } else { 0.0 };
    }
}

/// The segment of a predicted path that prediction time `s` falls in
/// (segment j runs from point j − 1 to point j, point −1 being now), and the
/// fraction of it covered; the last segment continues beyond the path.
fn path_segment(s: f64) -> (usize, f64) {
    use crate::predict::{PREDICTED, STEP_S};
    let u = (s / STEP_S).max(0.0);
    let j = (u.floor() as usize).min(PREDICTED - 1);
    (j, u - j as f64)
}

/// The per-step inputs every object shares.
#[derive(Clone, Copy)]
struct PathSteps<'a> {
    s: &'a [f64],
    base: &'a [f64],
    user2: &'a [f64],
    segment: &'a [(usize, f64)],
}

/// P_{i,k}/Δt of one object on a predicted path: the mean follows the
/// path, the fixed growth (with the object's speed) lies along the path's
/// direction at each step, and the track covariance, where given (`TRACK`),
/// is added propagated as in [`track_covariance_rates`]; the full 2×2
/// overlap.
///
/// The segments' starts and directions are worked out once per object, and
/// only for the segments the horizon reaches (8 of 12 at 3 s). The
/// direction enters only as e_x², e_y², e_x·e_y, the segment's components'
/// products over its squared length: one division per segment and no
/// square root. With that and the track covariance a const generic, the
/// bench went from 1.33× to about 1.15× the track-covariance form
/// (docs/benchmarks.md); setting each segment up inside the step loop when
/// the first step reaches it, without the tables, measured slower (a
/// branch in the loop).
fn path_rates<const DISK: bool, const TRACK: bool>(
    params: &RiskParams,
    st: &ObjectState,
    path: &PredictedPath,
    cov: &PosVelCovariance,
    steps: PathSteps<'_>,
    collision: Collision,
    row: &mut [f64],
) {
    use crate::predict::PREDICTED;
    let speed = st.v.length();
    let (g_lon, g_lat, cap) = (params.growth_lon * speed, params.growth_lat * speed, params.sigma_max_m);
    // A segment too short to have a direction takes the velocity's
    // (or, standing still, the x axis).
    let fallback = if speed > 0.0 {
        let e = st.v / speed;
        (e.x * e.x, e.y * e.y, e.x * e.y)
    } else {
        (1.0, 0.0, 0.0)
    };
    let used = steps.segment.last().map_or(0, |&(j, _)| j + 1).min(PREDICTED);
    let mut start = [st.p; PREDICTED];
    let mut delta = [DVec2::ZERO; PREDICTED];
    // Per segment: e_x², e_y², e_x·e_y of its direction.
    let mut dir = [fallback; PREDICTED];
    for j in 0..used {
        let a = if j == 0 { st.p } else { path[j - 1] };
        let seg = path[j] - a;
        let len2 = seg.length_squared();
        start[j] = a;
        delta[j] = seg;
        if len2 > 1e-18 {
            let inv = 1.0 / len2;
            dir[j] = (seg.x * seg.x * inv, seg.y * seg.y * inv, seg.x * seg.y * inv);
        }
    }
    let q = params.process_accel;
    let pv_sym = cov.pv + cov.pv.transpose();
    let steps = steps.s.iter().zip(steps.base).zip(steps.user2).zip(steps.segment);
    for (out, (((&s, &base), &u2), &(j, frac))) in row.iter_mut().zip(steps) {
        let mu = start[j] + delta[j] * frac;
        let (ex2, ey2, exy) = dir[j];
        let lon = (base + g_lon * s).min(cap);
        let lat = (base + g_lat * s).min(cap);
        let (l2, t2) = (lon * lon, lat * lat);
        let mut a = l2 * ex2 + t2 * ey2 + u2;
        let mut c = l2 * ey2 + t2 * ex2 + u2;
        let mut b = (l2 - t2) * exy;
        if TRACK {
            // `PosVelCovariance::position_after`, with P_pv + P_pvᵀ hoisted.
            let m = cov.pp + pv_sym * s + cov.vv * (s * s);
            let qs = q * s * s * s / 3.0;
            a += m.x_axis.x + qs;
            c += m.y_axis.y + qs;
            b += 0.5 * (m.x_axis.y + m.y_axis.x);
        }
        let det = a * c - b * b;
        if det <= 0.0 || !det.is_finite() {
            *out = 0.0;
            continue;
        }
        if DISK {
            *out = collision.disk_rate(mu, [[a, b], [b, c]]);
            continue;
        }
        let inv_det = 1.0 / det;
        let exponent = -0.5 * (c * mu.x * mu.x - 2.0 * b * mu.x * mu.y + a * mu.y * mu.y) * inv_det;
        *out = if exponent > NEGLIGIBLE_EXPONENT { exponent.exp() * inv_det.sqrt() * collision.norm } else { 0.0 };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pedrisk_components::StepSampling;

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

    /// P(|x| ≤ r) for x ~ N(d, Σ) by the midpoint rule on a polar grid of
    /// the disk (200 radii × 400 angles).
    fn disk_numeric(d: DVec2, sigma: [[f64; 2]; 2], r: f64) -> f64 {
        let (nr, na) = (200, 400);
        let (dr, da) = (r / nr as f64, TAU / na as f64);
        let mut sum = 0.0;
        for i in 0..nr {
            let rho = (i as f64 + 0.5) * dr;
            for j in 0..na {
                let x = DVec2::from_angle((j as f64 + 0.5) * da) * rho;
                sum += gaussian_overlap(x - d, sigma) * rho;
            }
        }
        sum * dr * da
    }

    #[test]
    fn disk_probability_is_close_to_the_integral_over_the_disk() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mut worst, mut total) = (0.0_f64, 0.0);
        let cases = 60_u32;
        for _ in 0..cases {
            let d = DVec2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
            let (s1, s2): (f64, f64) = (rng.random_range(0.1..2.0), rng.random_range(0.1..2.0));
            let e = DVec2::from_angle(rng.random_range(0.0..std::f64::consts::PI));
            let (a, c) = (s1 * s1 * e.x * e.x + s2 * s2 * e.y * e.y, s1 * s1 * e.y * e.y + s2 * s2 * e.x * e.x);
            let b = (s1 * s1 - s2 * s2) * e.x * e.y;
            let sigma = [[a, b], [b, c]];
            let err = (disk_probability(d, sigma, 1.0) - disk_numeric(d, sigma, 1.0)).abs();
            worst = worst.max(err);
            total += err;
        }
        // The box approximation's documented accuracy (Monte Carlo of 400
        // cases: at most 0.10, median 0.006).
        assert!(worst < 0.11, "worst {worst}");
        let mean = total / f64::from(cases);
        assert!(mean < 0.02, "mean {mean}");
        // Its limits: a sharp Gaussian is a step at the disk's edge (the
        // near edge is exact), and a wide one sees the disk's area.
        let sharp = [[0.0025, 0.0], [0.0, 0.0025]];
        assert!((disk_probability(DVec2::new(0.5, 0.3), sharp, 1.0) - 1.0).abs() < 1e-9);
        assert!(disk_probability(DVec2::new(1.5, 0.0), sharp, 1.0) < 1e-9);
        let edge = disk_probability(DVec2::new(0.0, 1.0), sharp, 1.0);
        assert!((edge - 0.5).abs() < 0.02, "{edge}");
        let wide = [[4.0, 0.0], [0.0, 4.0]];
        let exact = 1.0 - (-1.0_f64 / 8.0).exp();
        assert!((disk_probability(DVec2::ZERO, wide, 1.0) - exact).abs() < 0.01 * exact);
        // Hostile covariances give no collision, not NaN.
        assert_eq!(disk_probability(DVec2::ONE, [[f64::NAN, 0.0], [0.0, 1.0]], 1.0), 0.0);
        assert_eq!(disk_probability(DVec2::ONE, [[f64::INFINITY, 0.0], [0.0, 1.0]], 1.0), 0.0);
    }

    #[test]
    fn disk_risk_asks_whether_the_object_enters_the_disk() {
        let params = RiskParams { collision: pedrisk_components::CollisionTerm::Disk, ..RiskParams::default() };
        // Passing 0.6 m and 1.6 m to the side of a 1 m disk.
        let inside = risks(&params, &[ObjectState::new(3.0, 0.6, -1.2, 0.0)])[0];
        let outside = risks(&params, &[ObjectState::new(3.0, 1.6, -1.2, 0.0)])[0];
        assert!((0.0..=1.0).contains(&inside) && outside < inside / 3.0, "{inside} vs {outside}");
        let wider = RiskParams { collision_radius_m: 2.0, ..params };
        assert!(risks(&wider, &[ObjectState::new(3.0, 1.6, -1.2, 0.0)])[0] > inside / 2.0);
        // The three forms (fixed growth, zero track covariance, a straight
        // path) give the same disk risk.
        let states = [ObjectState::new(4.0, 0.3, -1.3, 0.0), ObjectState::new(2.0, -2.0, 0.2, 0.9)];
        let fixed = risks(&params, &states);
        let track = RiskParams { uncertainty: Uncertainty::Track, process_accel: 0.0, ..params };
        let mut t = RiskScratch {
            states: states.to_vec(),
            covariances: vec![Some(PosVelCovariance::default()); 2],
            ..Default::default()
        };
        assess_all(&track, &mut t);
        let mut p = RiskScratch {
            states: states.to_vec(),
            paths: states.iter().map(|st| Some(straight_path(st))).collect(),
            ..Default::default()
        };
        assess_all(&params, &mut p);
        for ((a, b), c) in fixed.iter().zip(&t.risks).zip(&p.risks) {
            assert!(*a > 1e-6, "{a}");
            assert!((a - b).abs() <= 1e-9 * a && (a - c).abs() <= 1e-9 * a, "{a} {b} {c}");
        }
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
            let t = params.sample_time(k);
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

    /// F(s)·P·F(s)ᵀ + Q(s) against a Monte Carlo of the motion model it
    /// describes: x0 ~ N(0, P), then white random acceleration of density q
    /// integrated in small steps.
    #[test]
    fn covariance_propagation_matches_monte_carlo() {
        use glam::DMat2;
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let cov = PosVelCovariance {
            pp: DMat2::from_cols_array(&[0.04, 0.01, 0.01, 0.09]),
            pv: DMat2::from_cols_array(&[0.02, -0.01, 0.005, 0.03]),
            vv: DMat2::from_cols_array(&[0.25, 0.05, 0.05, 0.16]),
        };
        let (q, s, dt): (f64, f64, f64) = (0.5, 2.0, 0.05);
        // The joint 4×4 covariance [[pp, pv], [pvᵀ, vv]] by its Cholesky factor.
        let m = [
            [cov.pp.x_axis.x, cov.pp.y_axis.x, cov.pv.x_axis.x, cov.pv.y_axis.x],
            [cov.pp.x_axis.y, cov.pp.y_axis.y, cov.pv.x_axis.y, cov.pv.y_axis.y],
            [cov.pv.x_axis.x, cov.pv.x_axis.y, cov.vv.x_axis.x, cov.vv.y_axis.x],
            [cov.pv.y_axis.x, cov.pv.y_axis.y, cov.vv.x_axis.y, cov.vv.y_axis.y],
        ];
        let mut l = [[0.0f64; 4]; 4];
        for i in 0..4 {
            for j in 0..=i {
                let sum: f64 = (0..j).map(|k| l[i][k] * l[j][k]).sum();
                l[i][j] = if i == j { (m[i][i] - sum).sqrt() } else { (m[i][j] - sum) / l[j][j] };
            }
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let n = 40_000;
        let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
        let steps = (s / dt).round() as usize;
        for _ in 0..n {
            let z: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(&mut rng));
            let x: [f64; 4] = std::array::from_fn(|i| (0..4).map(|k| l[i][k] * z[k]).sum());
            let (mut p, mut v) = (DVec2::new(x[0], x[1]), DVec2::new(x[2], x[3]));
            for _ in 0..steps {
                // Exact discretisation of white acceleration over dt.
                let (a, b): (f64, f64) = (StandardNormal.sample(&mut rng), StandardNormal.sample(&mut rng));
                let (c, d): (f64, f64) = (StandardNormal.sample(&mut rng), StandardNormal.sample(&mut rng));
                let sv = (q * dt).sqrt();
                let dv = DVec2::new(a, b) * sv;
                // Position noise correlated with dv: Cov = q·dt³/3, cross q·dt²/2.
                let dp = dv * (dt / 2.0) + DVec2::new(c, d) * (q * dt.powi(3) / 12.0).sqrt();
                p += v * dt + dp;
                v += dv;
            }
            xx += p.x * p.x;
            xy += p.x * p.y;
            yy += p.y * p.y;
        }
        let (xx, xy, yy) = (xx / n as f64, xy / n as f64, yy / n as f64);
        let want = cov.position_after(s, q);
        for (got, want, what) in [(xx, want.x_axis.x, "xx"), (yy, want.y_axis.y, "yy")] {
            assert!(((got - want) / want).abs() < 0.02, "{what}: Monte Carlo {got} vs propagated {want}");
        }
        // The cross term, relative to the scale of the matrix.
        assert!((xy - want.x_axis.y).abs() < 0.02 * want.x_axis.x.max(want.y_axis.y), "xy {xy} vs {}", want.x_axis.y);
    }

    #[test]
    fn track_uncertainty_with_zero_covariance_equals_fixed_growth() {
        let fixed = RiskParams::default();
        let track = RiskParams { uncertainty: Uncertainty::Track, process_accel: 0.0, ..fixed };
        let states = vec![ObjectState::new(3.0, 0.4, -1.2, 0.1), ObjectState::new(2.0, -1.0, 0.3, 0.8)];
        let mut a = RiskScratch { states: states.clone(), ..Default::default() };
        assess_all(&fixed, &mut a);
        let mut b =
            RiskScratch { states, covariances: vec![Some(PosVelCovariance::default()); 2], ..Default::default() };
        assess_all(&track, &mut b);
        for (x, y) in a.risks.iter().zip(&b.risks) {
            assert!((x - y).abs() <= 1e-12 * x.max(1e-300), "{x} vs {y}");
        }
        // A wider track covariance spreads a head-on object's risk: lower peak.
        let mut c = RiskScratch {
            states: vec![ObjectState::new(3.0, 0.0, -1.2, 0.0)],
            covariances: vec![Some(PosVelCovariance {
                pp: glam::DMat2::IDENTITY * 0.5,
                vv: glam::DMat2::IDENTITY * 0.5,
                ..Default::default()
            })],
            ..Default::default()
        };
        assess_all(&track, &mut c);
        let alone = risks(&fixed, &[ObjectState::new(3.0, 0.0, -1.2, 0.0)])[0];
        assert!(c.risks[0] < alone, "{} vs {alone}", c.risks[0]);
    }

    /// The midpoint rule against the continuous integral of the model,
    /// evaluated with 100 sub-steps per step: the left end runs low, the
    /// midpoint within a fraction of that error.
    #[test]
    fn midpoint_sampling_is_closer_to_the_continuous_integral() {
        let base = RiskParams { escape_rate_hz: 0.5, ..RiskParams::default() };
        let fine = RiskParams { interval_s: base.interval_s / 100.0, sampling: StepSampling::Midpoint, ..base };
        let st = [ObjectState::new(3.0, 0.2, -1.3, 0.0)];
        let exact = risks(&fine, &st)[0];
        let left = risks(&RiskParams { sampling: StepSampling::Left, ..base }, &st)[0];
        let mid = risks(&RiskParams { sampling: StepSampling::Midpoint, ..base }, &st)[0];
        let (e_left, e_mid) = (((left - exact) / exact).abs(), ((mid - exact) / exact).abs());
        assert!(e_mid < e_left / 10.0, "left {e_left:e}, midpoint {e_mid:e}");
    }

    /// The position on `path` at prediction time `s`, and the unit direction
    /// of motion there: linear between now (`p`) and the predicted positions,
    /// the last segment continued beyond them. `fallback` is the direction
    /// where the path stands still.
    fn along_path(p: DVec2, path: &PredictedPath, s: f64, fallback: DVec2) -> (DVec2, DVec2) {
        let (j, frac) = path_segment(s);
        let a = if j == 0 { p } else { path[j - 1] };
        let seg = path[j] - a;
        let len = seg.length();
        let dir = if len > 1e-9 { seg / len } else { fallback };
        (a + seg * frac, dir)
    }

    fn straight_path(st: &ObjectState) -> PredictedPath {
        std::array::from_fn(|k| st.p + st.v * ((k + 1) as f64 * crate::predict::STEP_S))
    }

    #[test]
    fn a_straight_path_equals_the_linear_prediction() {
        let params = RiskParams::default();
        let states = [
            ObjectState::new(4.0, 0.3, -1.3, 0.0),
            ObjectState::new(2.0, -2.0, 0.2, 0.9),
            ObjectState::new(1.0, 1.0, 0.0, 0.0),
        ];
        let linear = risks(&params, &states);
        let mut s = RiskScratch {
            states: states.to_vec(),
            paths: states.iter().map(|st| Some(straight_path(st))).collect(),
            ..Default::default()
        };
        assess_all(&params, &mut s);
        for (a, b) in linear.iter().zip(&s.risks) {
            assert!((a - b).abs() <= 1e-12 * a.max(1e-300), "{a} vs {b}");
        }
        // With track covariance too, against the track-covariance form.
        let track = RiskParams { uncertainty: Uncertainty::Track, ..params };
        let cov = PosVelCovariance {
            pp: glam::DMat2::from_cols_array(&[0.04, 0.01, 0.01, 0.03]),
            pv: glam::DMat2::from_cols_array(&[0.02, 0.0, 0.005, 0.01]),
            vv: glam::DMat2::from_cols_array(&[0.09, 0.02, 0.02, 0.05]),
        };
        let mut plain = RiskScratch { states: states.to_vec(), covariances: vec![Some(cov); 3], ..Default::default() };
        assess_all(&track, &mut plain);
        s.covariances = vec![Some(cov); 3];
        assess_all(&track, &mut s);
        for (a, b) in plain.risks.iter().zip(&s.risks) {
            assert!((a - b).abs() <= 1e-9 * a.max(1e-300), "{a} vs {b}");
        }
    }

    /// One object on a bent path, against the risk model written out step
    /// by step from BRIEF §4.3: the mean and the growth's direction from
    /// [`along_path`] (a square root per step), the track covariance from
    /// [`PosVelCovariance::position_after`], the overlap from
    /// [`gaussian_overlap`], and the one-object survival sum.
    #[test]
    fn a_bent_path_matches_the_model_written_out_per_step() {
        let st = ObjectState::new(3.0, 0.8, -1.2, -0.1);
        let mut p = st.p;
        let mut step = st.v * crate::predict::STEP_S;
        let path: PredictedPath = std::array::from_fn(|k| {
            // A standing segment too: its direction falls back to the velocity's.
            if k != 3 {
                step = DVec2::from_angle(-0.12).rotate(step);
                p += step;
            }
            p
        });
        let cov = PosVelCovariance {
            pp: glam::DMat2::from_cols_array(&[0.04, 0.01, 0.01, 0.03]),
            pv: glam::DMat2::from_cols_array(&[0.02, 0.0, 0.005, 0.01]),
            vv: glam::DMat2::from_cols_array(&[0.09, 0.02, 0.02, 0.05]),
        };
        for uncertainty in [Uncertainty::Fixed, Uncertainty::Track] {
            let params = RiskParams { uncertainty, ..RiskParams::default() };
            let mut scratch = RiskScratch {
                states: vec![st],
                covariances: vec![Some(cov)],
                paths: vec![Some(path)],
                ..Default::default()
            };
            assess_all(&params, &mut scratch);
            let (mut survival, mut reference) = (1.0, 0.0);
            for k in 0..params.steps() {
                let s = params.sample_time(k);
                let (mu, e) = along_path(st.p, &path, s, st.v.normalize());
                let (lon, lat, user) = sigmas(&params, st.v.length(), s);
                let (l2, t2) = (lon * lon, lat * lat);
                let mut sigma = [
                    [l2 * e.x * e.x + t2 * e.y * e.y + user * user, (l2 - t2) * e.x * e.y],
                    [(l2 - t2) * e.x * e.y, l2 * e.y * e.y + t2 * e.x * e.x + user * user],
                ];
                if uncertainty == Uncertainty::Track {
                    let m = cov.position_after(s, params.process_accel);
                    sigma[0][0] += m.x_axis.x;
                    sigma[1][1] += m.y_axis.y;
                    sigma[0][1] += 0.5 * (m.x_axis.y + m.y_axis.x);
                    sigma[1][0] = sigma[0][1];
                }
                let rate = gaussian_overlap(mu, sigma) / params.event_duration_s;
                let lambda = params.escape_rate_hz + rate;
                let leave = 1.0 - (-lambda * params.interval_s).exp();
                reference += survival * leave / lambda * rate;
                survival *= 1.0 - leave;
            }
            let got = scratch.risks[0];
            assert!(reference > 1e-4, "{reference}");
            assert!((got - reference).abs() <= 1e-12 * reference, "{uncertainty:?}: {got} vs {reference}");
        }
    }

    #[test]
    fn a_path_that_turns_away_lowers_the_risk() {
        // Heading past the wearer at 1.3 m/s, 0.6 m off the line: turning
        // further away must lower the risk, heading at the wearer raise it.
        let params = RiskParams::default();
        let st = ObjectState::new(4.0, 0.6, -1.3, 0.0);
        let bend = |turn: f64| -> PredictedPath {
            let mut p = st.p;
            let mut step = st.v * crate::predict::STEP_S;
            std::array::from_fn(|_| {
                step = DVec2::from_angle(turn).rotate(step);
                p += step;
                p
            })
        };
        let risk = |path: PredictedPath| {
            let mut s = RiskScratch { states: vec![st], paths: vec![Some(path)], ..Default::default() };
            assess_all(&params, &mut s);
            s.risks[0]
        };
        let straight = risk(straight_path(&st));
        // Moving in −x, a clockwise turn (negative) bends towards +y, away.
        assert!(risk(bend(-0.15)) < 0.5 * straight, "away {} vs {straight}", risk(bend(-0.15)));
        // Straight at the wearer instead, at the same speed: higher.
        let at_wearer: PredictedPath =
            std::array::from_fn(|k| st.p - st.p.normalize() * (1.3 * (k + 1) as f64 * crate::predict::STEP_S));
        assert!(risk(at_wearer) > 1.5 * straight, "at the wearer {} vs {straight}", risk(at_wearer));
        // Positions along the path: halfway through the second segment.
        let path = straight_path(&st);
        let (mu, dir) = along_path(st.p, &path, 0.6, DVec2::X);
        assert!((mu - (st.p + st.v * 0.6)).length() < 1e-12);
        assert!((dir - DVec2::NEG_X).length() < 1e-12);
    }
}
