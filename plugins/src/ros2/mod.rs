//! ROS 2 messages in CDR, as rosbag2 MCAP files carry them.

pub mod cdr;
pub mod decode;
pub mod imu_unite;
pub mod msgs;
#[cfg(test)]
mod proptests;
pub mod tf_tree;
