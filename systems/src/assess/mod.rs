//! The Assess stage: one system per method, each writing its own
//! per-track assessment component.

pub mod distance;
pub mod risk;
pub mod ttc;

use bevy_ecs::prelude::*;
use glam::DVec2;
use pedrisk_components::{
    Assessment, DistanceAssessment, DistanceParams, EgoHeading, FrameClock, MotionHistory, ObjectState, PathPredictor,
    RiskAssessment, RiskParams, StateCovariance, TrackId, TtcAssessment, TtcParams,
};

use crate::predict::{LearnedPredictor, Neighbour, OBSERVED, STEP_S, bent_path, constant_turn};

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

/// Records every track's position in the heading-fixed frame, for the
/// non-linear predictors (nothing to do for the linear one).
pub fn record_histories(
    params: Res<RiskParams>,
    clock: Res<FrameClock>,
    heading: Res<EgoHeading>,
    mut tracks: Query<(&ObjectState, &mut MotionHistory)>,
) {
    if params.predictor == PathPredictor::Linear {
        return;
    }
    let t = clock.t_s();
    for (state, mut history) in &mut tracks {
        history.push(t, heading.to_fixed(state.p));
    }
}

/// The observed window of a track for the predictors: its positions
/// 2.8, 2.4, …, 0.4 s ago from its history and now, in the ego frame;
/// `None` while the history is shorter.
fn observed_window(history: &MotionHistory, heading: EgoHeading, t: f64, now: DVec2) -> Option<[DVec2; OBSERVED]> {
    let mut obs = [now; OBSERVED];
    for (k, o) in obs.iter_mut().enumerate().take(OBSERVED - 1) {
        *o = heading.to_ego(history.at(t - (OBSERVED - 1 - k) as f64 * STEP_S)?);
    }
    Some(obs)
}

/// Analysis only, never on a device: each object's true future path, by
/// track id (sorted), for a source that knows the future (experiment 1 on
/// true states, `evaluate --oracle-paths`). While this resource exists the
/// risk model follows these paths instead of its predictor's, which bounds
/// what any predictor could gain; objects without an entry stay linear.
#[derive(Resource, Clone, Debug, Default)]
pub struct OraclePaths(pub Vec<(u32, risk::PredictedPath)>);

impl OraclePaths {
    fn get(&self, id: u32) -> Option<risk::PredictedPath> {
        self.0.binary_search_by_key(&id, |(i, _)| *i).ok().map(|k| self.0[k].1)
    }
}

/// The risk model couples all objects through one survival function, so the
/// states are gathered first (into reused scratch), assessed together, and
/// written back in the same query order. With a non-linear predictor each
/// object track with 2.8 s of history gets its predicted path (structure
/// tracks stay linear: their nearest point slides along the wall). A
/// learned model with neighbours reads the other object tracks and the
/// wearer (at the origin, still: the states are relative) as its
/// neighbours, so an object is predicted to give way as walkers do.
#[allow(clippy::type_complexity, reason = "a system's query is what it reads and writes")]
pub fn assess_risk(
    params: Res<RiskParams>,
    clock: Res<FrameClock>,
    heading: Res<EgoHeading>,
    learned: Option<Res<LearnedPredictor>>,
    oracle: Option<Res<OraclePaths>>,
    mut scratch: ResMut<RiskScratch>,
    mut tracks: Query<(&ObjectState, &StateCovariance, Option<&TrackId>, &MotionHistory, &mut RiskAssessment)>,
) {
    let scratch = &mut *scratch;
    scratch.states.clear();
    scratch.states.extend(tracks.iter().map(|(s, ..)| *s));
    scratch.covariances.clear();
    scratch.covariances.extend(tracks.iter().map(|(_, c, ..)| c.0));
    scratch.paths.clear();
    let model = learned.as_deref().map(|m| &m.0);
    let damping = params.turn_damping;
    if let Some(oracle) = oracle.as_deref() {
        scratch.paths.extend(tracks.iter().map(|(.., id, _, _)| id.and_then(|id| oracle.get(id.0))));
    } else if params.predictor != PathPredictor::Linear {
        let t = clock.t_s();
        let social = params.predictor == PathPredictor::Learned && model.is_some_and(|m| m.reads_neighbours());
        scratch.walkers.clear();
        if social {
            scratch.walkers.extend(tracks.iter().map(|(s, _, id, ..)| {
                if id.is_some_and(|id| id.is_structure()) {
                    Neighbour { p: DVec2::NAN, v: DVec2::NAN }
                } else {
                    Neighbour { p: s.p, v: s.v }
                }
            }));
        }
        let (walkers, others) = (&scratch.walkers, &mut scratch.others);
        scratch.paths.extend(tracks.iter().enumerate().map(|(i, (s, _, id, history, _))| {
            if id.is_some_and(|id| id.is_structure()) {
                return None;
            }
            let obs = observed_window(history, *heading, t, s.p)?;
            let pred = match params.predictor {
                PathPredictor::Linear => return None,
                PathPredictor::Turn => constant_turn(&obs, damping),
                PathPredictor::Learned => {
                    let m = model?;
                    others.clear();
                    if social {
                        others.extend(walkers.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, w)| *w));
                        // The wearer: the origin of the relative states, still.
                        others.push(Neighbour::default());
                    }
                    m.predict_among(&obs, others)
                }
            };
            Some(bent_path(&pred, &obs, s.p, s.v))
        }));
    }
    risk::assess_all(&params, scratch);
    for ((.., mut out), &r) in tracks.iter_mut().zip(scratch.risks.iter()) {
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
