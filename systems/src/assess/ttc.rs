//! Time and distance of closest encounter (Eggert 2014's TTCE and DCE,
//! BRIEF §4.2), with the wearer at the origin and at rest.

use glam::DVec2;
use pedrisk_components::{Assessment, ObjectState, TtcParams};

/// Below this squared relative speed (m²/s²) the object counts as static.
pub const STATIC_SPEED_SQ: f64 = 1e-6;

/// (t*, d*): time to and distance at closest encounter.
pub fn closest_encounter(p: DVec2, v: DVec2) -> (f64, f64) {
    let vv = v.length_squared();
    let t = if vv < STATIC_SPEED_SQ { 0.0 } else { (-(p.dot(v)) / vv).max(0.0) };
    (t, (p + v * t).length())
}

/// Warns when the closest encounter is near enough and soon enough.
pub fn assess(params: &TtcParams, state: &ObjectState) -> Assessment {
    let (t, d) = closest_encounter(state.p, state.v);
    Assessment { warn: d <= params.distance_threshold_m && t <= params.time_threshold_s, value: t }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_on_is_a_true_time_to_contact() {
        let (t, d) = closest_encounter(DVec2::new(6.0, 0.0), DVec2::new(-1.5, 0.0));
        assert!((t - 4.0).abs() < 1e-12 && d.abs() < 1e-12);
    }

    #[test]
    fn crossing_miss_distance() {
        // Crosses the x axis 1.5 m ahead, moving right to left at 1 m/s.
        let (t, d) = closest_encounter(DVec2::new(1.5, -3.0), DVec2::new(0.0, 1.0));
        assert!((t - 3.0).abs() < 1e-12 && (d - 1.5).abs() < 1e-12);
        // Oblique: closest approach is the perpendicular distance to the line.
        let p = DVec2::new(4.0, 1.0);
        let v = DVec2::new(-1.0, 0.0) * 2.0;
        let (t, d) = closest_encounter(p, v);
        assert!((t - 2.0).abs() < 1e-12 && (d - 1.0).abs() < 1e-12);
    }

    #[test]
    fn receding_and_static_reduce_to_distance() {
        let (t, d) = closest_encounter(DVec2::new(1.0, 1.0), DVec2::new(1.0, 0.0));
        assert_eq!(t, 0.0);
        assert!((d - 2f64.sqrt()).abs() < 1e-12);
        let (t, d) = closest_encounter(DVec2::new(0.0, 0.6), DVec2::ZERO);
        assert_eq!((t, d), (0.0, 0.6));
    }

    #[test]
    fn both_thresholds_must_hold() {
        let p = TtcParams { distance_threshold_m: 1.0, time_threshold_s: 3.0 };
        assert!(assess(&p, &ObjectState::new(4.0, 0.0, -2.0, 0.0)).warn); // t* = 2
        assert!(!assess(&p, &ObjectState::new(8.0, 0.0, -2.0, 0.0)).warn); // t* = 4
        assert!(!assess(&p, &ObjectState::new(4.0, 1.5, -2.0, 0.0)).warn); // d* = 1.5
    }
}
