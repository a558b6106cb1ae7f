use bevy_ecs::resource::Resource;
use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::param_table::{Param, ParamTable};
use crate::real_param;

use crate::{assess::Method, warn::Variant};

/// One ground-truth object in the current frame, in the 2D ego frame, with
/// its ideal warning W_i (computed beforehand from the full trajectory).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthObject {
    /// The object's id in the scene or trajectory file.
    pub id: u32,
    /// Position in the 2D ego frame, m.
    pub p: DVec2,
    /// Whether the ideal warning is on for this object this frame.
    pub ideal: bool,
    /// Where the object is static structure (a wall, a long kerb): its
    /// footprint as a line. Structure is scored in its own table, not as a
    /// tracked object (`StructureScores`).
    pub structure: Option<StructureLine>,
    /// Whether it moves over the ground this frame (faster than 0.2 m/s),
    /// where the source knows it: scored against the tracks' [`TrackMotion`]
    /// (`MotionScores`).
    ///
    /// [`TrackMotion`]: crate::TrackMotion
    pub moving: Option<bool>,
}

/// The footprint of a long static obstacle in the 2D ego frame: its centre
/// line from `a` to `b` and half its width.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StructureLine {
    /// One end of the centre line, m.
    pub a: DVec2,
    /// The other end, m.
    pub b: DVec2,
    /// Half the footprint's width across the line, m.
    pub half_width: f64,
}

impl StructureLine {
    /// The footprint's point nearest `q` on its centre line.
    pub fn closest_on_line(&self, q: DVec2) -> DVec2 {
        let ab = self.b - self.a;
        let len2 = ab.length_squared();
        let u = if len2 > 0.0 { ((q - self.a).dot(ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
        self.a + ab * u
    }

    /// Distance from `q` to the footprint, m (0 inside it).
    pub fn distance(&self, q: DVec2) -> f64 {
        ((q - self.closest_on_line(q)).length() - self.half_width).max(0.0)
    }
}

/// Ground truth of the current frame, where the source has it.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct GroundTruthFrame {
    /// Whether the source has ground truth for this frame.
    pub available: bool,
    /// The objects of this frame.
    pub objects: Vec<TruthObject>,
}

/// Definition of the ideal warning and of track attribution (BRIEF §3,
/// ARCHITECTURE "Files a run writes").
#[derive(Resource, Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MetricParams {
    /// The safety bubble: entering it is a potential collision, m.
    pub bubble_m: f64,
    /// The warning stays on until the object is farther than this, m.
    pub release_m: f64,
    /// The warning starts this long before the entry, s.
    pub lead_s: f64,
    /// Tracks farther than this from every ground-truth object match none, m.
    pub match_gate_m: f64,
    /// Tracking scores (MOTA, IDF1) count truth objects within this angle
    /// of straight ahead, degrees (the rig's 170°)...
    pub track_fov_deg: f64,
    /// ...and this range, m (perception's farthest depth).
    pub track_range_m: f64,
}

impl Default for MetricParams {
    fn default() -> Self {
        Self { bubble_m: 1.0, release_m: 2.0, lead_s: 3.0, match_gate_m: 1.0, track_fov_deg: 170.0, track_range_m: 8.0 }
    }
}

impl ParamTable for MetricParams {
    /// `[metrics]`, one row per parameter.
    #[rustfmt::skip]
    const PARAMS: &'static [Param<Self>] = &[
        real_param!("metrics.bubble_m", "ideal warning: the safety bubble radius, m", bubble_m).above(0.0).max(100.0).unit("m"),
        real_param!("metrics.release_m", "ideal warning: on until the object is farther than this, m", release_m).min_param("bubble_m", |p| p.bubble_m).max(100.0).unit("m"),
        real_param!("metrics.lead_s", "ideal warning: starts this long before the bubble is entered, s", lead_s).min(0.0).max(60.0).unit("s"),
        real_param!("metrics.match_gate_m", "tracks farther than this from every ground-truth object match none, m", match_gate_m).above(0.0).max(100.0).unit("m"),
        real_param!("metrics.track_fov_deg", "MOTA / IDF1 count truth objects within this angle of straight ahead, degrees", track_fov_deg).above(0.0).max(360.0).unit("degrees"),
        real_param!("metrics.track_range_m", "...and within this range, m", track_range_m).above(0.0).max(1000.0).unit("m"),
    ];
}

/// TP / FP / FN counts over frames × objects (true negatives are ignored).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Confusion {
    /// True positives: warned while the ideal warning is on.
    pub tp: u64,
    /// False positives: warned while it is off (or on no object).
    pub fp: u64,
    #[serde(rename = "fn")]
    /// False negatives: the ideal warning on, no warning.
    pub fn_: u64,
}

impl Confusion {
    /// Counts one object-frame.
    pub fn add(&mut self, ideal: bool, warned: bool) {
        match (ideal, warned) {
            (true, true) => self.tp += 1,
            (false, true) => self.fp += 1,
            (true, false) => self.fn_ += 1,
            (false, false) => {}
        }
    }

    /// Adds another run's counts.
    pub fn merge(&mut self, other: &Confusion) {
        self.tp += other.tp;
        self.fp += other.fp;
        self.fn_ += other.fn_;
    }

    /// IoU = TP / (TP + FP + FN); 1 when there is nothing to warn about and
    /// nothing was warned (an empty union is a perfect match).
    pub fn iou(&self) -> f64 {
        let union = self.tp + self.fp + self.fn_;
        if union == 0 { 1.0 } else { self.tp as f64 / union as f64 }
    }
}

/// Warning scores of a run, per method and variant, accumulated per frame.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct WarningScores {
    /// Counts by method and variant (`Method::index`, `Variant` order).
    pub counts: [[Confusion; 3]; 3],
    /// Frames scored.
    pub frames: u64,
}

impl WarningScores {
    /// The counts of method `m` in variant `v`.
    pub fn get(&self, m: Method, v: Variant) -> Confusion {
        self.counts[m.index()][v as usize]
    }

    /// The counts of method `m` in variant `v`, to add to.
    pub fn get_mut(&mut self, m: Method, v: Variant) -> &mut Confusion {
        &mut self.counts[m.index()][v as usize]
    }

    /// Adds another run's scores.
    pub fn merge(&mut self, other: &WarningScores) {
        for (a, b) in self.counts.iter_mut().flatten().zip(other.counts.iter().flatten()) {
            a.merge(b);
        }
        self.frames += other.frames;
    }
}
