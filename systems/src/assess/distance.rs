//! Distance baseline (BRIEF §4.1): warn if the object is within a distance
//! threshold and inside the forward field of view. Motion is ignored.

use pedrisk_components::{Assessment, DistanceParams, ObjectState};

/// Warns when the object is within the distance threshold inside the forward field of view.
pub fn assess(params: &DistanceParams, state: &ObjectState) -> Assessment {
    let d = state.p.length();
    let bearing = state.p.y.atan2(state.p.x).abs();
    let half_fov = params.fov_deg.to_radians() * 0.5;
    Assessment { warn: d <= params.threshold_m && bearing <= half_fov, value: d }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_and_field_of_view() {
        let p = DistanceParams { threshold_m: 2.0, fov_deg: 170.0 };
        assert!(assess(&p, &ObjectState::new(1.9, 0.0, 0.0, 0.0)).warn);
        assert!(!assess(&p, &ObjectState::new(2.1, 0.0, 0.0, 0.0)).warn);
        // 80° to the left is inside ±85°, 90° is not, behind is not.
        let a80 = 80f64.to_radians();
        assert!(assess(&p, &ObjectState::new(a80.cos(), a80.sin(), 0.0, 0.0)).warn);
        assert!(!assess(&p, &ObjectState::new(0.0, 1.0, 0.0, 0.0)).warn);
        assert!(!assess(&p, &ObjectState::new(-1.0, 0.0, 0.0, 0.0)).warn);
        assert_eq!(assess(&p, &ObjectState::new(3.0, 4.0, 9.0, 9.0)).value, 5.0);
    }
}
