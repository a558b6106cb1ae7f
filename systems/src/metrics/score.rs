//! Per-frame scoring of warnings against the ideal warning. Tracks are
//! attributed to ground-truth objects by minimum-cost assignment of
//! positions with a gate; a warning on a track that matches no object is a
//! false positive, and an object no track matches was not warned.

use glam::DVec2;
use pedrisk_components::{Confusion, Method, TruthObject, Variant, WarningScores};

use crate::assign::{FORBIDDEN, SparseScratch, solve_sparse};
use crate::neighbours::NeighbourGrid;

/// What scoring needs of one track in one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrackSample {
    /// Position in the 2D ego frame, m.
    pub p: DVec2,
    /// Raw decision per method (`Method::index`).
    pub raw: [bool; 3],
    /// Filtered decision per method.
    pub filtered: [bool; 3],
}

/// The assignment's reused buffers.
#[derive(Clone, Debug, Default)]
pub struct ScoreScratch {
    grid: NeighbourGrid,
    edges: Vec<(u32, u32, f64)>,
    assign: SparseScratch,
    truth_to_track: Vec<Option<usize>>,
    track_matched: Vec<bool>,
}

/// Attributes tracks to truth objects; returns, per truth object, the index
/// of its track. Ties and order are resolved deterministically by the solver.
pub fn attribute<'a>(
    truth: &[TruthObject],
    tracks: &[TrackSample],
    gate_m: f64,
    s: &'a mut ScoreScratch,
) -> &'a [Option<usize>] {
    // Only pairs within the gate can match: found through a grid, and the
    // assignment solved per group of pairs that share objects or tracks, so
    // that a crowd costs about n log n rather than n³.
    s.grid.build(tracks.iter().map(|t| t.p), gate_m);
    s.edges.clear();
    for (i, o) in truth.iter().enumerate() {
        s.grid.for_each_candidate(o.p, gate_m, |j| {
            let d = o.p.distance(tracks[j].p);
            if d <= gate_m {
                s.edges.push((i as u32, j as u32, d));
            }
        });
    }
    solve_sparse(truth.len(), tracks.len(), &s.edges, FORBIDDEN, &mut s.assign, &mut s.truth_to_track);
    &s.truth_to_track
}

/// Adds one frame to `scores`; `filtered_variant` labels the filtered output.
pub fn score_frame(
    truth: &[TruthObject],
    tracks: &[TrackSample],
    gate_m: f64,
    filtered_variant: Variant,
    scratch: &mut ScoreScratch,
    scores: &mut WarningScores,
) {
    attribute(truth, tracks, gate_m, scratch);
    let s = scratch;
    s.track_matched.clear();
    s.track_matched.resize(tracks.len(), false);
    for (o, slot) in truth.iter().zip(s.truth_to_track.iter()) {
        let t = slot.map(|t| {
            s.track_matched[t] = true;
            &tracks[t]
        });
        for m in Method::ALL {
            let i = m.index();
            scores.get_mut(m, Variant::Plain).add(o.ideal, t.is_some_and(|t| t.raw[i]));
            scores.get_mut(m, filtered_variant).add(o.ideal, t.is_some_and(|t| t.filtered[i]));
        }
    }
    for (t, _) in tracks.iter().zip(s.track_matched.iter()).filter(|(_, matched)| !**matched) {
        for m in Method::ALL {
            let i = m.index();
            add_fp(scores.get_mut(m, Variant::Plain), t.raw[i]);
            add_fp(scores.get_mut(m, filtered_variant), t.filtered[i]);
        }
    }
    scores.frames += 1;
}

fn add_fp(c: &mut Confusion, warned: bool) {
    c.add(false, warned);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth(id: u32, x: f64, ideal: bool) -> TruthObject {
        TruthObject { id, p: DVec2::new(x, 0.0), ideal, structure: None, moving: None }
    }

    fn track(x: f64, warn: bool) -> TrackSample {
        TrackSample { p: DVec2::new(x, 0.0), raw: [warn; 3], filtered: [warn; 3] }
    }

    #[test]
    fn iou_arithmetic() {
        let mut c = Confusion::default();
        for (i, w) in [(true, true), (true, true), (true, false), (false, true), (false, false)] {
            c.add(i, w);
        }
        assert_eq!((c.tp, c.fp, c.fn_), (2, 1, 1));
        assert!((c.iou() - 0.5).abs() < 1e-15);
        assert_eq!(Confusion::default().iou(), 1.0);
    }

    #[test]
    fn unmatched_warning_is_fp_and_unmatched_ideal_is_fn() {
        let mut scores = WarningScores::default();
        let mut s = ScoreScratch::default();
        // Object 1 at 2 m wants a warning and gets one; object 2 at 5 m wants
        // one, its only nearby track is 1.5 m off (outside the gate); a
        // warning at 9 m matches nothing.
        let t = [truth(1, 2.0, true), truth(2, 5.0, true)];
        let k = [track(2.2, true), track(6.5, false), track(9.0, true)];
        score_frame(&t, &k, 1.0, Variant::Hysteresis, &mut s, &mut scores);
        let c = scores.get(Method::Risk, Variant::Plain);
        assert_eq!((c.tp, c.fp, c.fn_), (1, 1, 1));
        assert_eq!(scores.get(Method::Ttc, Variant::Hysteresis), c);
        assert_eq!(scores.get(Method::Ttc, Variant::Jpdaf), Confusion::default());
        assert_eq!(scores.frames, 1);
    }

    #[test]
    fn assignment_is_one_to_one_and_minimum_cost() {
        let mut s = ScoreScratch::default();
        let t = [truth(1, 0.0, false), truth(2, 0.9, false)];
        // Greedy nearest would give both objects the track at 0.5.
        let k = [track(0.5, false), track(1.3, false)];
        assert_eq!(attribute(&t, &k, 1.0, &mut s), &[Some(0), Some(1)]);
    }

    /// The reliability issue's defect 10: a crowd once cost a dense
    /// assignment over every object and track (2 000 × 2 000 here, O(n³)
    /// per frame). Now only gated groups are solved densely, and the answer
    /// still pairs every object with its own track.
    #[test]
    fn a_spread_crowd_is_matched_in_small_groups() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let truth: Vec<TruthObject> = (0..2000)
            .map(|i| TruthObject {
                id: i,
                p: DVec2::new(rng.random_range(-100.0..100.0), rng.random_range(-100.0..100.0)),
                ideal: false,
                structure: None,
                moving: None,
            })
            .collect();
        let tracks: Vec<TrackSample> =
            truth.iter().map(|o| TrackSample { p: o.p + DVec2::new(0.05, -0.03), ..TrackSample::default() }).collect();
        let mut s = ScoreScratch::default();
        let matched = attribute(&truth, &tracks, 1.0, &mut s).to_vec();
        assert!(matched.iter().enumerate().all(|(i, m)| *m == Some(i)));
        let (r, c) = s.assign.largest_solved();
        assert!(r * c <= 36, "largest dense problem {r} × {c}");
    }
}
