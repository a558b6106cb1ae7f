use bevy_ecs::{component::Component, entity::Entity, resource::Resource};
use serde::{Deserialize, Serialize};

use crate::assess::Method;

/// Which block of Table I a warning belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// The method's raw decision.
    Plain,
    /// Hysteresis over the raw decision.
    Hysteresis,
    /// Hysteresis on tracks stabilised by the particle filter + JPDA.
    Jpdaf,
}

impl Variant {
    /// Every variant, in table order.
    pub const ALL: [Variant; 3] = [Variant::Plain, Variant::Hysteresis, Variant::Jpdaf];

    /// The variant's name in files.
    pub fn as_str(self) -> &'static str {
        match self {
            Variant::Plain => "plain",
            Variant::Hysteresis => "hysteresis",
            Variant::Jpdaf => "jpdaf",
        }
    }

    /// The variant named `s` (as `as_str` writes it).
    pub fn parse(s: &str) -> Option<Variant> {
        Self::ALL.into_iter().find(|v| v.as_str() == s)
    }
}

/// Hysteresis state of one method on one track: the warning switches on
/// after `n_on` consecutive raw detections and off after `n_off` consecutive
/// clear frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HysteresisCounter {
    /// Whether the filtered warning is on.
    pub on: bool,
    /// Consecutive raw frames disagreeing with `on` so far.
    pub run: u32,
    /// Whether its object has come within `hysteresis.entry_m` since the
    /// warning went on.
    pub entered: bool,
}

/// The warning state of one track, per method (indexed by `Method::index`).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct Warning {
    /// Each method's warning this frame, before hysteresis.
    pub raw: [bool; 3],
    /// Each method's hysteresis state.
    pub hysteresis: [HysteresisCounter; 3],
}

impl Warning {
    /// Method `m`'s warning before hysteresis.
    pub fn raw(&self, m: Method) -> bool {
        self.raw[m.index()]
    }

    /// Method `m`'s warning after hysteresis.
    pub fn filtered(&self, m: Method) -> bool {
        self.hysteresis[m.index()].on
    }

    /// The warning the wearer gets from method `m` in a run whose output
    /// variant is `variant`: raw for plain, after hysteresis otherwise.
    pub fn given(&self, m: Method, variant: Variant) -> bool {
        if variant == Variant::Plain { self.raw(m) } else { self.filtered(m) }
    }
}

/// The object the cue stage should announce: the warned track of highest
/// risk (by the method chosen for cues), if any.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct MostRelevant {
    /// The track (entity and id), if any is warned.
    pub track: Option<(Entity, u32)>,
    /// The method whose warning chose it.
    pub method: Option<Method>,
    /// Its direction in the ego frame, rad (positive to the left).
    pub azimuth_rad: f64,
    /// Its distance, m.
    pub distance_m: f64,
    /// The choosing method's value (risk, TTC s or distance m).
    pub value: f64,
}

/// The variant label of this run's filtered (hysteresis) output:
/// `Hysteresis` on the tracker's own tracks, `Jpdaf` when the tracks were
/// stabilised by the particle filter + JPDA.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct FilteredVariant(pub Variant);

impl Default for FilteredVariant {
    fn default() -> Self {
        Self(Variant::Hysteresis)
    }
}
