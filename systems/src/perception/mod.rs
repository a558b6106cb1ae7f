//! Perception: deprojection and fusion of the depth images into one cloud,
//! the ground plane with point classification, clustering, and the stage
//! systems ([`stage`]) that run them with the IMU attitude and the tracker.

pub mod cluster;
pub mod fusion;
pub mod ground;
pub mod stage;
pub mod structure;
