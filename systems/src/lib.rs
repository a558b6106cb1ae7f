//! The pedrisk stages.
//!
//! Each stage is a module of plain functions over plain data (testable
//! without a `World`) plus the thin bevy_ecs systems that read components
//! and call them. [`CorePlugin`] puts the systems into the [`PedriskSet`]s,
//! chained in data-flow order; sources and sinks (in `pedrisk-plugins`) add
//! their own systems to the first and last sets.

pub mod assess;
pub mod assign;
pub mod cue;
pub mod hysteresis;
pub mod imu;
pub mod jpda;
pub mod metrics;
pub mod murty;
pub mod neighbours;
pub mod perception;
pub mod pf;
pub mod predict;
pub mod timing;
pub mod track;
pub mod track_store;
pub mod walking_speed;
pub mod warn;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use pedrisk_components::{
    CueCommand, CueProfile, DistanceParams, EgoHeading, FilteredVariant, FrameClock, GroundTruthFrame,
    HysteresisParams, MetricParams, MostRelevant, RiskParams, StreamEnd, TtcParams, WarningScores,
};

/// The stages of one frame, in data-flow order (ARCHITECTURE.md).
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PedriskSet {
    /// Sources bring in depth frames, IMU samples or object states.
    Ingest,
    /// Three clouds into one ego-frame cloud.
    Fuse,
    /// Ground, holes and objects.
    Segment,
    /// Object points into clusters.
    Cluster,
    /// Clusters into tracks with states.
    Track,
    /// Optional particle filter + JPDA over the tracks.
    Stabilise,
    /// Distance, TTC and risk per track.
    Assess,
    /// Hysteresis and the most relevant object.
    Warn,
    /// Audio cue commands.
    Cue,
    /// Metrics against ground truth, where there is ground truth.
    Score,
    /// Recorders and writers.
    Sink,
}

impl PedriskSet {
    /// Every stage, in schedule order.
    pub const ORDER: [PedriskSet; 11] = [
        PedriskSet::Ingest,
        PedriskSet::Fuse,
        PedriskSet::Segment,
        PedriskSet::Cluster,
        PedriskSet::Track,
        PedriskSet::Stabilise,
        PedriskSet::Assess,
        PedriskSet::Warn,
        PedriskSet::Cue,
        PedriskSet::Score,
        PedriskSet::Sink,
    ];

    /// The stage's name in reports and benches.
    pub fn name(self) -> &'static str {
        match self {
            PedriskSet::Ingest => "ingest",
            PedriskSet::Fuse => "fuse",
            PedriskSet::Segment => "segment",
            PedriskSet::Cluster => "cluster",
            PedriskSet::Track => "track",
            PedriskSet::Stabilise => "stabilise",
            PedriskSet::Assess => "assess",
            PedriskSet::Warn => "warn",
            PedriskSet::Cue => "cue",
            PedriskSet::Score => "score",
            PedriskSet::Sink => "sink",
        }
    }
}

/// The stages with the parameters they run with. Parameters are inserted
/// as resources by the host (the engine inserts them from `pedrisk.toml`);
/// missing ones get their defaults.
#[derive(Default)]
pub struct CorePlugin;

impl Plugin for CorePlugin {
    fn build(&self, app: &mut App) {
        // Stages run in data-flow order, with a timing boundary between every two.
        let n = PedriskSet::ORDER.len();
        for (i, stage) in PedriskSet::ORDER.into_iter().enumerate() {
            app.configure_sets(Update, stage.after(timing::StageBoundary(i)).before(timing::StageBoundary(i + 1)));
        }
        for i in 0..=n {
            app.add_systems(Update, timing::boundary_system(i).in_set(timing::StageBoundary(i)));
        }
        app.init_resource::<timing::StageTiming>();
        app.init_resource::<FrameClock>()
            .init_resource::<StreamEnd>()
            .init_resource::<DistanceParams>()
            .init_resource::<TtcParams>()
            .init_resource::<RiskParams>()
            .init_resource::<HysteresisParams>()
            .init_resource::<MetricParams>()
            .init_resource::<FilteredVariant>()
            .init_resource::<MostRelevant>()
            .init_resource::<warn::CueMethod>()
            .init_resource::<CueProfile>()
            .init_resource::<CueCommand>()
            .init_resource::<assess::RiskScratch>()
            .init_resource::<EgoHeading>()
            .init_resource::<GroundTruthFrame>()
            .init_resource::<WarningScores>()
            .init_resource::<metrics::MetricsScratch>();
        app.add_systems(
            Update,
            (assess::assess_distance, assess::assess_ttc, (assess::record_histories, assess::assess_risk).chain())
                .in_set(PedriskSet::Assess),
        );
        app.add_systems(
            Update,
            (hysteresis::apply_hysteresis, warn::select_most_relevant).chain().in_set(PedriskSet::Warn),
        );
        app.add_systems(Update, cue::issue_cues.in_set(PedriskSet::Cue));
        app.init_resource::<metrics::MotAccumulator>();
        app.add_systems(Update, (metrics::score_warnings, metrics::score_tracks).in_set(PedriskSet::Score));
    }
}
