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
#[require(crate::DistanceAssessment, crate::TtcAssessment, crate::RiskAssessment, crate::Warning, StateCovariance)]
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
