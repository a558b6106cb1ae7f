//! Scenes: the TOML scene format, the built-in catalogue, and real
//! pedestrian trajectories, sampled at 15 Hz into ego-frame ground truth
//! ([`Episode`]). The sensor simulator will render these scenes too.
#![allow(
    missing_docs,
    reason = "not every public item is documented yet; pedrisk-core, the firmware API, is (the lint is on there)"
)]

pub mod catalogue;
pub mod episode;
pub mod generate;
pub mod input;
pub mod path;
#[cfg(test)]
mod proptests;
pub mod scene;
pub mod sim;
pub mod trajectories;

pub use episode::{EgoFrame, EgoFromWorld, EgoObject, Episode};
pub use scene::{DEVICE_FPS, ObjectKind, Obstacle, ObstacleShape, Scene, SceneError, SceneObject};
pub use trajectories::{TrackSegment, TrajectorySet};
