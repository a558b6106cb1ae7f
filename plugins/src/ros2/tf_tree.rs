//! `/tf_static` as a tree, the way tf2 reads it: every transform is
//! `parent_from_child` with the parent from the message header, messages
//! arrive in any order (a later one for the same child replaces it), and a
//! camera's pose is the chain from the base frame down to its optical frame,
//! composed. realsense-ros publishes `<cam>_link → <cam>_depth_frame →
//! <cam>_depth_optical_frame`, with the mount `base_link → <cam>_link` from
//! the robot description; the simulator publishes `base_link → <cam>_depth_optical_frame`
//! directly.

use std::collections::BTreeMap;

use glam::{DQuat, DVec3};

use super::msgs::Transform;

/// Longest chain followed before it is taken for a loop.
const MAX_DEPTH: usize = 64;

/// Why a frame's pose could not be resolved.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TfError {
    /// The chain from the frame upwards ends before the base frame.
    #[error(
        "no transform from {base} to {frame}: the chain {chain} ends at {top}, which has no parent in /tf_static (missing link {base} → … → {top}?)"
    )]
    Broken {
        /// The base frame asked for.
        base: String,
        /// The frame whose pose was asked for.
        frame: String,
        /// The frames walked, `frame → … → top`.
        chain: String,
        /// The last frame reached.
        top: String,
    },
    /// The parents loop.
    #[error("/tf_static: the parents of {frame} loop ({chain})")]
    Cycle {
        /// The frame whose pose was asked for.
        frame: String,
        /// The frames walked.
        chain: String,
    },
}

/// Static transforms by child frame: (parent, parent_from_child).
#[derive(Clone, Debug, Default)]
pub struct TfTree {
    links: BTreeMap<String, (String, Transform)>,
}

impl TfTree {
    /// Adds one transform of a `/tf_static` message.
    pub fn insert(&mut self, parent: String, child: String, parent_from_child: Transform) {
        self.links.insert(child, (parent, parent_from_child));
    }

    /// Whether no transform was read.
    pub fn is_empty(&self) -> bool {
        self.links.is_empty()
    }

    /// Frames that are some transform's parent and no transform's child.
    pub fn roots(&self) -> Vec<String> {
        let mut roots: Vec<String> =
            self.links.values().map(|(p, _)| p.clone()).filter(|p| !self.links.contains_key(p)).collect();
        roots.sort();
        roots.dedup();
        roots
    }

    /// The children of `parent`, with `parent_from_child`, by name.
    pub fn children<'a>(&'a self, parent: &'a str) -> impl Iterator<Item = (&'a str, &'a Transform)> + 'a {
        self.links.iter().filter(move |(_, (p, _))| p == parent).map(|(c, (_, t))| (c.as_str(), t))
    }

    /// Whether `frame` is the child of some transform.
    pub fn contains(&self, frame: &str) -> bool {
        self.links.contains_key(frame)
    }

    /// `base_from_frame`: the chain from `frame` up to `base`, composed. A
    /// frame that is a direct child of `base` gets its transform as it was
    /// read (no arithmetic), so single-link recordings replay bit for bit.
    pub fn resolve(&self, base: &str, frame: &str) -> Result<Transform, TfError> {
        if frame == base {
            return Ok(Transform { translation: [0.0; 3], rotation: [0.0, 0.0, 0.0, 1.0] });
        }
        let mut chain = vec![frame.to_string()];
        let mut links = Vec::new();
        let mut at = frame;
        loop {
            let Some((parent, t)) = self.links.get(at) else {
                return Err(TfError::Broken {
                    base: base.to_string(),
                    frame: frame.to_string(),
                    chain: chain.join(" → "),
                    top: at.to_string(),
                });
            };
            links.push(t);
            chain.push(parent.clone());
            if parent == base {
                break;
            }
            if links.len() > MAX_DEPTH || chain[..chain.len() - 1].contains(parent) {
                return Err(TfError::Cycle { frame: frame.to_string(), chain: chain.join(" → ") });
            }
            at = parent;
        }
        if let [only] = links[..] {
            return Ok(*only);
        }
        // base_from_frame = base_from_a · a_from_b · … · x_from_frame, built
        // from the frame's own link upwards.
        let (mut rot, mut trans) = (DQuat::IDENTITY, DVec3::ZERO);
        for t in &links {
            let [x, y, z, w] = t.rotation;
            let (r, p) = (DQuat::from_xyzw(x, y, z, w).normalize(), DVec3::from_array(t.translation));
            // parent_from_frame = parent_from_child · child_from_frame.
            trans = p + r * trans;
            rot = r * rot;
        }
        Ok(Transform { translation: trans.to_array(), rotation: rot.to_array() })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    fn t(translation: [f64; 3], rotation: DQuat) -> Transform {
        Transform { translation, rotation: rotation.to_array() }
    }

    /// A realsense-ros chain, read in the wrong order, with the mount from a
    /// robot description: the composed pose maps points as the three steps do.
    #[test]
    fn a_realsense_ros_chain_composes_in_any_order() {
        let mount =
            t([0.1, 0.2, 1.3], DQuat::from_rotation_z(0.6) * DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2));
        let link_to_depth = t([0.0, 0.015, 0.0], DQuat::IDENTITY);
        let optical = t([0.0, 0.0, 0.0], DQuat::from_xyzw(-0.5, 0.5, -0.5, 0.5));
        let mut tree = TfTree::default();
        tree.insert("left_depth_frame".into(), "left_depth_optical_frame".into(), optical);
        tree.insert("base_link".into(), "left_link".into(), mount);
        tree.insert("left_link".into(), "left_depth_frame".into(), link_to_depth);
        let pose = tree.resolve("base_link", "left_depth_optical_frame").unwrap();
        let apply = |t: &Transform, p: DVec3| {
            let [x, y, z, w] = t.rotation;
            DQuat::from_xyzw(x, y, z, w) * p + DVec3::from_array(t.translation)
        };
        for p in [DVec3::new(0.0, 0.0, 2.0), DVec3::new(0.3, -0.2, 1.0)] {
            let by_steps = apply(&mount, apply(&link_to_depth, apply(&optical, p)));
            assert!((apply(&pose, p) - by_steps).length() < 1e-12, "{p}");
        }
        // A direct child comes back exactly as read.
        assert_eq!(tree.resolve("base_link", "left_link").unwrap(), mount);
        assert_eq!(tree.resolve("left_link", "left_depth_frame").unwrap(), link_to_depth);
    }

    #[test]
    fn a_broken_chain_names_the_missing_link_and_a_loop_is_caught() {
        let mut tree = TfTree::default();
        tree.insert("left_link".into(), "left_depth_frame".into(), t([0.0; 3], DQuat::IDENTITY));
        tree.insert("left_depth_frame".into(), "left_depth_optical_frame".into(), t([0.0; 3], DQuat::IDENTITY));
        let e = tree.resolve("base_link", "left_depth_optical_frame").unwrap_err().to_string();
        assert!(e.contains("left_depth_optical_frame → left_depth_frame → left_link"), "{e}");
        assert!(e.contains("ends at left_link") && e.contains("base_link"), "{e}");
        tree.insert("left_depth_optical_frame".into(), "left_link".into(), t([0.0; 3], DQuat::IDENTITY));
        let e = tree.resolve("base_link", "left_depth_frame").unwrap_err();
        assert!(matches!(e, TfError::Cycle { .. }), "{e}");
    }
}
