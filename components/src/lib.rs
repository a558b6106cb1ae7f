//! Plain-data components, resources and messages of the pedrisk engine.
//!
//! Nothing here does I/O or holds an algorithm: stages in `pedrisk-systems`
//! read and write these types, sources and sinks in `pedrisk-plugins` fill
//! and drain them. Units are SI; positions and velocities of tracked objects
//! live in the 2D ego frame (x forward along the wearer's heading, y left,
//! origin at the wearer), relative to the wearer, as the device sees them.

/// Per-track method assessments (distance, TTC, risk) and the `Method` enum.
pub mod assess;
pub mod cue;
pub mod device;
/// The frame clock and the end of a stream.
pub mod frame;
/// One row per parameter: key, kind, range, doc, search range.
pub mod param_table;
pub mod params;
pub mod perception;
/// Tracked objects: their id and 2D state.
pub mod track;
/// Ground truth, the ideal warning's parameters and the warning scores.
pub mod truth;
/// Warnings per track, hysteresis counters, the output variant and the most relevant object.
pub mod warn;

pub use assess::{Assessment, DistanceAssessment, Method, MethodAssessment, RiskAssessment, TtcAssessment};
pub use cue::{CueCommand, CueKind, CueMode, CueProfile};
pub use frame::{FrameClock, StreamEnd};
pub use params::{
    CollisionTerm, DistanceParams, HysteresisCounts, HysteresisParams, ParamError, PathPredictor, RiskParams,
    StepSampling, TtcParams, Uncertainty,
};
pub use track::{
    EgoHeading, HISTORY_LEN, MotionHistory, ObjectState, PosVelCovariance, STRUCTURE_ID_BASE, StateCovariance, TrackId,
    TrackMotion,
};
pub use truth::{Confusion, GroundTruthFrame, MetricParams, StructureLine, TruthObject, WarningScores};
pub use warn::{FilteredVariant, HysteresisCounter, MostRelevant, Variant, Warning};
