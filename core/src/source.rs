//! Frame sources: one trait, one generic plugin.
//!
//! A source is a resource that, once per schedule step, writes the next
//! frame's depth images and IMU samples (and, where it has them, the
//! ground truth) into the pipeline's buffers, and says when its stream has
//! ended. The simulator, rosbag2 replays, the RealSense cameras and the
//! host API are sources; each implements [`FrameSource`] and is added with
//! [`FrameSourcePlugin`], so that the ingest system, its buffers and its
//! place in the schedule are written once.

use std::marker::PhantomData;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::component::Mutable;
use bevy_ecs::prelude::*;
use pedrisk_components::perception::{DepthFrames, ImuSamples};
use pedrisk_components::{FrameClock, GroundTruthFrame, StreamEnd};
use pedrisk_systems::PedriskSet;

/// The pipeline's per-frame input buffers, lent to a source for one step.
/// They are reused from frame to frame: a source overwrites them in place.
pub struct SensorFrame<'w> {
    /// One depth image per camera (`present` false where a camera gave none).
    pub frames: &'w mut DepthFrames,
    /// The IMU samples since the last frame.
    pub imu: &'w mut ImuSamples,
    /// The frame's index, sensor time and period.
    pub clock: &'w mut FrameClock,
    /// Set to true with the last frame (or when the stream fails).
    pub end: &'w mut StreamEnd,
    /// The objects' true states, for scoring (left empty by sources without truth).
    pub truth: &'w mut GroundTruthFrame,
}

/// A source of depth and IMU frames, stepped once per schedule run.
pub trait FrameSource: Resource<Mutability = Mutable> {
    /// Writes the next frame into `frame`.
    fn next_frame(&mut self, frame: SensorFrame<'_>);
}

/// Adds source `S` (inserted by the caller as a resource) to the Ingest set.
pub struct FrameSourcePlugin<S>(PhantomData<fn() -> S>);

impl<S> Default for FrameSourcePlugin<S> {
    fn default() -> Self {
        Self(PhantomData)
    }
}

impl<S: FrameSource> Plugin for FrameSourcePlugin<S> {
    fn build(&self, app: &mut App) {
        app.init_resource::<DepthFrames>().init_resource::<ImuSamples>();
        app.add_systems(Update, ingest_frame::<S>.in_set(PedriskSet::Ingest));
    }
}

/// The Ingest system of source `S`.
pub fn ingest_frame<S: FrameSource>(
    mut source: ResMut<S>,
    mut frames: ResMut<DepthFrames>,
    mut imu: ResMut<ImuSamples>,
    mut clock: ResMut<FrameClock>,
    mut end: ResMut<StreamEnd>,
    mut truth: ResMut<GroundTruthFrame>,
) {
    source.next_frame(SensorFrame {
        frames: &mut frames,
        imu: &mut imu,
        clock: &mut clock,
        end: &mut end,
        truth: &mut truth,
    });
}
