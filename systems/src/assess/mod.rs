//! The Assess stage: one system per method, each writing its own
//! per-track assessment component.

pub mod distance;
pub mod risk;
pub mod ttc;

use bevy_ecs::prelude::*;
use pedrisk_components::{
    Assessment, DistanceAssessment, DistanceParams, ObjectState, RiskAssessment, RiskParams, StateCovariance,
    TtcAssessment, TtcParams,
};

pub use risk::RiskScratch;

/// The Assess stage's distance baseline, per track.
pub fn assess_distance(params: Res<DistanceParams>, mut tracks: Query<(&ObjectState, &mut DistanceAssessment)>) {
    for (state, mut out) in &mut tracks {
        out.0 = distance::assess(&params, state);
    }
}

/// The Assess stage's time-to-contact baseline, per track.
pub fn assess_ttc(params: Res<TtcParams>, mut tracks: Query<(&ObjectState, &mut TtcAssessment)>) {
    for (state, mut out) in &mut tracks {
        out.0 = ttc::assess(&params, state);
    }
}

/// The risk model couples all objects through one survival function, so the
/// states are gathered first (into reused scratch), assessed together, and
/// written back in the same query order.
pub fn assess_risk(
    params: Res<RiskParams>,
    mut scratch: ResMut<RiskScratch>,
    mut tracks: Query<(&ObjectState, &StateCovariance, &mut RiskAssessment)>,
) {
    let scratch = &mut *scratch;
    scratch.states.clear();
    scratch.states.extend(tracks.iter().map(|(s, _, _)| *s));
    scratch.covariances.clear();
    scratch.covariances.extend(tracks.iter().map(|(_, c, _)| c.0));
    risk::assess_all(&params, scratch);
    for ((_, _, mut out), &r) in tracks.iter_mut().zip(scratch.risks.iter()) {
        out.0 = Assessment { warn: r >= params.threshold, value: r };
    }
}

/// The three assessments of one track, for stages that read them all.
#[derive(bevy_ecs::query::QueryData)]
pub struct TrackAssessments {
    /// The risk model's assessment.
    pub risk: &'static RiskAssessment,
    /// The TTC baseline's assessment.
    pub ttc: &'static TtcAssessment,
    /// The distance baseline's assessment.
    pub distance: &'static DistanceAssessment,
}

impl TrackAssessmentsItem<'_, '_> {
    /// The assessment of method `m`.
    pub fn get(&self, m: pedrisk_components::Method) -> Assessment {
        use pedrisk_components::{Method, MethodAssessment};
        match m {
            Method::Risk => self.risk.assessment(),
            Method::Ttc => self.ttc.assessment(),
            Method::Distance => self.distance.assessment(),
        }
    }
}
