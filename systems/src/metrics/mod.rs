//! Metrics: the ideal warning, track attribution and IoU scoring.

pub mod ideal;
pub mod score;

use bevy_ecs::prelude::*;
use pedrisk_components::{FilteredVariant, GroundTruthFrame, MetricParams, ObjectState, Warning, WarningScores};

pub use ideal::ideal_warning;
pub use score::{ScoreScratch, TrackSample, attribute, score_frame};

/// Buffers of the metrics stage, reused between frames.
#[derive(Resource, Default)]
pub struct MetricsScratch {
    pub samples: Vec<TrackSample>,
    pub score: ScoreScratch,
}

/// Scores this frame's warnings against the ground truth, when the source
/// has ground truth.
pub fn score_warnings(
    truth: Res<GroundTruthFrame>,
    params: Res<MetricParams>,
    variant: Res<FilteredVariant>,
    mut scratch: ResMut<MetricsScratch>,
    mut scores: ResMut<WarningScores>,
    tracks: Query<(&ObjectState, &Warning)>,
) {
    if !truth.available {
        return;
    }
    let scratch = &mut *scratch;
    scratch.samples.clear();
    scratch.samples.extend(tracks.iter().map(|(st, w)| TrackSample {
        p: st.p,
        raw: w.raw,
        filtered: [w.hysteresis[0].on, w.hysteresis[1].on, w.hysteresis[2].on],
    }));
    score_frame(&truth.objects, &scratch.samples, params.match_gate_m, variant.0, &mut scratch.score, &mut scores);
}
