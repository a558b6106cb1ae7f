//! The ideal warning W_i (BRIEF §3): from full ground-truth trajectories,
//! warn from `lead_s` before an object enters the `bubble_m` bubble until it
//! is farther than `release_m`. Each entry starts its own episode; the
//! warning is the union of the episodes.

use pedrisk_components::MetricParams;

/// `distance[f]` is the object's distance at frame f, or `None` where it is
/// not present. Returns W_i per frame (false where absent). The distance is
/// measured to the object's reported position (centre of a moving object,
/// nearest footprint point of a static one).
pub fn ideal_warning(distance: &[Option<f64>], fps: f64, params: &MetricParams) -> Vec<bool> {
    let n = distance.len();
    let lead = (params.lead_s * fps).round() as usize;
    let mut w = vec![false; n];
    let mut prev_outside = true; // "e is the first frame" counts as an entry.
    for e in 0..n {
        let Some(d) = distance[e] else {
            prev_outside = true;
            continue;
        };
        let entry = d <= params.bubble_m && prev_outside;
        prev_outside = d > params.bubble_m;
        if !entry {
            continue;
        }
        for (f, wf) in w.iter_mut().enumerate().take(e).skip(e.saturating_sub(lead)) {
            if distance[f].is_some() {
                *wf = true;
            }
        }
        // From the entry until (not including) the first frame after it that
        // is beyond the release distance, or the end of the object's track.
        for f in e..n {
            match distance[f] {
                Some(d) if d <= params.release_m => w[f] = true,
                _ => break,
            }
        }
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    const FPS: f64 = 15.0;

    fn straight(x0: f64, vx: f64, y: f64, frames: usize) -> Vec<Option<f64>> {
        (0..frames).map(|f| Some((x0 + vx * f as f64 / FPS).hypot(y))).collect()
    }

    #[test]
    fn head_on_walker_warned_from_4m_until_past_2m() {
        // 1 m/s from 6 m, straight through the wearer.
        let d = straight(6.0, -1.0, 0.0, 200);
        let w = ideal_warning(&d, FPS, &MetricParams::default());
        let first = w.iter().position(|&x| x).unwrap();
        let last = w.iter().rposition(|&x| x).unwrap();
        let x = |f: usize| 6.0 - f as f64 / FPS;
        assert!((x(first) - 4.0).abs() < 1e-9, "first warned at {}", x(first));
        assert!((x(last) + 2.0).abs() < 1e-9, "last warned at {}", x(last));
        assert!(w[first..=last].iter().all(|&x| x));
        assert!(x(last + 1) < -2.0);
    }

    #[test]
    fn pass_at_1_5m_is_never_warned() {
        let d = straight(8.0, -1.2, 1.5, 200);
        assert!(!ideal_warning(&d, FPS, &MetricParams::default()).iter().any(|&x| x));
    }

    #[test]
    fn re_entry_after_leaving_2m_starts_a_new_episode() {
        // In at 0.5 m, out to 3 m, back in: two separate warned blocks.
        let mut d = vec![Some(0.5); 10];
        d.extend(vec![Some(3.0); 60]);
        d.extend(vec![Some(0.8); 10]);
        let w = ideal_warning(&d, FPS, &MetricParams::default());
        assert!(w[..10].iter().all(|&x| x));
        // Second entry at frame 70; lead of 45 frames reaches back to 25.
        assert!(!w[10..25].iter().any(|&x| x));
        assert!(w[25..80].iter().all(|&x| x));
    }

    #[test]
    fn first_seen_inside_the_bubble_is_warned_from_its_first_frame() {
        let mut d = vec![None; 5];
        d.extend(vec![Some(0.9); 5]);
        let w = ideal_warning(&d, FPS, &MetricParams::default());
        assert_eq!(w, [vec![false; 5], vec![true; 5]].concat());
    }

    #[test]
    fn lead_is_clipped_at_the_start_and_skips_absent_frames() {
        let d = vec![Some(5.0), None, Some(3.0), Some(0.9)];
        let w = ideal_warning(&d, FPS, &MetricParams::default());
        assert_eq!(w, vec![true, false, true, true]);
    }

    #[test]
    fn dwelling_between_1_and_2m_keeps_warning() {
        let mut d = vec![Some(0.9); 3];
        d.extend(vec![Some(1.9); 20]);
        d.push(Some(2.1));
        d.push(Some(1.5));
        let w = ideal_warning(&d, FPS, &MetricParams::default());
        assert!(w[..23].iter().all(|&x| x));
        assert!(!w[23] && !w[24]);
    }
}
