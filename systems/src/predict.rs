//! Trajectory predictors: from a pedestrian's last [`OBSERVED`] positions
//! (one every [`STEP_S`]), their next [`PREDICTED`] positions. The standard
//! protocol of pedestrian-prediction benchmarks on ETH/UCY (8 observed and
//! 12 predicted steps at 2.5 Hz, 3.2 s and 4.8 s); `pedrisk predict` scores
//! them by ADE and FDE.
//!
//! * [`Predictor::ConstantVelocity`]: the last observed step repeated.
//! * [`Predictor::ConstantTurn`]: the last step's speed with the turn rate
//!   measured over the last [`TURN_STEPS`] steps (coordinated turn, the CT
//!   model of IMM filters), so a walker on an arc stays on it; with
//!   `damping` γ < 1 the turn per step decays as γᵏ (walkers end their
//!   turns), γ = 1 is the pure coordinated turn.
//! * [`Predictor::Learned`]: a linear (ridge) correction of the constant
//!   velocity prediction, from the observed steps in the walker's own frame
//!   (x along the last step), and optionally its [`NEIGHBOURS`] nearest
//!   neighbours' positions and velocities relative to it. Fitted offline
//!   (`pedrisk_lab::predict`, with faer); applying it is a 15 × 24 (25 × 24
//!   with neighbours) matrix–vector product.
//!
//! Nothing here allocates: windows and outputs are fixed-size arrays.

use glam::DVec2;

/// Observed positions per window.
pub const OBSERVED: usize = 8;
/// Predicted positions per window.
pub const PREDICTED: usize = 12;
/// Time between positions, s (2.5 Hz).
pub const STEP_S: f64 = 0.4;
/// Steps over which the turn predictor measures the turn rate.
pub const TURN_STEPS: usize = 3;
/// Below this step length (m per step, 0.1 m/s at 2.5 Hz) a walker is
/// standing: no heading, no turn.
pub const STANDING_STEP_M: f64 = 0.04;
/// Largest turn per step the turn predictor extrapolates, rad (π/4 per
/// 0.4 s, about 110°/s: faster is a measurement artefact, not a turn).
pub const MAX_TURN_PER_STEP: f64 = std::f64::consts::FRAC_PI_4;

/// Features of the learned predictor: the 7 observed steps (x, y) in the
/// walker's frame, and a constant.
pub const FEATURES: usize = 2 * (OBSERVED - 1) + 1;
/// Outputs of the learned predictor: 12 positions (x, y) in the walker's
/// frame, as corrections of the constant-velocity prediction.
pub const OUTPUTS: usize = 2 * PREDICTED;
/// Neighbours the learned predictor with neighbours reads: the nearest
/// ones within [`NEIGHBOUR_RANGE_M`] now.
pub const NEIGHBOURS: usize = 2;
/// Features per neighbour (see [`social_features`]).
pub const NEIGHBOUR_FEATURES: usize = 8;
/// Features of the learned predictor with neighbours: the 14 of the
/// history, [`NEIGHBOUR_FEATURES`] per neighbour, and the constant (last,
/// as in [`features`]).
pub const SOCIAL_FEATURES: usize = FEATURES + NEIGHBOURS * NEIGHBOUR_FEATURES;
/// Farther neighbours are not read, m.
pub const NEIGHBOUR_RANGE_M: f64 = 6.0;
/// Length over which a neighbour's weight falls by e, m: a walker reacts
/// to the people near it, and a linear model needs its neighbour terms to
/// fade with distance to express that.
pub const NEIGHBOUR_SCALE_M: f64 = 1.5;
/// Time over which a closest approach's weight falls by e, s: a meeting
/// soon matters more than one at the end of the horizon.
pub const MEETING_SCALE_S: f64 = 2.4;

/// Another walker, now, in the frame of the observed window: position, m,
/// and velocity, m/s.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Neighbour {
    /// Position, m.
    pub p: DVec2,
    /// Velocity, m/s.
    pub v: DVec2,
}

/// A trajectory predictor.
#[derive(Clone, Debug, PartialEq)]
pub enum Predictor {
    /// Constant velocity (the baseline of every benchmark).
    ConstantVelocity,
    /// Constant speed, turn rate decaying by `damping` per step (1: constant).
    ConstantTurn {
        /// γ in [0, 1].
        damping: f64,
    },
    /// Ridge correction of constant velocity.
    Learned(LinearModel),
}

/// The learned predictor's weights: `FEATURES` × `OUTPUTS` (or
/// `SOCIAL_FEATURES` × `OUTPUTS` with neighbours), row-major.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LinearModel {
    /// W[f·OUTPUTS + o].
    pub weights: Vec<f64>,
}

impl Predictor {
    /// The predictor's name in tables.
    pub fn name(&self) -> &'static str {
        match self {
            Predictor::ConstantVelocity => "constant velocity",
            Predictor::ConstantTurn { .. } => "constant turn",
            Predictor::Learned(_) => "learned (ridge)",
        }
    }

    /// The next `PREDICTED` positions after `obs` (oldest first).
    pub fn predict(&self, obs: &[DVec2; OBSERVED]) -> [DVec2; PREDICTED] {
        self.predict_among(obs, &[])
    }

    /// [`Predictor::predict`] among other walkers (in the frame of `obs`,
    /// now); only a learned model with neighbours reads them.
    pub fn predict_among(&self, obs: &[DVec2; OBSERVED], neighbours: &[Neighbour]) -> [DVec2; PREDICTED] {
        match self {
            Predictor::ConstantVelocity => constant_velocity(obs),
            Predictor::ConstantTurn { damping } => constant_turn(obs, *damping),
            Predictor::Learned(m) => m.predict_among(obs, neighbours),
        }
    }
}

/// The last observed step repeated.
pub fn constant_velocity(obs: &[DVec2; OBSERVED]) -> [DVec2; PREDICTED] {
    let last = obs[OBSERVED - 1];
    let step = last - obs[OBSERVED - 2];
    std::array::from_fn(|k| last + step * (k + 1) as f64)
}

/// The turn per step over the last [`TURN_STEPS`] steps, rad (positive
/// counter-clockwise): the mean signed angle between consecutive steps,
/// where both are walking steps; 0 for a standing walker.
pub fn turn_per_step(obs: &[DVec2; OBSERVED]) -> f64 {
    let mut sum = 0.0;
    let mut n = 0;
    for k in OBSERVED - TURN_STEPS..OBSERVED - 1 {
        let a = obs[k] - obs[k - 1];
        let b = obs[k + 1] - obs[k];
        if a.length() >= STANDING_STEP_M && b.length() >= STANDING_STEP_M {
            sum += a.angle_to(b);
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { (sum / n as f64).clamp(-MAX_TURN_PER_STEP, MAX_TURN_PER_STEP) }
}

/// Constant speed from the last step, turning by the measured turn per
/// step times γᵏ at step k = 1, 2, … (γ = `damping`, clamped to [0, 1]).
pub fn constant_turn(obs: &[DVec2; OBSERVED], damping: f64) -> [DVec2; PREDICTED] {
    let gamma = if damping.is_finite() { damping.clamp(0.0, 1.0) } else { 1.0 };
    let mut omega = turn_per_step(obs);
    let mut step = obs[OBSERVED - 1] - obs[OBSERVED - 2];
    let mut p = obs[OBSERVED - 1];
    std::array::from_fn(|_| {
        step = DVec2::from_angle(omega).rotate(step);
        omega *= gamma;
        p += step;
        p
    })
}

/// The rotation into the walker's frame (x along the last step; the
/// world frame for a standing walker).
pub fn walker_frame(obs: &[DVec2; OBSERVED]) -> DVec2 {
    let step = obs[OBSERVED - 1] - obs[OBSERVED - 2];
    let len = step.length();
    // Unit vector of the heading; rotating by its conjugate turns the step onto +x.
    if len >= 1e-9 { DVec2::new(step.x / len, -step.y / len) } else { DVec2::X }
}

/// The learned predictor's features of a window, in the walker's frame.
pub fn features(obs: &[DVec2; OBSERVED]) -> [f64; FEATURES] {
    let to_walker = walker_frame(obs);
    let mut f = [0.0; FEATURES];
    for k in 0..OBSERVED - 1 {
        let d = to_walker.rotate(obs[k + 1] - obs[k]);
        f[2 * k] = d.x;
        f[2 * k + 1] = d.y;
    }
    f[FEATURES - 1] = 1.0;
    f
}

/// The [`NEIGHBOURS`] nearest walkers offered, nearest first, with their
/// distances (infinite in the slots not filled). Kept by insertion into a
/// fixed array: no allocation, and ties keep the order of offering, so
/// what it keeps is deterministic.
#[derive(Clone, Copy, Debug)]
pub struct Nearest(pub [(f64, Neighbour); NEIGHBOURS]);

impl Default for Nearest {
    fn default() -> Self {
        Self([(f64::INFINITY, Neighbour::default()); NEIGHBOURS])
    }
}

impl Nearest {
    /// Keeps `n` at distance `d` if it is finite, within
    /// [`NEIGHBOUR_RANGE_M`] and nearer than one kept.
    pub fn offer(&mut self, d: f64, n: Neighbour) {
        if !(d.is_finite() && n.p.is_finite() && n.v.is_finite() && d <= NEIGHBOUR_RANGE_M) {
            return;
        }
        if let Some(k) = self.0.iter().position(|(e, _)| d < *e) {
            self.0[k..].rotate_right(1);
            self.0[k] = (d, n);
        }
    }

    /// How many are kept.
    pub fn count(&self) -> usize {
        self.0.iter().filter(|(d, _)| d.is_finite()).count()
    }
}

/// The learned predictor's features with neighbours: those of
/// [`features`] (the constant moved to the end), then for each of the
/// [`NEIGHBOURS`] nearest neighbours within [`NEIGHBOUR_RANGE_M`] (nearest
/// first; missing ones all zero), in the walker's frame, with weight
/// w = exp(−d / [`NEIGHBOUR_SCALE_M`]) at distance d: w, w·(its direction
/// from the walker) and w·(its velocity relative to the walker's last
/// step, in m per step); then, for the closest approach within the
/// horizon at that relative velocity (time τ > 0, miss distance m),
/// c = exp(−m / [`NEIGHBOUR_SCALE_M`])·exp(−τ / [`MEETING_SCALE_S`]) and
/// c·(the miss direction). Non-finite neighbours are skipped.
pub fn social_features(obs: &[DVec2; OBSERVED], neighbours: &[Neighbour]) -> [f64; SOCIAL_FEATURES] {
    let own = features(obs);
    let mut f = [0.0; SOCIAL_FEATURES];
    f[..FEATURES - 1].copy_from_slice(&own[..FEATURES - 1]);
    f[SOCIAL_FEATURES - 1] = 1.0;
    let now = obs[OBSERVED - 1];
    let step = now - obs[OBSERVED - 2];
    let mut nearest = Nearest::default();
    for n in neighbours {
        nearest.offer((n.p - now).length(), *n);
    }
    let nearest = nearest.0;
    let to_walker = walker_frame(obs);
    for (slot, (d, n)) in nearest.iter().enumerate() {
        if !d.is_finite() {
            break;
        }
        let w = (-d / NEIGHBOUR_SCALE_M).exp();
        let r = to_walker.rotate(n.p - now);
        let dir = if *d > 1e-9 { r / *d } else { DVec2::ZERO };
        let rel = to_walker.rotate(n.v * STEP_S - step);
        let base = FEATURES - 1 + slot * NEIGHBOUR_FEATURES;
        // Closest approach over the prediction horizon at today's relative
        // velocity: a walker swerves from whom it is about to meet.
        let u = rel / STEP_S;
        let uu = u.length_squared();
        let tau = if uu > 1e-9 { (-r.dot(u) / uu).clamp(0.0, PREDICTED as f64 * STEP_S) } else { 0.0 };
        let miss = r + u * tau;
        let m = miss.length();
        let c = if tau > 0.0 { (-m / NEIGHBOUR_SCALE_M).exp() * (-tau / MEETING_SCALE_S).exp() } else { 0.0 };
        let mdir = if m > 1e-9 { miss / m } else { DVec2::ZERO };
        f[base..base + NEIGHBOUR_FEATURES].copy_from_slice(&[
            w,
            w * dir.x,
            w * dir.y,
            w * rel.x,
            w * rel.y,
            c,
            c * mdir.x,
            c * mdir.y,
        ]);
    }
    f
}

/// The learned predictor's targets: the future minus the constant-velocity
/// prediction, in the walker's frame.
pub fn targets(obs: &[DVec2; OBSERVED], future: &[DVec2; PREDICTED]) -> [f64; OUTPUTS] {
    let to_walker = walker_frame(obs);
    let cv = constant_velocity(obs);
    let mut t = [0.0; OUTPUTS];
    for k in 0..PREDICTED {
        let d = to_walker.rotate(future[k] - cv[k]);
        t[2 * k] = d.x;
        t[2 * k + 1] = d.y;
    }
    t
}

impl LinearModel {
    /// The constant-velocity prediction plus the model's correction.
    pub fn predict(&self, obs: &[DVec2; OBSERVED]) -> [DVec2; PREDICTED] {
        self.predict_among(obs, &[])
    }

    /// Whether the model reads neighbours (it has [`SOCIAL_FEATURES`] rows).
    pub fn reads_neighbours(&self) -> bool {
        self.weights.len() == SOCIAL_FEATURES * OUTPUTS
    }

    /// [`LinearModel::predict`] among other walkers (ignored by a model
    /// without neighbour features).
    pub fn predict_among(&self, obs: &[DVec2; OBSERVED], neighbours: &[Neighbour]) -> [DVec2; PREDICTED] {
        let mut buf = [0.0; SOCIAL_FEATURES];
        let f: &[f64] = if self.reads_neighbours() {
            buf = social_features(obs, neighbours);
            &buf
        } else {
            buf[..FEATURES].copy_from_slice(&features(obs));
            &buf[..FEATURES]
        };
        let mut out = [0.0; OUTPUTS];
        for (fi, &x) in f.iter().enumerate() {
            let row = &self.weights[fi * OUTPUTS..(fi + 1) * OUTPUTS];
            for (o, w) in out.iter_mut().zip(row) {
                *o += x * w;
            }
        }
        // Back from the walker's frame: the inverse rotation is the conjugate.
        let r = walker_frame(obs);
        let from_walker = DVec2::new(r.x, -r.y);
        let cv = constant_velocity(obs);
        std::array::from_fn(|k| cv[k] + from_walker.rotate(DVec2::new(out[2 * k], out[2 * k + 1])))
    }

    /// A model that predicts constant velocity (all weights zero).
    pub fn zero() -> Self {
        Self { weights: vec![0.0; FEATURES * OUTPUTS] }
    }
}

/// The model the risk model's `learned` predictor applies
/// (`[risk] predictor = "learned"`); without it that predictor is linear.
#[derive(bevy_ecs::resource::Resource, Clone, Debug, PartialEq)]
pub struct LearnedPredictor(pub LinearModel);

impl LinearModel {
    /// Whether it has `FEATURES × OUTPUTS` (or, with neighbours,
    /// `SOCIAL_FEATURES × OUTPUTS`) finite weights.
    pub fn is_valid(&self) -> bool {
        (self.weights.len() == FEATURES * OUTPUTS || self.reads_neighbours())
            && self.weights.iter().all(|w| w.is_finite())
    }
}

/// The predicted positions of an object at `p` (ego frame) moving at `v`,
/// every [`STEP_S`] from now: the linear prediction p + v·s plus what a
/// predictor's prediction `pred` on the observed window `obs` (oldest
/// first, the last one now) adds to constant velocity on that window. So
/// the Kalman velocity stays the base and a predictor contributes only its
/// bend.
pub fn bent_path(pred: &[DVec2; PREDICTED], obs: &[DVec2; OBSERVED], p: DVec2, v: DVec2) -> [DVec2; PREDICTED] {
    let cv = constant_velocity(obs);
    std::array::from_fn(|k| p + v * ((k + 1) as f64 * STEP_S) + (pred[k] - cv[k]))
}

/// Average and final displacement errors of a prediction, m.
pub fn displacement_errors(pred: &[DVec2; PREDICTED], truth: &[DVec2; PREDICTED]) -> (f64, f64) {
    let ade = pred.iter().zip(truth).map(|(p, t)| (*p - *t).length()).sum::<f64>() / PREDICTED as f64;
    (ade, (pred[PREDICTED - 1] - truth[PREDICTED - 1]).length())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A walker on a circle of radius `r` at `speed`, one position per step.
    fn arc(r: f64, speed: f64, n: usize) -> Vec<DVec2> {
        let w = speed / r * STEP_S;
        (0..n).map(|k| DVec2::from_angle(k as f64 * w) * r).collect()
    }

    #[test]
    fn turn_model_recovers_a_known_turn_rate() {
        let path = arc(5.0, 1.2, OBSERVED + PREDICTED);
        let obs: [DVec2; OBSERVED] = std::array::from_fn(|k| path[k]);
        let expected = 1.2 / 5.0 * STEP_S;
        let got = turn_per_step(&obs);
        assert!((got - expected).abs() < 1e-12, "{got} vs {expected} rad per step");
        // On the arc, the turn predictor's error is rounding only; constant
        // velocity leaves the arc.
        let truth: [DVec2; PREDICTED] = std::array::from_fn(|k| path[OBSERVED + k]);
        let (turn_ade, _) = displacement_errors(&constant_turn(&obs, 1.0), &truth);
        let (cv_ade, _) = displacement_errors(&constant_velocity(&obs), &truth);
        assert!(turn_ade < 1e-9, "turn ADE {turn_ade}");
        assert!(cv_ade > 0.5, "constant velocity ADE {cv_ade}");
        // Clockwise is negative.
        let mirrored: [DVec2; OBSERVED] = std::array::from_fn(|k| DVec2::new(obs[k].x, -obs[k].y));
        assert!((turn_per_step(&mirrored) + expected).abs() < 1e-12);
    }

    #[test]
    fn standing_walker_has_no_turn_and_stays() {
        let obs = [DVec2::new(1.0, 2.0); OBSERVED];
        assert_eq!(turn_per_step(&obs), 0.0);
        assert!(constant_turn(&obs, 0.8).iter().all(|p| *p == DVec2::new(1.0, 2.0)));
        assert!(LinearModel::zero().predict(&obs).iter().all(|p| *p == DVec2::new(1.0, 2.0)));
    }

    #[test]
    fn zero_model_is_constant_velocity_and_targets_invert_predict() {
        let obs: [DVec2; OBSERVED] = std::array::from_fn(|k| DVec2::new(0.5 * k as f64, 0.1 * (k * k) as f64));
        let cv = constant_velocity(&obs);
        assert_eq!(LinearModel::zero().predict(&obs), cv);
        // A model whose constant row is the targets of one window predicts that window's future exactly.
        let future: [DVec2; PREDICTED] = std::array::from_fn(|k| DVec2::new(3.0 + k as f64, -1.0 + 0.3 * k as f64));
        let t = targets(&obs, &future);
        let mut m = LinearModel::zero();
        m.weights[(FEATURES - 1) * OUTPUTS..].copy_from_slice(&t);
        for (p, f) in m.predict(&obs).iter().zip(&future) {
            assert!((*p - *f).length() < 1e-12);
        }
    }

    #[test]
    fn neighbour_features_do_not_depend_on_the_world_frame_or_far_walkers() {
        let obs: [DVec2; OBSERVED] = std::array::from_fn(|k| DVec2::new(0.5 * k as f64, 0.1 * (k * k) as f64));
        let now = obs[OBSERVED - 1];
        let near = [
            Neighbour { p: now + DVec2::new(2.0, 1.0), v: DVec2::new(-1.0, 0.2) },
            Neighbour { p: now + DVec2::new(-0.5, 3.0), v: DVec2::new(0.0, -1.1) },
        ];
        let f = social_features(&obs, &near);
        assert_eq!(f[..FEATURES - 1], features(&obs)[..FEATURES - 1]);
        assert_eq!(f[SOCIAL_FEATURES - 1], 1.0);
        // Nearest first: the closer walker's weight is the first neighbour's.
        let d0 = (near[0].p - now).length();
        assert!((f[FEATURES - 1] - (-d0 / NEIGHBOUR_SCALE_M).exp()).abs() < 1e-12);
        // Order, far, non-finite walkers and a third one past the nearest two change nothing.
        let mut more = vec![
            near[1],
            Neighbour { p: now + DVec2::new(NEIGHBOUR_RANGE_M + 0.1, 0.0), v: DVec2::ZERO },
            Neighbour { p: DVec2::NAN, v: DVec2::ZERO },
            near[0],
            Neighbour { p: now + DVec2::new(0.0, -4.0), v: DVec2::ONE },
        ];
        assert_eq!(social_features(&obs, &more), f);
        more.clear();
        let alone = social_features(&obs, &more);
        assert!(alone[FEATURES - 1..SOCIAL_FEATURES - 1].iter().all(|x| *x == 0.0));
        // Rotating and moving the world (positions and velocities) changes nothing.
        let r = DVec2::from_angle(-0.7);
        let shift = DVec2::new(-4.0, 9.0);
        let moved: [DVec2; OBSERVED] = std::array::from_fn(|k| r.rotate(obs[k]) + shift);
        let moved_near = near.map(|n| Neighbour { p: r.rotate(n.p) + shift, v: r.rotate(n.v) });
        for (a, b) in f.iter().zip(social_features(&moved, &moved_near)) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
    }

    #[test]
    fn a_model_with_neighbours_reads_them_and_one_without_does_not() {
        let obs: [DVec2; OBSERVED] = std::array::from_fn(|k| DVec2::new(0.4 * k as f64, 0.0));
        let now = obs[OBSERVED - 1];
        let ahead = [Neighbour { p: now + DVec2::new(1.5, 0.2), v: DVec2::new(-1.0, 0.0) }];
        let plain = LinearModel::zero();
        assert!(!plain.reads_neighbours() && plain.is_valid());
        assert_eq!(plain.predict_among(&obs, &ahead), plain.predict(&obs));
        // Weight on the first neighbour's direction y: the walker moves against it.
        let mut social = LinearModel { weights: vec![0.0; SOCIAL_FEATURES * OUTPUTS] };
        assert!(social.reads_neighbours() && social.is_valid());
        for k in 0..PREDICTED {
            social.weights[(FEATURES - 1 + 2) * OUTPUTS + 2 * k + 1] = -1.0;
        }
        let cv = constant_velocity(&obs);
        assert_eq!(social.predict(&obs), cv);
        let swerve = social.predict_among(&obs, &ahead);
        assert!(swerve.iter().zip(&cv).all(|(p, c)| p.y < c.y && (p.x - c.x).abs() < 1e-12), "{swerve:?}");
        let wrong = LinearModel { weights: vec![0.0; (SOCIAL_FEATURES + 1) * OUTPUTS] };
        assert!(!wrong.is_valid());
    }

    #[test]
    fn features_do_not_depend_on_the_world_frame() {
        let obs: [DVec2; OBSERVED] = std::array::from_fn(|k| DVec2::new(0.5 * k as f64, 0.1 * (k * k) as f64));
        let r = DVec2::from_angle(1.1);
        let moved: [DVec2; OBSERVED] = std::array::from_fn(|k| r.rotate(obs[k]) + DVec2::new(7.0, -3.0));
        for (a, b) in features(&obs).iter().zip(features(&moved)) {
            assert!((a - b).abs() < 1e-12);
        }
    }
}
