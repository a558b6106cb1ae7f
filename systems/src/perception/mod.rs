//! Perception building blocks (issue 4, in progress): deprojection and
//! fusion of the depth images into one ego-frame cloud, and the ground plane
//! with point classification. Plain functions over plain data; the stage
//! systems that run them each frame come with the tracker.

pub mod cluster;
pub mod fusion;
pub mod ground;
