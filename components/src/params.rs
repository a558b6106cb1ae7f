//! Parameters of the assessment and warning stages, as they appear in
//! `pedrisk.toml`. Every field has a default; `pedrisk config
//! --print-defaults` prints them. The defaults are the best point, for each
//! method on its own, of a coarse grid over the brief's starting ranges on
//! the built-in scenes with N_on fixed at 2 (docs/evaluation.md, "How the defaults were
//! chosen"); the real trajectories were held out to check them.

use bevy_ecs::resource::Resource;
use serde::{Deserialize, Serialize};

use crate::assess::Method;
use crate::param_table::{Param, ParamKind, ParamTable};
use crate::real_param;

/// Distance baseline (NOA's current method).
#[derive(Resource, Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DistanceParams {
    /// Warn when the object is at most this far (m).
    pub threshold_m: f64,
    /// ...and inside this forward field of view, centred on x (degrees).
    pub fov_deg: f64,
}

impl Default for DistanceParams {
    fn default() -> Self {
        Self { threshold_m: 4.5, fov_deg: 170.0 }
    }
}

impl ParamTable for DistanceParams {
    /// `[distance]`, one row per parameter.
    #[rustfmt::skip]
    const PARAMS: &'static [Param<Self>] = &[
        real_param!("distance.threshold_m", "warn when the object is at most this far, m", threshold_m).above(0.0).max(100.0).unit("m").search(0.5, 10.0, false),
        real_param!("distance.fov_deg", "...and inside this forward field of view, degrees", fov_deg).above(0.0).max(360.0),
    ];
}

/// Time and distance of closest encounter (TTCE / DCE).
#[derive(Resource, Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TtcParams {
    /// Warn when the distance at closest encounter is at most this (m)...
    pub distance_threshold_m: f64,
    /// ...and the time to closest encounter at most this (s).
    pub time_threshold_s: f64,
}

impl Default for TtcParams {
    fn default() -> Self {
        Self { distance_threshold_m: 1.0, time_threshold_s: 3.5 }
    }
}

impl ParamTable for TtcParams {
    /// `[ttc]`, one row per parameter.
    #[rustfmt::skip]
    const PARAMS: &'static [Param<Self>] = &[
        real_param!("ttc.distance_threshold_m", "warn when the distance at closest encounter is at most this, m", distance_threshold_m).above(0.0).max(100.0).unit("m").search(0.2, 4.0, false),
        real_param!("ttc.time_threshold_s", "...and the time to closest encounter at most this, s", time_threshold_s).min(0.0).max(600.0).unit("s").search(0.3, 10.0, false),
    ];
}

/// The survival-analysis risk model (BRIEF §4.3).
#[derive(Resource, Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RiskParams {
    /// Warn when R_i reaches this.
    pub threshold: f64,
    /// s_max, the prediction horizon ("trajectory length"), s.
    pub horizon_s: f64,
    /// Δs, the sampling interval of the prediction ("trajectory interval"), s.
    pub interval_s: f64,
    /// τ0⁻¹, the rate at which a collision event is escaped, 1/s.
    pub escape_rate_hz: f64,
    /// Δt, the duration over which a collision event is considered, s.
    pub event_duration_s: f64,
    /// σ0 of an object's position at s = 0, per axis, m.
    pub sigma0_m: f64,
    /// σ growth along the object's motion per metre travelled (σ_lon += g_lon·|v|·s).
    pub growth_lon: f64,
    /// σ growth across the object's motion per metre travelled.
    pub growth_lat: f64,
    /// σ growth of every axis with prediction time regardless of speed, m/s.
    pub growth_base_mps: f64,
    /// σ0 of the wearer's own position, m (the wearer is at the origin, v = 0).
    pub user_sigma0_m: f64,
    /// σ growth of the wearer's position with prediction time, m/s.
    pub user_growth_mps: f64,
    /// Cap on every σ, m.
    pub sigma_max_m: f64,
    /// Where each Δs step samples the collision term: `left` (s = k·Δs,
    /// BRIEF §4.3's discrete form) or `midpoint` (s = (k + ½)·Δs, closer
    /// to the continuous integral, but 0.2–0.3 IoU points lower: docs/evaluation.md).
    pub sampling: StepSampling,
    /// The object's position uncertainty: `fixed` (the growth terms above)
    /// or `track` (the track's own covariance propagated through the motion
    /// model, F(s)·P·F(s)ᵀ + Q(s), plus the growth terms).
    pub uncertainty: Uncertainty,
    /// q of Q(s) with `uncertainty = "track"`: random-acceleration density, m²/s³.
    pub process_accel: f64,
    /// How each object's path is predicted: `linear` (p + v·s, BRIEF §4.3),
    /// `turn` (its recent turn continued) or `learned` (the ridge model of
    /// `pedrisk predict --save-model`, loaded from `[predictor] model`).
    /// The non-linear ones need 2.8 s of the track's history; younger
    /// tracks are predicted linearly.
    pub predictor: PathPredictor,
    /// γ of the turn predictor: the turn per 0.4 s step decays as γᵏ
    /// (0: one step of turn, 1: the pure coordinated turn).
    pub turn_damping: f64,
    /// The collision term P_i(s): `density` (the overlap of the two
    /// Gaussians, BRIEF §4.3, a density in m⁻²) or `disk` (the probability
    /// that the object lies within `collision_radius_m` of the wearer,
    /// BRIEF §4.3's dimensionless alternative).
    pub collision: CollisionTerm,
    /// r_c of `collision = "disk"`, m: the safety bubble's radius.
    pub collision_radius_m: f64,
}

/// What the risk model's collision term measures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CollisionTerm {
    /// N(μ_i − μ_u; 0, Σ_u + Σ_i): the Gaussians' overlap, m⁻².
    #[default]
    Density,
    /// P(|x| ≤ r_c) for x ~ N(μ_i − μ_u, Σ_u + Σ_i): a probability.
    Disk,
}

/// How the risk model predicts an object's path.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PathPredictor {
    /// Constant velocity: μ(s) = p + v·s.
    #[default]
    Linear,
    /// Constant speed with the turn of the last 1.2 s (`turn_damping`).
    Turn,
    /// Constant velocity corrected by a ridge model of the last 2.8 s.
    Learned,
}

/// Where a prediction step samples the collision term.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StepSampling {
    /// At each step's left end, s_k = k·Δs.
    #[default]
    Left,
    /// At each step's midpoint, s_k = (k + ½)·Δs.
    Midpoint,
}

/// Where the risk model's object covariance comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Uncertainty {
    /// Fixed growth with prediction time and speed.
    #[default]
    Fixed,
    /// The track's covariance propagated, plus the fixed growth.
    Track,
}

impl Default for RiskParams {
    fn default() -> Self {
        Self {
            threshold: 0.02,
            horizon_s: 3.0,
            interval_s: 0.1,
            escape_rate_hz: 0.5,
            event_duration_s: 1.0,
            sigma0_m: 0.25,
            growth_lon: 0.5,
            growth_lat: 0.05,
            growth_base_mps: 0.05,
            user_sigma0_m: 0.25,
            user_growth_mps: 0.05,
            sigma_max_m: 2.0,
            sampling: StepSampling::Left,
            uncertainty: Uncertainty::Fixed,
            process_accel: 0.3,
            predictor: PathPredictor::Linear,
            turn_damping: 0.0,
            collision: CollisionTerm::Density,
            collision_radius_m: 1.0,
        }
    }
}

impl ParamTable for RiskParams {
    /// `[risk]`, one row per parameter.
    #[rustfmt::skip]
    const PARAMS: &'static [Param<Self>] = &[
        real_param!("risk.threshold", "warn when the risk R_i reaches this", threshold).above(0.0).max(1.0).search(0.001, 0.5, true),
        real_param!("risk.horizon_s", "s_max: prediction horizon, s", horizon_s).above(0.0).max(60.0).unit("s").search(1.0, 6.0, false),
        real_param!("risk.interval_s", "Δs: prediction sampling interval, s", interval_s).above(0.0).max_param("horizon_s", |p| p.horizon_s).unit("s").search(0.05, 0.5, false),
        real_param!("risk.escape_rate_hz", "τ0⁻¹: rate at which a collision event is escaped, 1/s", escape_rate_hz).min(0.0).max(1000.0).unit("1/s").search(0.05, 5.0, true),
        real_param!("risk.event_duration_s", "Δt: duration over which a collision event is considered, s", event_duration_s).above(0.0).max(1000.0).unit("s").search(0.2, 3.0, false),
        real_param!("risk.sigma0_m", "object position σ per axis at s = 0, m", sigma0_m).above(0.0).max(100.0).unit("m"),
        real_param!("risk.growth_lon", "σ growth along the motion per metre travelled", growth_lon).min(0.0).max(100.0).search(0.0, 2.0, false),
        real_param!("risk.growth_lat", "σ growth across the motion per metre travelled", growth_lat).min(0.0).max(100.0).search(0.0, 1.0, false),
        real_param!("risk.growth_base_mps", "σ growth of every axis with prediction time, m/s", growth_base_mps).min(0.0).max(100.0).unit("m/s").search(0.0, 0.5, false),
        real_param!("risk.user_sigma0_m", "wearer position σ at s = 0, m", user_sigma0_m).above(0.0).max(100.0).unit("m"),
        real_param!("risk.user_growth_mps", "wearer σ growth with prediction time, m/s", user_growth_mps).min(0.0).max(100.0).unit("m/s"),
        real_param!("risk.sigma_max_m", "cap on every σ, m", sigma_max_m).min_param("max(sigma0_m, user_sigma0_m)", |p| p.sigma0_m.max(p.user_sigma0_m)).max(1000.0).unit("m"),
        Param::<Self>::other("risk.sampling", ParamKind::Choice(&["left", "midpoint"]), "where each Δs step samples the collision term: \"midpoint\" or \"left\" (BRIEF's discrete form)"),
        Param::<Self>::other("risk.uncertainty", ParamKind::Choice(&["fixed", "track"]), "object position uncertainty: \"fixed\" (the growth terms) or \"track\" (the track's covariance F·P·Fᵀ + Q, plus the growth terms)"),
        real_param!("risk.process_accel", "q of Q(s) with uncertainty = \"track\": random-acceleration density, m²/s³", process_accel).min(0.0).max(100.0).unit("m²/s³"),
        Param::<Self>::other("risk.predictor", ParamKind::Choice(&["linear", "turn", "learned"]), "path of each object: \"linear\" (p + v·s), \"turn\" (its recent turn continued) or \"learned\" ([predictor] model)"),
        real_param!("risk.turn_damping", "γ of the turn predictor: the turn per 0.4 s step decays as γᵏ (0: one step of turn, 1: pure coordinated turn)", turn_damping).min(0.0).max(1.0),
        Param::<Self>::other("risk.collision", ParamKind::Choice(&["density", "disk"]), "collision term: \"density\" (the Gaussians' overlap, m⁻²) or \"disk\" (the probability of lying within collision_radius_m)"),
        real_param!("risk.collision_radius_m", "r_c of collision = \"disk\": radius of the collision disk around the wearer, m", collision_radius_m).above(0.0).max(100.0).unit("m"),
    ];

    /// Besides the rows: at most 10 000 prediction steps; the
    /// error names the key.
    fn rules(&self) -> Result<(), ParamError> {
        if self.horizon_s / self.interval_s > 10_000.0 {
            return Err(ParamError::new(
                "risk.interval_s",
                format!("risk.interval_s must leave at most 10000 steps in horizon_s, got {}", self.interval_s),
            ));
        }
        Ok(())
    }
}

impl RiskParams {
    /// Number of prediction steps K = s_max/Δs, k = 0 … K−1, each standing
    /// for [k·Δs, (k + 1)·Δs).
    pub fn steps(&self) -> usize {
        ((self.horizon_s / self.interval_s).round() as usize).max(1)
    }

    /// The prediction time at which step k samples the collision term, s.
    pub fn sample_time(&self, k: usize) -> f64 {
        match self.sampling {
            StepSampling::Left => k as f64 * self.interval_s,
            StepSampling::Midpoint => (k as f64 + 0.5) * self.interval_s,
        }
    }
}

/// Consecutive-frame counts of one method's hysteresis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HysteresisCounts {
    /// Consecutive raw detections before the warning switches on (N_on ≥ 1).
    pub on_frames: u32,
    /// Consecutive clear frames before it switches off (N_off ≥ 1).
    pub off_frames: u32,
}

impl Default for HysteresisCounts {
    fn default() -> Self {
        Self { on_frames: 2, off_frames: 8 }
    }
}

/// Hysteresis counts per method (each method is tuned on its own), and the
/// release distance they share.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HysteresisParams {
    /// A warning that is on stays on while its object is at most this far
    /// from the wearer, m (0: off, BRIEF §5's counts alone). The ideal
    /// warning's own rule (keep warning until the object leaves 2 m), as a
    /// policy of the device: on real motion most of every method's missed
    /// frames are that tail (docs/evaluation.md).
    pub release_m: f64,
    /// With `release_m`: only a warning whose object has come within this
    /// distance since it went on is held, m (0: every warning is). At the
    /// ideal warning's bubble (1 m) the hold is the users' rule itself:
    /// once something is inside the bubble, warn until it has left 2 m; a
    /// warning on something that passes wide is not stretched.
    pub entry_m: f64,
    /// N_on / N_off of the risk model's warnings.
    pub risk: HysteresisCounts,
    /// N_on / N_off of the TTC warnings.
    pub ttc: HysteresisCounts,
    /// N_on / N_off of the distance warnings.
    #[serde(deserialize_with = "distance_counts")]
    pub distance: HysteresisCounts,
}

/// `[hysteresis.distance]` over distance's own defaults (2 / 16), not
/// [`HysteresisCounts::default`]'s (2 / 8): a section that sets one count
/// keeps the other's default.
fn distance_counts<'de, D: serde::Deserializer<'de>>(d: D) -> Result<HysteresisCounts, D::Error> {
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Set {
        on_frames: Option<u32>,
        off_frames: Option<u32>,
    }
    let set = Set::deserialize(d)?;
    let base = HysteresisParams::default().distance;
    Ok(HysteresisCounts {
        on_frames: set.on_frames.unwrap_or(base.on_frames),
        off_frames: set.off_frames.unwrap_or(base.off_frames),
    })
}

impl Default for HysteresisParams {
    fn default() -> Self {
        let counts = |on_frames, off_frames| HysteresisCounts { on_frames, off_frames };
        Self { release_m: 0.0, entry_m: 0.0, risk: counts(2, 8), ttc: counts(2, 8), distance: counts(2, 16) }
    }
}

/// One hysteresis count's row: `field` of `method`'s counts.
macro_rules! count_row {
    ($key:literal, $doc:literal, $method:ident . $field:ident, $search_hi:expr) => {
        Param::<Self>::integer($key, $doc, |p| p.$method.$field as f64, |p, v| p.$method.$field = v as u32)
            .min(1.0)
            .max(1000.0)
            .search(1.0, $search_hi, false)
    };
}

impl ParamTable for HysteresisParams {
    /// `[hysteresis]`, `[hysteresis.risk]`, `[hysteresis.ttc]`, `[hysteresis.distance]`.
    #[rustfmt::skip]
    const PARAMS: &'static [Param<Self>] = &[
        real_param!("hysteresis.release_m", "a warning that is on stays on while its object is at most this far, m (0: off)", release_m).min(0.0).max(100.0).unit("m"),
        real_param!("hysteresis.entry_m", "with release_m: only a warning whose object has come this near since it went on is held, m (0: every warning)", entry_m).min(0.0).max(100.0).unit("m"),
        count_row!("hysteresis.risk.on_frames", "N_on: consecutive detections before the warning switches on", risk.on_frames, 10.0),
        count_row!("hysteresis.risk.off_frames", "N_off: consecutive clear frames before it switches off", risk.off_frames, 30.0),
        count_row!("hysteresis.ttc.on_frames", "N_on for TTC", ttc.on_frames, 10.0),
        count_row!("hysteresis.ttc.off_frames", "N_off for TTC", ttc.off_frames, 30.0),
        count_row!("hysteresis.distance.on_frames", "N_on for distance", distance.on_frames, 10.0),
        count_row!("hysteresis.distance.off_frames", "N_off for distance", distance.off_frames, 30.0),
    ];
}

impl HysteresisParams {
    /// The counts of method `m`.
    pub fn for_method(&self, m: Method) -> HysteresisCounts {
        match m {
            Method::Risk => self.risk,
            Method::Ttc => self.ttc,
            Method::Distance => self.distance,
        }
    }
}

/// A parameter outside what the stages can work with.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct ParamError {
    /// The dotted key it is about (`perception.ground.inlier_m`), or the
    /// first of the keys when a rule relates several.
    pub key: String,
    /// What is wrong, starting with the key.
    pub message: String,
}

impl ParamError {
    /// The error of `key`, saying `message`.
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self { key: key.into(), message: message.into() }
    }
}
