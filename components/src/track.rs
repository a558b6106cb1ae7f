use bevy_ecs::component::Component;
use glam::DVec2;

/// The id a track carries in the object states s = [id, px, py, vx, vy].
/// Stable for as long as the source (ground truth or a tracker) keeps it.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TrackId(pub u32);

/// One object's state in the 2D ego frame, relative to the wearer:
/// `p` in m, `v` in m/s (apparent motion, including the wearer's own).
///
/// Spawning it brings the per-method assessments and the warning state
/// along, so sources only spawn `(TrackId, ObjectState)`.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
#[require(crate::DistanceAssessment, crate::TtcAssessment, crate::RiskAssessment, crate::Warning)]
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
