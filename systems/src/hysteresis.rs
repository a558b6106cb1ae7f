//! Warning hysteresis (BRIEF §5) as its own stage over every method's raw
//! decision: N_on consecutive detections switch a warning on, N_off
//! consecutive clear frames switch it off. With a release distance
//! (`hysteresis.release_m`), a warning that is on also stays on while its
//! object is within that distance (with `hysteresis.entry_m`, only once
//! the object has come within the entry distance).

use bevy_ecs::prelude::*;
use pedrisk_components::{HysteresisCounter, HysteresisCounts, HysteresisParams, Method, ObjectState, Warning};

use crate::assess::TrackAssessments;

/// Advances one counter by one frame and returns the filtered decision.
/// Counts of 0 are treated as 1 (the decision follows the raw input).
pub fn step(counter: &mut HysteresisCounter, raw: bool, counts: HysteresisCounts) -> bool {
    if raw == counter.on {
        counter.run = 0;
    } else {
        counter.run += 1;
        let needed = if counter.on { counts.off_frames } else { counts.on_frames };
        if counter.run >= needed.max(1) {
            counter.on = raw;
            counter.run = 0;
        }
    }
    counter.on
}

/// The Warn stage's hysteresis: each method's raw warning through its
/// N_on / N_off counter. A warning that would switch off while its object
/// is within `release_m` stays on, one clear frame from off: once the
/// object is beyond, the next clear frame ends it (holding it by resetting
/// the count would add N_off frames beyond the release distance, where the
/// ideal warning has ended). With `entry_m`, only a warning whose object
/// has come that near since it went on is held.
pub fn apply_hysteresis(
    params: Res<HysteresisParams>,
    mut tracks: Query<(TrackAssessments, Option<&ObjectState>, &mut Warning)>,
) {
    for (a, state, mut w) in &mut tracks {
        // NaN positions are not within any distance.
        let d = state.map(|s| s.p.length());
        let within = params.release_m > 0.0 && d.is_some_and(|d| d <= params.release_m);
        let inside = d.is_some_and(|d| d <= params.entry_m);
        for m in Method::ALL {
            let raw = a.get(m).warn;
            w.raw[m.index()] = raw;
            let counter = &mut w.hysteresis[m.index()];
            let counts = params.for_method(m);
            let was_on = counter.on;
            step(counter, raw, counts);
            // A warning that starts this frame starts without an entry.
            counter.entered = (was_on && counter.entered) || ((was_on || counter.on) && inside);
            let held = params.entry_m <= 0.0 || counter.entered;
            if within && held && was_on && !counter.on {
                counter.on = true;
                counter.run = counts.off_frames.max(1) - 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(raw: &[u8], on: u32, off: u32) -> String {
        let mut c = HysteresisCounter::default();
        let counts = HysteresisCounts { on_frames: on, off_frames: off };
        raw.iter().map(|&r| if step(&mut c, r == b'1', counts) { '1' } else { '0' }).collect()
    }

    #[test]
    fn counts_consecutive_frames() {
        assert_eq!(run(b"0110111100000", 3, 2), "0000001110000");
        // A single clear frame is bridged by N_off = 2, two are not.
        assert_eq!(run(b"1110111001", 1, 2), "1111111101");
        // N_on = N_off = 1 is the raw decision.
        assert_eq!(run(b"0101101", 1, 1), "0101101");
        // A zero count behaves as one.
        assert_eq!(run(b"0101101", 0, 0), "0101101");
    }

    #[test]
    fn a_warning_is_held_while_its_object_is_within_the_release_distance() {
        use pedrisk_components::{Assessment, DistanceAssessment, RiskAssessment, TtcAssessment};
        // The raw risk warning is on while the object comes to 0.8 m, then
        // off while it leaves.
        let frames = [
            (true, 3.0),
            (true, 0.8),
            (false, 1.2),
            (false, 1.4),
            (false, 1.6),
            (false, 1.8),
            (false, 2.2),
            (false, 2.6),
            (false, 3.0),
        ];
        let filtered_entered = |release_m: f64, entry_m: f64, frames: &[(bool, f64)]| -> String {
            let mut world = World::new();
            let counts = HysteresisCounts { on_frames: 1, off_frames: 3 };
            world.insert_resource(HysteresisParams { release_m, entry_m, risk: counts, ..Default::default() });
            let e = world
                .spawn((
                    RiskAssessment::default(),
                    TtcAssessment::default(),
                    DistanceAssessment::default(),
                    ObjectState::new(3.0, 0.0, -1.0, 0.0),
                    Warning::default(),
                ))
                .id();
            let mut out = String::new();
            for &(raw, d) in frames {
                world.entity_mut(e).insert((
                    RiskAssessment(Assessment { warn: raw, value: 0.0 }),
                    ObjectState::new(d, 0.0, -1.0, 0.0),
                ));
                world.run_system_cached(apply_hysteresis).unwrap();
                let w = world.get::<Warning>(e).unwrap();
                assert_eq!(w.raw(Method::Risk), raw);
                out.push(if w.filtered(Method::Risk) { '1' } else { '0' });
            }
            out
        };
        let filtered = |release_m: f64, frames: &[(bool, f64)]| filtered_entered(release_m, 0.0, frames);
        // N_off = 3 alone: off at the third clear frame.
        assert_eq!(filtered(0.0, &frames), "111100000");
        // Held within 2 m, and off at the first clear frame beyond it.
        assert_eq!(filtered(2.0, &frames), "111111000");
        assert_eq!(filtered(10.0, &frames), "111111111");
        // The release distance holds a warning; it does not start one.
        let never: Vec<(bool, f64)> = frames.iter().map(|&(_, d)| (false, d)).collect();
        assert_eq!(filtered(10.0, &never), "000000000");
        // With the entry distance: the object came to 0.8 m while warned, so
        // the warning is held as before; one warned at 3 m that passes at
        // 1.2 m is not held, nor is one warned again after an entry that
        // ended with the last warning.
        assert_eq!(filtered_entered(2.0, 1.0, &frames), "111111000");
        let wide: Vec<(bool, f64)> = frames.iter().map(|&(r, d)| (r, d.max(1.2))).collect();
        assert_eq!(filtered_entered(2.0, 1.0, &wide), "111100000");
        let again = [
            (true, 0.8),
            (false, 2.5),
            (false, 2.5),
            (false, 2.5),
            (true, 1.5),
            (false, 1.5),
            (false, 1.5),
            (false, 1.5),
            (false, 1.5),
        ];
        assert_eq!(filtered_entered(2.0, 1.0, &again), "111011100");
        assert_eq!(filtered(2.0, &again), "111011111");
    }
}
