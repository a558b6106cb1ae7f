//! Plain data describing the physical device: the `[realsense]` section.

use serde::{Deserialize, Serialize};

/// The `[realsense]` section of `pedrisk.toml`: which cameras make up the
/// vest (their poses are `sim.rig.cameras`, the same vest simulated or real).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RealSenseConfig {
    /// Serial number of each camera, in the order of `sim.rig.cameras`.
    pub serials: Vec<String>,
    /// Depth stream size as the sensor delivers it (landscape), px.
    pub width: u32,
    /// Depth stream height, pixels (before the portrait roll).
    pub height: u32,
    /// Depth stream frame rate, Hz.
    pub fps: u32,
    /// Roll of the sensor about its optical axis on the vest, degrees:
    /// 90 or −90 for a portrait mount, 0 for landscape.
    pub portrait_roll_deg: f32,
    /// How long a camera may deliver nothing before it counts as lost, s.
    pub lost_after_s: f32,
}

impl Default for RealSenseConfig {
    fn default() -> Self {
        Self { serials: Vec::new(), width: 848, height: 480, fps: 15, portrait_roll_deg: 90.0, lost_after_s: 1.0 }
    }
}

impl RealSenseConfig {
    /// Rejects stream settings the cameras cannot run; the error names the key.
    pub fn validate(&self) -> Result<(), crate::ParamError> {
        let ok = (16..=4096).contains(&self.width)
            && (16..=4096).contains(&self.height)
            && (1..=300).contains(&self.fps)
            && self.portrait_roll_deg.is_finite()
            && self.lost_after_s.is_finite()
            && self.lost_after_s > 0.0
            && self.lost_after_s <= 60.0;
        if ok {
            Ok(())
        } else {
            Err(crate::ParamError::new(
                "realsense.fps",
                "realsense.fps: width and height must be in 16..=4096, fps in 1..=300, lost_after_s in (0, 60]",
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_bounds() {
        assert!(RealSenseConfig::default().validate().is_ok());
        assert!(RealSenseConfig { fps: 0, ..Default::default() }.validate().is_err());
        assert!(RealSenseConfig { lost_after_s: f32::NAN, ..Default::default() }.validate().is_err());
    }
}
