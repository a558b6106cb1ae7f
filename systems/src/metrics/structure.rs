//! Static structure scored as structure: how often a wall or kerb in view
//! has a structure track on it, and how many structure tracks are on none.
//!
//! Per frame, a truth structure is *in view* when any point of its centre
//! line (sampled every 0.1 m) lies in the vest's coverage (`[metrics]`
//! track_fov_deg, track_range_m); it is *recalled* when a structure track
//! (id ≥ `STRUCTURE_ID_BASE`) lies within `gate_m` of its footprint. Structure tracks count within `range_m` at any angle: a
//! segment's track is at its point nearest the wearer, which is often
//! beside the wearer (outside the 170°) while the segment itself is in
//! view. A structure track in range is a *false detection* when it
//! is farther than `gate_m` from every truth structure; a structure track
//! is a *false segment* when more than half of its frames in range are
//! false detections. False segments are reported per minute of scored
//! frames. MOTA and IDF1 count neither (the truth structure is not a truth
//! object there, the structure tracks are not tracks).

use std::collections::BTreeMap;

use glam::DVec2;
use pedrisk_components::StructureLine;
use serde::{Deserialize, Serialize};

use super::mot::in_coverage;

/// A structure track this far from a truth structure's footprint is on it, m.
pub const STRUCTURE_GATE_M: f64 = 0.3;

/// Totals of one run (or several, merged).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StructureScores {
    /// Frames × truth structures in view.
    pub truth_in_view: u64,
    /// Of those, with a structure track on the footprint.
    pub recalled: u64,
    /// Frames × structure tracks in range.
    pub segment_detections: u64,
    /// Of those, on no truth structure.
    pub false_detections: u64,
    /// Distinct structure tracks seen in range.
    pub segment_tracks: u64,
    /// Of those, false in more than half of their frames.
    pub false_segments: u64,
    /// Duration of the scored frames, s.
    pub seconds: f64,
    /// The truth ids scored as structure, ascending (what
    /// `scripts/check_mot.py` leaves out of MOTA, as we do).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub truth_ids: Vec<u32>,
}

impl StructureScores {
    /// Adds another run's counts.
    pub fn merge(&mut self, o: &StructureScores) {
        self.truth_in_view += o.truth_in_view;
        self.recalled += o.recalled;
        self.segment_detections += o.segment_detections;
        self.false_detections += o.false_detections;
        self.segment_tracks += o.segment_tracks;
        self.false_segments += o.false_segments;
        self.seconds += o.seconds;
        self.truth_ids.extend_from_slice(&o.truth_ids);
        self.truth_ids.sort_unstable();
        self.truth_ids.dedup();
    }

    /// Recalled / in view (NaN with no structure in view).
    pub fn recall(&self) -> f64 {
        if self.truth_in_view == 0 { f64::NAN } else { self.recalled as f64 / self.truth_in_view as f64 }
    }

    /// False segments per minute of scored frames (NaN with no frames).
    pub fn false_per_min(&self) -> f64 {
        if self.seconds > 0.0 { self.false_segments as f64 / (self.seconds / 60.0) } else { f64::NAN }
    }
}

/// Accumulates [`StructureScores`] frame by frame.
#[derive(Clone, Debug, Default)]
pub struct StructureAccumulator {
    s: StructureScores,
    /// Per structure track: frames in range, false ones.
    per_track: BTreeMap<u32, (u64, u64)>,
    truth_ids: std::collections::BTreeSet<u32>,
}

impl StructureAccumulator {
    /// Adds one frame of `dt_s` seconds: the truth structures and the
    /// structure tracks (id, position).
    pub fn update(
        &mut self,
        truth: &[(u32, StructureLine)],
        tracks: &[(u32, DVec2)],
        dt_s: f64,
        fov_deg: f64,
        range_m: f64,
        gate_m: f64,
    ) {
        if dt_s.is_finite() && dt_s > 0.0 {
            self.s.seconds += dt_s;
        }
        let seen = |p: &DVec2| p.length() <= range_m;
        for (id, line) in truth {
            self.truth_ids.insert(*id);
            if !line_in_view(line, fov_deg, range_m) {
                continue;
            }
            self.s.truth_in_view += 1;
            if tracks.iter().filter(|(_, p)| seen(p)).any(|(_, p)| line.distance(*p) <= gate_m) {
                self.s.recalled += 1;
            }
        }
        for (id, p) in tracks.iter().filter(|(_, p)| seen(p)) {
            self.s.segment_detections += 1;
            let false_here = !truth.iter().any(|(_, l)| l.distance(*p) <= gate_m);
            let e = self.per_track.entry(*id).or_default();
            e.0 += 1;
            if false_here {
                self.s.false_detections += 1;
                e.1 += 1;
            }
        }
    }

    /// The totals so far.
    pub fn scores(&self) -> StructureScores {
        let mut s = self.s.clone();
        s.segment_tracks = self.per_track.len() as u64;
        s.false_segments = self.per_track.values().filter(|(n, f)| 2 * f > *n).count() as u64;
        s.truth_ids = self.truth_ids.iter().copied().collect();
        s
    }
}

/// Whether any point of the line (every 0.1 m, ends included) is in coverage.
fn line_in_view(line: &StructureLine, fov_deg: f64, range_m: f64) -> bool {
    let len = (line.b - line.a).length();
    // Bounded: a line longer than the coverage's diameter is sampled no
    // finer than 2 000 points.
    let n = ((len / 0.1).ceil() as usize).clamp(1, 2000);
    (0..=n).any(|k| in_coverage(line.a + (line.b - line.a) * (k as f64 / n as f64), fov_deg, range_m))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wall_with_one_track_on_it_is_recalled_and_a_stray_track_is_false() {
        let wall = StructureLine { a: DVec2::new(-3.0, 0.6), b: DVec2::new(20.0, 0.6), half_width: 0.0 };
        let mut acc = StructureAccumulator::default();
        for _ in 0..10 {
            acc.update(
                &[(60, wall)],
                &[(1_000_000_001, DVec2::new(1.0, 0.7)), (1_000_000_002, DVec2::new(4.0, -2.0))],
                0.1,
                170.0,
                8.0,
                0.3,
            );
        }
        // A wall entirely behind is not in view.
        let behind = StructureLine { a: DVec2::new(-5.0, 1.0), b: DVec2::new(-2.0, 1.0), half_width: 0.0 };
        acc.update(&[(61, behind)], &[], 0.1, 170.0, 8.0, 0.3);
        let s = acc.scores();
        assert_eq!((s.truth_in_view, s.recalled), (10, 10));
        assert_eq!((s.segment_detections, s.false_detections), (20, 10));
        assert_eq!((s.segment_tracks, s.false_segments), (2, 1));
        assert!((s.false_per_min() - 1.0 / (1.1 / 60.0)).abs() < 1e-9);
        assert_eq!(s.recall(), 1.0);
        assert_eq!(s.truth_ids, vec![60, 61]);
    }
}
