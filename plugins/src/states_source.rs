//! Object states recorded from a run and played back: what the assessment
//! stage received (track ids and states) and the ground truth it was scored
//! against, frame by frame. Tuning the methods (`pedrisk optimize`) and the
//! parameter analyses replay these instead of running perception again for
//! every candidate: the methods' parameters change nothing upstream of
//! Assess, so a replay scores exactly as the original run would have.
//!
//! [`StatesRecorder`] captures in the Sink stage; [`StatesSource`] feeds
//! Ingest, spawning and despawning track entities in the same order as the
//! truth and perception sources do, so that hysteresis counters and track
//! attribution see the same entities.

use std::collections::BTreeMap;
use std::sync::Arc;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use pedrisk_components::{
    FrameClock, GroundTruthFrame, ObjectState, PosVelCovariance, StateCovariance, TrackId, TruthObject,
};
use pedrisk_core::{ReportedStates, StateSource, StateSourcePlugin, StateStep};
use pedrisk_systems::PedriskSet;

/// One frame as Assess and Score saw it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StatesFrame {
    pub clock: FrameClock,
    pub truth_available: bool,
    pub truth: Vec<TruthObject>,
    /// By ascending track id.
    pub tracks: Vec<(u32, ObjectState)>,
    /// The tracks' covariances where known, by ascending track id.
    pub covariances: Vec<(u32, PosVelCovariance)>,
}

/// Captures every frame of a run (add with [`StatesRecorderPlugin`]).
#[derive(Resource, Default)]
pub struct StatesRecorder {
    pub frames: Vec<StatesFrame>,
}

pub struct StatesRecorderPlugin;

impl Plugin for StatesRecorderPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<StatesRecorder>();
        app.add_systems(Update, record_states.in_set(PedriskSet::Sink));
    }
}

pub fn record_states(
    mut rec: ResMut<StatesRecorder>,
    clock: Res<FrameClock>,
    truth: Res<GroundTruthFrame>,
    tracks: Query<(&TrackId, &ObjectState, &StateCovariance)>,
) {
    let mut t: Vec<(u32, ObjectState)> = tracks.iter().map(|(id, s, _)| (id.0, *s)).collect();
    t.sort_unstable_by_key(|(id, _)| *id);
    let mut covariances: Vec<(u32, PosVelCovariance)> =
        tracks.iter().filter_map(|(id, _, c)| c.0.map(|c| (id.0, c))).collect();
    covariances.sort_unstable_by_key(|(id, _)| *id);
    rec.frames.push(StatesFrame {
        clock: *clock,
        truth_available: truth.available,
        truth: truth.objects.clone(),
        tracks: t,
        covariances,
    });
}

/// Plays recorded frames back into the engine.
#[derive(Resource)]
pub struct StatesSource {
    frames: Arc<Vec<StatesFrame>>,
    next: usize,
    entities: BTreeMap<u32, Entity>,
}

impl StatesSource {
    pub fn new(frames: Arc<Vec<StatesFrame>>) -> Self {
        Self { frames, next: 0, entities: BTreeMap::new() }
    }
}

/// Recorded states as the pipeline's source.
pub type StatesSourcePlugin = StateSourcePlugin<StatesSource>;

impl StateSource for StatesSource {
    fn advance(&mut self, step: StateStep<'_>) -> bool {
        let Some(frame) = self.frames.get(self.next) else {
            step.end.0 = true;
            return false;
        };
        self.next += 1;
        step.end.0 = self.next >= self.frames.len();
        *step.clock = frame.clock;
        step.truth.available = frame.truth_available;
        step.truth.objects.clone_from(&frame.truth);
        true
    }

    fn reported(&mut self) -> ReportedStates<'_> {
        // `advance` moved past the frame it played.
        let frame = self.next.checked_sub(1).and_then(|f| self.frames.get(f));
        ReportedStates {
            states: frame.map_or(&[][..], |f| &f.tracks[..]),
            covariances: frame.map_or(&[][..], |f| &f.covariances[..]),
            entities: &mut self.entities,
        }
    }
}
