use bevy_ecs::component::Component;
use glam::{DMat2, DVec2};

/// The id a track carries in the object states s = [id, px, py, vx, vy].
/// Stable for as long as the source (ground truth or a tracker) keeps it.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TrackId(pub u32);

/// Track ids from here up are static structure (walls, kerbs: segments of
/// the Cluster stage, tracked by their own filter), below are objects.
/// Structure is assessed and warned like any track, but scored in its own
/// table rather than by MOTA (the run files carry no kind column, so the id
/// range is the mark: ARCHITECTURE.md "Files a run writes").
pub const STRUCTURE_ID_BASE: u32 = 1_000_000_000;

impl TrackId {
    /// Whether the track is a structure segment (see [`STRUCTURE_ID_BASE`]).
    pub fn is_structure(self) -> bool {
        self.0 >= STRUCTURE_ID_BASE
    }
}

/// One object's state in the 2D ego frame, relative to the wearer:
/// `p` in m, `v` in m/s (apparent motion, including the wearer's own).
///
/// Spawning it brings the per-method assessments and the warning state
/// along, so sources only spawn `(TrackId, ObjectState)`.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
#[require(
    crate::DistanceAssessment,
    crate::TtcAssessment,
    crate::RiskAssessment,
    crate::Warning,
    StateCovariance,
    MotionHistory,
    TrackMotion
)]
pub struct ObjectState {
    /// Position, m.
    pub p: DVec2,
    /// Velocity, m/s.
    pub v: DVec2,
}

impl ObjectState {
    /// The state at (px, py) m moving at (vx, vy) m/s.
    pub fn new(px: f64, py: f64, vx: f64, vy: f64) -> Self {
        Self { p: DVec2::new(px, py), v: DVec2::new(vx, vy) }
    }

    /// Whether position and velocity are finite.
    pub fn is_finite(&self) -> bool {
        self.p.is_finite() && self.v.is_finite()
    }
}

/// The covariance of a state [p, v] in 2×2 blocks: position (m²),
/// position–velocity (m²/s) and velocity (m²/s²). The default is zero
/// (glam's matrices default to the identity).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PosVelCovariance {
    /// Cov(p, p), m².
    pub pp: DMat2,
    /// Cov(p, v), m²/s.
    pub pv: DMat2,
    /// Cov(v, v), m²/s².
    pub vv: DMat2,
}

impl Default for PosVelCovariance {
    fn default() -> Self {
        Self { pp: DMat2::ZERO, pv: DMat2::ZERO, vv: DMat2::ZERO }
    }
}

impl PosVelCovariance {
    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.pp.is_finite() && self.pv.is_finite() && self.vv.is_finite()
    }

    /// The position covariance after `s` seconds of constant-velocity
    /// motion with random acceleration of density `q` (m²/s³):
    /// F(s)·P·F(s)ᵀ + Q(s) restricted to position, with F = [[I, s·I], [0, I]],
    /// = P_pp + s·(P_pv + P_pvᵀ) + s²·P_vv + q·s³/3·I.
    pub fn position_after(&self, s: f64, q: f64) -> DMat2 {
        self.pp + (self.pv + self.pv.transpose()) * s + self.vv * (s * s) + DMat2::IDENTITY * (q * s * s * s / 3.0)
    }
}

/// The state's covariance where the source knows it (a Kalman or particle
/// track); `None` for ground truth and differenced states. Plain data,
/// written by the source with the state.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct StateCovariance(pub Option<PosVelCovariance>);

/// Samples a [`MotionHistory`] holds: at most one per
/// [`MotionHistory::MIN_SPACING_S`], so at 15 Hz they span 4.2 s, more than
/// the 2.8 s the predictors read.
pub const HISTORY_LEN: usize = 64;

/// A track's recent positions in the heading-fixed frame ([`EgoHeading`]),
/// oldest first in a ring: what the risk model's non-linear predictors
/// read (`[risk] predictor`). Fixed size, so recording it never allocates.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct MotionHistory {
    t_s: [f64; HISTORY_LEN],
    p: [DVec2; HISTORY_LEN],
    /// Index of the oldest sample.
    start: usize,
    len: usize,
}

impl Default for MotionHistory {
    fn default() -> Self {
        Self { t_s: [0.0; HISTORY_LEN], p: [DVec2::ZERO; HISTORY_LEN], start: 0, len: 0 }
    }
}

impl MotionHistory {
    /// Samples closer together than this are not kept (a 30 Hz source keeps
    /// every other frame), so the ring spans enough time at any rate.
    pub const MIN_SPACING_S: f64 = 0.045;

    /// Records position `p` (heading-fixed frame, m) at time `t_s`. A clock
    /// that runs backwards, or a non-finite sample, starts the history anew.
    pub fn push(&mut self, t_s: f64, p: DVec2) {
        if !t_s.is_finite() || !p.is_finite() {
            self.len = 0;
            return;
        }
        if let Some(last) = self.last_time() {
            if t_s < last {
                self.len = 0;
            } else if t_s - last < Self::MIN_SPACING_S {
                return;
            }
        }
        let at = (self.start + self.len) % HISTORY_LEN;
        self.t_s[at] = t_s;
        self.p[at] = p;
        if self.len < HISTORY_LEN {
            self.len += 1;
        } else {
            self.start = (self.start + 1) % HISTORY_LEN;
        }
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no sample is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn get(&self, k: usize) -> (f64, DVec2) {
        let i = (self.start + k) % HISTORY_LEN;
        (self.t_s[i], self.p[i])
    }

    /// Time of the newest sample, s.
    pub fn last_time(&self) -> Option<f64> {
        (self.len > 0).then(|| self.get(self.len - 1).0)
    }

    /// The position at time `t_s`, interpolated linearly between the two
    /// samples around it; `None` outside the samples' span.
    pub fn at(&self, t_s: f64) -> Option<DVec2> {
        if self.len == 0 || !t_s.is_finite() {
            return None;
        }
        let (t0, _) = self.get(0);
        let (tn, pn) = self.get(self.len - 1);
        if t_s < t0 || t_s > tn {
            return None;
        }
        if t_s == tn {
            return Some(pn);
        }
        // The first sample at or after t (the samples are in time order).
        let (mut lo, mut hi) = (0, self.len - 1);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if self.get(mid).0 < t_s { lo = mid + 1 } else { hi = mid }
        }
        let (tb, pb) = self.get(lo);
        if lo == 0 || tb == t_s {
            return Some(pb);
        }
        let (ta, pa) = self.get(lo - 1);
        Some(pa.lerp(pb, (t_s - ta) / (tb - ta)))
    }
}

/// Whether a track moves over the ground or stands still (a pole, a
/// parked cart), as the tracker tells it from the wearer's walking speed
/// (`WalkingSpeed` in the systems crate). `Unknown` while the walking speed
/// or the track's velocity is not known well enough, and for sources
/// without a tracker. Plain data, written with the state.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TrackMotion {
    /// Not told (yet).
    #[default]
    Unknown,
    /// It stands still: its apparent velocity is the wearer's own motion.
    Static,
    /// It moves over the ground.
    Moving,
}

impl TrackMotion {
    /// Its name in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Unknown => "unknown",
            Self::Static => "static",
            Self::Moving => "moving",
        }
    }
}

/// The wearer's heading in a frame that stays fixed over seconds (the sum
/// of the frame-to-frame yaw the tracker compensates, or a recording's own
/// heading), rad. Track histories are kept in that frame, so the wearer's
/// turns do not read as the objects' turns.
#[derive(bevy_ecs::resource::Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct EgoHeading(pub f64);

impl EgoHeading {
    /// `p` of the ego frame in the heading-fixed frame.
    pub fn to_fixed(self, p: DVec2) -> DVec2 {
        DVec2::from_angle(self.0).rotate(p)
    }

    /// `p` of the heading-fixed frame in the ego frame.
    pub fn to_ego(self, p: DVec2) -> DVec2 {
        DVec2::from_angle(-self.0).rotate(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn history_interpolates_within_its_span_and_forgets_the_oldest() {
        let mut h = MotionHistory::default();
        assert_eq!(h.at(0.0), None);
        for k in 0..100 {
            h.push(k as f64 * 0.125, DVec2::new(k as f64, 0.0));
        }
        assert_eq!(h.len(), HISTORY_LEN);
        // The oldest 36 are gone: samples 36..=99 remain.
        assert_eq!(h.at(4.4), None);
        assert_eq!(h.at(4.5), Some(DVec2::new(36.0, 0.0)));
        let mid = h.at(52.5 * 0.125).unwrap();
        assert!((mid.x - 52.5).abs() < 1e-9, "{mid}");
        assert_eq!(h.at(99.0 * 0.125), Some(DVec2::new(99.0, 0.0)));
        assert_eq!(h.at(12.5), None);
    }

    #[test]
    fn history_thins_fast_sources_and_restarts_on_a_clock_jump() {
        let mut h = MotionHistory::default();
        for k in 0..10 {
            h.push(k as f64 / 60.0, DVec2::splat(k as f64));
        }
        // 60 Hz keeps one sample in three (every 0.05 s).
        assert_eq!(h.len(), 4);
        h.push(0.01, DVec2::ONE);
        assert_eq!(h.len(), 1, "a clock running backwards starts anew");
        h.push(f64::NAN, DVec2::ONE);
        assert!(h.is_empty());
    }

    #[test]
    fn heading_frame_round_trips() {
        let h = EgoHeading(0.7);
        let p = DVec2::new(3.0, -1.0);
        assert!((h.to_ego(h.to_fixed(p)) - p).length() < 1e-12);
        // A world-fixed point seen after the wearer turns left by 0.2 rad.
        let seen = DVec2::from_angle(-0.2).rotate(p);
        assert!((EgoHeading(0.9).to_fixed(seen) - h.to_fixed(p)).length() < 1e-12);
    }
}
