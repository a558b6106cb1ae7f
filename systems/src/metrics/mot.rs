//! Tracking quality against the ground truth: CLEAR MOT (MOTA, ID switches)
//! and the identity scores (IDF1), computed the way `py-motmetrics` does so
//! that its numbers can be checked against ours (`scripts/check_mot.py`).
//!
//! Per frame: a truth object and a track match when they are at most
//! `gate_m` apart. Pairs matched in the previous frame and still in the
//! gate are kept; the rest are assigned by minimum total distance. A match
//! whose truth object was last matched to another track is an ID switch.
//! MOTA = 1 − (misses + false positives + switches) / truth detections.
//! IDF1 = 2·IDTP / (truth detections + track detections), IDTP from the
//! one-to-one mapping of truth ids to track ids that maximises the frames
//! in which they are in the gate together.
//!
//! Only what lies where the vest can see counts, truth objects and tracks
//! alike: within `fov_deg` of straight ahead and `range_m` of the wearer
//! (`[metrics] track_fov_deg`, `track_range_m`). Objects behind the wearer
//! would otherwise be misses that no tracker could avoid.

use std::collections::BTreeMap;

use glam::DVec2;
use serde::{Deserialize, Serialize};

use super::structure::{StructureAccumulator, StructureScores};
use crate::assign::{FORBIDDEN, SparseScratch, solve_sparse};
use crate::neighbours::NeighbourGrid;

/// Totals of one run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MotScores {
    /// Frames scored.
    pub frames: u64,
    /// Ground-truth objects over all frames.
    pub truth_detections: u64,
    /// Tracks over all frames.
    pub track_detections: u64,
    /// Track–object matches within the gate.
    pub matches: u64,
    /// Objects without a matched track.
    pub misses: u64,
    /// Tracks matched to no object.
    pub false_positives: u64,
    /// Matches whose track differs from the object's last one.
    pub id_switches: u64,
    /// Identity true positives (the ID measure's global matching).
    pub idtp: u64,
    /// 1 − (misses + false positives + id switches) / objects.
    #[serde(deserialize_with = "nan_if_null")]
    pub mota: f64,
    /// 2·IDTP / (objects + tracks).
    #[serde(deserialize_with = "nan_if_null")]
    pub idf1: f64,
    /// Static structure, scored on its own (neither counts above).
    #[serde(default)]
    pub structure: StructureScores,
    /// The matched tracks' motion classes against the truth's.
    #[serde(default)]
    pub motion: MotionScores,
}

/// Matched track-frames by the truth object's motion (rows: it stood still
/// or moved, where the source knows) and the track's class ([`TrackMotion`]).
///
/// [`TrackMotion`]: pedrisk_components::TrackMotion
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MotionScores {
    /// A still object's track classed static, moving, not classed.
    pub still: [u64; 3],
    /// A moving object's track classed static, moving, not classed.
    pub moving: [u64; 3],
}

impl MotionScores {
    /// Adds another run's counts.
    pub fn merge(&mut self, o: &MotionScores) {
        for k in 0..3 {
            self.still[k] += o.still[k];
            self.moving[k] += o.moving[k];
        }
    }

    /// Adds one matched pair.
    pub fn add(&mut self, truth_moving: bool, class: pedrisk_components::TrackMotion) {
        use pedrisk_components::TrackMotion;
        let k = match class {
            TrackMotion::Static => 0,
            TrackMotion::Moving => 1,
            TrackMotion::Unknown => 2,
        };
        if truth_moving { self.moving[k] += 1 } else { self.still[k] += 1 }
    }

    /// Of the classed track-frames of still objects, the share classed
    /// static; and of moving objects', the share classed moving (NaN
    /// without any).
    pub fn recalls(&self) -> (f64, f64) {
        let share = |hit: u64, other: u64| if hit + other > 0 { hit as f64 / (hit + other) as f64 } else { f64::NAN };
        (share(self.still[0], self.still[1]), share(self.moving[1], self.moving[0]))
    }
}

/// JSON has no NaN: serde_json writes a score of no objects as null, and
/// reading it back (a shard's summary) must give the NaN again.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl MotScores {
    /// Adds another run's counts (MOTA and IDF1 are then recomputed: the
    /// pooled scores of several runs are those of their summed counts).
    pub fn merge(&mut self, o: &MotScores) {
        self.frames += o.frames;
        self.truth_detections += o.truth_detections;
        self.track_detections += o.track_detections;
        self.matches += o.matches;
        self.misses += o.misses;
        self.false_positives += o.false_positives;
        self.id_switches += o.id_switches;
        self.idtp += o.idtp;
        self.structure.merge(&o.structure);
        self.motion.merge(&o.motion);
        self.set_ratios();
    }

    fn set_ratios(&mut self) {
        let n = self.truth_detections as f64;
        self.mota =
            if n > 0.0 { 1.0 - (self.misses + self.false_positives + self.id_switches) as f64 / n } else { f64::NAN };
        let d = (self.truth_detections + self.track_detections) as f64;
        self.idf1 = if d > 0.0 { 2.0 * self.idtp as f64 / d } else { f64::NAN };
    }
}

/// Accumulates [`MotScores`] frame by frame.
#[derive(bevy_ecs::resource::Resource, Clone, Debug, Default)]
pub struct MotAccumulator {
    /// Largest track–object distance that matches, m.
    pub gate_m: f64,
    s: MotScores,
    /// Last track each truth object was matched to.
    last_match: BTreeMap<u32, u32>,
    /// Matched pairs of the previous frame.
    prev: Vec<(u32, u32)>,
    /// Frames in which a truth id and a track id were in the gate together.
    together: BTreeMap<(u32, u32), u64>,
    truth_frames: BTreeMap<u32, u64>,
    track_frames: BTreeMap<u32, u64>,
    grid: NeighbourGrid,
    edges: Vec<(u32, u32, f64)>,
    scratch: SparseScratch,
    rows: Vec<Option<usize>>,
    /// This frame's tracks as (id, index), sorted: the continuation's lookup.
    track_index: Vec<(u32, usize)>,
    free_o: Vec<usize>,
    free_h: Vec<usize>,
    truth_used: Vec<bool>,
    track_used: Vec<bool>,
    now: Vec<(u32, u32)>,
    /// Static structure's own scores.
    pub structure: StructureAccumulator,
}

impl MotAccumulator {
    /// An empty accumulator matching within `gate_m`.
    pub fn new(gate_m: f64) -> Self {
        Self { gate_m, ..Self::default() }
    }

    /// The last frame's matched (truth id, track id) pairs, by truth id.
    pub fn matched(&self) -> &[(u32, u32)] {
        &self.prev
    }

    /// Adds one matched pair's motion classes (see [`MotionScores`]).
    pub fn add_motion(&mut self, truth_moving: bool, class: pedrisk_components::TrackMotion) {
        self.s.motion.add(truth_moving, class);
    }

    /// Adds one frame: truth objects and tracks as (id, ground position).
    pub fn update(&mut self, truth: &[(u32, DVec2)], tracks: &[(u32, DVec2)]) {
        let gate = self.gate_m;
        let (n, m) = (truth.len(), tracks.len());
        self.s.frames += 1;
        self.s.truth_detections += n as u64;
        self.s.track_detections += m as u64;
        // Pairs in the gate, through a grid over the tracks: a crowd costs
        // about n log n, not n × m.
        self.grid.build(tracks.iter().map(|t| t.1), gate);
        for (o, po) in truth {
            *self.truth_frames.entry(*o).or_default() += 1;
            let together = &mut self.together;
            self.grid.for_each_candidate(*po, gate, |j| {
                let (h, ph) = tracks[j];
                if po.distance(ph) <= gate {
                    *together.entry((*o, h)).or_default() += 1;
                }
            });
        }
        for (h, _) in tracks {
            *self.track_frames.entry(*h).or_default() += 1;
        }
        self.truth_used.clear();
        self.truth_used.resize(n, false);
        self.track_used.clear();
        self.track_used.resize(m, false);
        self.now.clear();
        self.track_index.clear();
        self.track_index.extend(tracks.iter().enumerate().map(|(j, (h, _))| (*h, j)));
        self.track_index.sort_unstable();
        // `prev` is sorted by truth id (below): looked up by binary search.
        // Continue last frame's pairs that are still in the gate.
        for (i, (o, po)) in truth.iter().enumerate() {
            let k = self.prev.partition_point(|p| p.0 < *o);
            let Some(&(po_id, h)) = self.prev.get(k) else { continue };
            if po_id != *o {
                continue;
            }
            // The first track of that id, as a scan in order would find.
            let at = self.track_index.partition_point(|(id, _)| *id < h);
            if let Some(&(id, j)) = self.track_index.get(at)
                && id == h
                && po.distance(tracks[j].1) <= gate
                && !self.track_used[j]
            {
                self.truth_used[i] = true;
                self.track_used[j] = true;
                self.now.push((*o, h));
            }
        }
        // The rest by minimum total distance.
        self.free_o.clear();
        self.free_o.extend((0..n).filter(|i| !self.truth_used[*i]));
        self.free_h.clear();
        self.free_h.extend((0..m).filter(|j| !self.track_used[*j]));
        let free_h = &self.free_h;
        self.grid.build(free_h.iter().map(|&j| tracks[j].1), gate);
        self.edges.clear();
        for (r, &i) in self.free_o.iter().enumerate() {
            let po = truth[i].1;
            let edges = &mut self.edges;
            self.grid.for_each_candidate(po, gate, |c| {
                let d = po.distance(tracks[free_h[c]].1);
                if d <= gate {
                    edges.push((r as u32, c as u32, d));
                }
            });
        }
        solve_sparse(self.free_o.len(), self.free_h.len(), &self.edges, FORBIDDEN, &mut self.scratch, &mut self.rows);
        for (r, c) in self.rows.iter().enumerate() {
            let Some(c) = *c else { continue };
            let (o, h) = (truth[self.free_o[r]].0, tracks[self.free_h[c]].0);
            if self.last_match.get(&o).is_some_and(|last| *last != h) {
                self.s.id_switches += 1;
            }
            self.truth_used[self.free_o[r]] = true;
            self.track_used[self.free_h[c]] = true;
            self.now.push((o, h));
        }
        for &(o, h) in &self.now {
            self.last_match.insert(o, h);
        }
        self.s.matches += self.now.len() as u64;
        self.s.misses += self.truth_used.iter().filter(|u| !**u).count() as u64;
        self.s.false_positives += self.track_used.iter().filter(|u| !**u).count() as u64;
        std::mem::swap(&mut self.prev, &mut self.now);
        // Sorted by truth id, stably: with duplicate ids the first pair
        // found wins, as the linear search it replaces did.
        self.prev.sort_by_key(|p| p.0);
    }

    /// The totals so far, with MOTA and IDF1.
    pub fn scores(&self) -> MotScores {
        let mut s = self.s.clone();
        let truth_ids: Vec<u32> = self.truth_frames.keys().copied().collect();
        let track_ids: Vec<u32> = self.track_frames.keys().copied().collect();
        let top = self.together.values().copied().max().unwrap_or(0) as f64;
        // Only pairs that were ever together can add to IDTP: the assignment
        // runs on those (a pair never together costs `top`, worth nothing).
        let edges: Vec<(u32, u32, f64)> = self
            .together
            .iter()
            .filter_map(|(&(o, h), &n)| {
                let r = truth_ids.binary_search(&o).ok()?;
                let c = track_ids.binary_search(&h).ok()?;
                Some((r as u32, c as u32, top - n as f64))
            })
            .collect();
        let mut rows = Vec::new();
        solve_sparse(truth_ids.len(), track_ids.len(), &edges, top, &mut SparseScratch::default(), &mut rows);
        s.idtp = rows
            .iter()
            .enumerate()
            .filter_map(|(r, c)| c.map(|c| self.together.get(&(truth_ids[r], track_ids[c])).copied().unwrap_or(0)))
            .sum();
        s.set_ratios();
        s.structure = self.structure.scores();
        s
    }
}

/// Whether a truth object at `p` is one the vest can see.
pub fn in_coverage(p: DVec2, fov_deg: f64, range_m: f64) -> bool {
    p.length() <= range_m && p.y.atan2(p.x).abs().to_degrees() <= fov_deg / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64) -> DVec2 {
        DVec2::new(x, y)
    }

    #[test]
    fn perfect_tracking_scores_one() {
        let mut acc = MotAccumulator::new(1.0);
        for f in 0..10 {
            let x = f as f64 * 0.1;
            acc.update(&[(1, p(x, 0.0)), (2, p(x, 3.0))], &[(7, p(x + 0.1, 0.0)), (8, p(x, 3.1))]);
        }
        let s = acc.scores();
        assert_eq!((s.misses, s.false_positives, s.id_switches, s.matches), (0, 0, 0, 20));
        assert_eq!(s.mota, 1.0);
        assert_eq!(s.idf1, 1.0);
    }

    #[test]
    fn counts_misses_false_positives_and_switches() {
        let mut acc = MotAccumulator::new(1.0);
        // Frame 1: object 1 tracked by 7; a false track 9 far away.
        acc.update(&[(1, p(0.0, 0.0))], &[(7, p(0.0, 0.0)), (9, p(5.0, 5.0))]);
        // Frame 2: the track is lost (a miss).
        acc.update(&[(1, p(0.1, 0.0))], &[]);
        // Frame 3: a new track 8 picks it up: a switch.
        acc.update(&[(1, p(0.2, 0.0))], &[(8, p(0.2, 0.0))]);
        // Frame 4: 8 and 7 both near; the previous pair (1, 8) is kept.
        acc.update(&[(1, p(0.3, 0.0))], &[(7, p(0.3, 0.0)), (8, p(0.9, 0.0))]);
        let s = acc.scores();
        assert_eq!(s.truth_detections, 4);
        assert_eq!(s.track_detections, 5);
        assert_eq!(s.misses, 1);
        assert_eq!(s.false_positives, 2);
        assert_eq!(s.id_switches, 1);
        assert!((s.mota - (1.0 - 4.0 / 4.0)).abs() < 1e-12);
        // Best mapping 1 → 8 (frames 3 and 4 in the gate) vs 1 → 7 (1 and 4): tie at 2.
        assert_eq!(s.idtp, 2);
        assert!((s.idf1 - 4.0 / 9.0).abs() < 1e-12);
    }

    #[test]
    fn coverage_is_the_front_sector() {
        assert!(in_coverage(p(3.0, 0.0), 170.0, 8.0));
        assert!(!in_coverage(p(-3.0, 0.0), 170.0, 8.0));
        assert!(!in_coverage(p(9.0, 0.0), 170.0, 8.0));
        assert!(in_coverage(p(0.1, 1.0), 170.0, 8.0));
    }
}
