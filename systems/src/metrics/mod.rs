//! Metrics: the ideal warning, track attribution and IoU scoring.

pub mod ideal;
pub mod mot;
pub mod score;
pub mod structure;

use bevy_ecs::prelude::*;
use glam::DVec2;
use pedrisk_components::{
    FilteredVariant, GroundTruthFrame, MetricParams, ObjectState, TrackId, Warning, WarningScores,
};

pub use mot::{MotAccumulator, MotScores, MotionScores};
pub use structure::{STRUCTURE_GATE_M, StructureScores};

pub use ideal::ideal_warning;
pub use score::{ScoreScratch, TrackSample, attribute, score_frame};

/// Buffers of the metrics stage, reused between frames.
#[derive(Resource, Default)]
pub struct MetricsScratch {
    /// This frame's tracks, gathered for scoring.
    pub samples: Vec<TrackSample>,
    /// The assignment's buffers.
    pub score: ScoreScratch,
    truth: Vec<(u32, DVec2)>,
    tracks: Vec<(u32, DVec2)>,
    structure_truth: Vec<(u32, pedrisk_components::StructureLine)>,
    structure_tracks: Vec<(u32, DVec2)>,
    /// This frame's truth motion and track classes by id, sorted.
    truth_moving: Vec<(u32, bool)>,
    track_motion: Vec<(u32, pedrisk_components::TrackMotion)>,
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

/// Adds this frame's tracks to the tracking scores, when the source has
/// ground truth.
pub fn score_tracks(
    truth: Res<GroundTruthFrame>,
    params: Res<MetricParams>,
    clock: Res<pedrisk_components::FrameClock>,
    mut scratch: ResMut<MetricsScratch>,
    mut acc: ResMut<MotAccumulator>,
    tracks: Query<(&TrackId, &ObjectState, &pedrisk_components::TrackMotion)>,
) {
    if !truth.available {
        return;
    }
    let s = &mut *scratch;
    acc.gate_m = params.match_gate_m;
    // Structure (walls, kerbs) is neither a truth object nor a track here:
    // it has its own table.
    s.truth.clear();
    s.truth.extend(
        truth
            .objects
            .iter()
            .filter(|o| o.structure.is_none())
            .filter(|o| mot::in_coverage(o.p, params.track_fov_deg, params.track_range_m))
            .map(|o| (o.id, o.p)),
    );
    s.tracks.clear();
    s.tracks.extend(
        tracks
            .iter()
            .filter(|(id, ..)| !id.is_structure())
            .filter(|(_, st, _)| mot::in_coverage(st.p, params.track_fov_deg, params.track_range_m))
            .map(|(id, st, _)| (id.0, st.p)),
    );
    // Query order is not an input to the scores, but sort for reproducible ties.
    s.tracks.sort_unstable_by_key(|t| t.0);
    acc.update(&s.truth, &s.tracks);
    // The matched pairs' motion, where the truth knows it.
    s.truth_moving.clear();
    s.truth_moving.extend(truth.objects.iter().filter_map(|o| o.moving.map(|m| (o.id, m))));
    s.truth_moving.sort_unstable_by_key(|t| t.0);
    s.track_motion.clear();
    s.track_motion.extend(tracks.iter().map(|(id, _, m)| (id.0, *m)));
    s.track_motion.sort_unstable_by_key(|t| t.0);
    for i in 0..acc.matched().len() {
        let (o, h) = acc.matched()[i];
        let moving = s.truth_moving.binary_search_by_key(&o, |t| t.0).ok().map(|k| s.truth_moving[k].1);
        let class = s.track_motion.binary_search_by_key(&h, |t| t.0).ok().map(|k| s.track_motion[k].1);
        if let (Some(moving), Some(class)) = (moving, class) {
            acc.add_motion(moving, class);
        }
    }
    s.structure_truth.clear();
    s.structure_truth.extend(truth.objects.iter().filter_map(|o| o.structure.map(|l| (o.id, l))));
    s.structure_tracks.clear();
    s.structure_tracks.extend(tracks.iter().filter(|(id, ..)| id.is_structure()).map(|(id, st, _)| (id.0, st.p)));
    s.structure_tracks.sort_unstable_by_key(|t| t.0);
    acc.structure.update(
        &s.structure_truth,
        &s.structure_tracks,
        clock.dt_s,
        params.track_fov_deg,
        params.track_range_m,
        structure::STRUCTURE_GATE_M,
    );
}
