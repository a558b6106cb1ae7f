use bevy_ecs::component::Component;
use serde::{Deserialize, Serialize};

/// The three collision-evaluation methods of the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The probabilistic collision-risk model.
    Risk,
    /// Time to contact (closest encounter).
    Ttc,
    /// Distance within a forward field of view.
    Distance,
}

impl Method {
    /// In the order of the paper's Table I.
    pub const ALL: [Method; 3] = [Method::Risk, Method::Ttc, Method::Distance];

    /// The method's name in files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Risk => "risk",
            Method::Ttc => "ttc",
            Method::Distance => "distance",
        }
    }

    /// The method's position in per-method arrays.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The method named `s` (as `as_str` writes it).
    pub fn parse(s: &str) -> Option<Method> {
        Self::ALL.into_iter().find(|m| m.as_str() == s)
    }
}

/// One method's raw (pre-hysteresis) decision for one track in one frame.
/// `value` is the method's own score: distance in m, time to closest
/// encounter in s, or the risk R_i (dimensionless, in [0, 1]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Assessment {
    /// Whether the method warns this frame (before hysteresis).
    pub warn: bool,
    /// The method's score: distance m, time s, or risk probability.
    pub value: f64,
}

/// Implemented by the per-method assessment components so that stages can
/// be written once for all three.
pub trait MethodAssessment: Component + Copy {
    /// The method this component belongs to.
    const METHOD: Method;
    /// The assessment as plain data.
    fn assessment(&self) -> Assessment;
}

macro_rules! method_component {
    ($(#[$doc:meta])* $name:ident, $method:expr) => {
        $(#[$doc])*
        #[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
        pub struct $name(pub Assessment);

        impl MethodAssessment for $name {
            const METHOD: Method = $method;
            fn assessment(&self) -> Assessment {
                self.0
            }
        }
    };
}

method_component!(
    /// Distance baseline: warn within `threshold_m` inside the forward field of view.
    DistanceAssessment,
    Method::Distance
);
method_component!(
    /// Time and distance of closest encounter (TTCE / DCE).
    TtcAssessment,
    Method::Ttc
);
method_component!(
    /// The survival-analysis risk model.
    RiskAssessment,
    Method::Risk
);
