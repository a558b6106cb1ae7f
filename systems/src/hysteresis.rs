//! Warning hysteresis (BRIEF §5) as its own stage over every method's raw
//! decision: N_on consecutive detections switch a warning on, N_off
//! consecutive clear frames switch it off.

use bevy_ecs::prelude::*;
use pedrisk_components::{HysteresisCounter, HysteresisCounts, HysteresisParams, Method, Warning};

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

/// The Warn stage's hysteresis: each method's raw warning through its N_on / N_off counter.
pub fn apply_hysteresis(params: Res<HysteresisParams>, mut tracks: Query<(TrackAssessments, &mut Warning)>) {
    for (a, mut w) in &mut tracks {
        for m in Method::ALL {
            let raw = a.get(m).warn;
            w.raw[m.index()] = raw;
            step(&mut w.hysteresis[m.index()], raw, params.for_method(m));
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
}
