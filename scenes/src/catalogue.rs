//! The built-in scenes, compiled into the binary so that `pedrisk evaluate`
//! runs from any directory. The files are in `scenes/catalogue/`.

use crate::scene::{Scene, SceneError};

macro_rules! builtin {
    ($($name:literal),* $(,)?) => {
        &[$(($name, include_str!(concat!("../catalogue/", $name, ".toml")))),*]
    };
}

/// (name, TOML text) of every built-in scene.
pub const BUILTIN: &[(&str, &str)] = builtin!(
    "head_on",
    "side_left",
    "side_right",
    "crossing_miss",
    "overtake_behind",
    "crowd",
    "pole_in_path",
    "wall_following",
    "stops_short",
    "curved_paths",
    "corner_turn",
    "converging",
    "near_miss",
    "drop_off",
    "head_height_sign",
);

/// Parses every built-in scene.
pub fn builtin_scenes() -> Result<Vec<Scene>, SceneError> {
    BUILTIN.iter().map(|(name, text)| Scene::parse(&format!("scenes/catalogue/{name}.toml"), text)).collect()
}

/// Parses the built-in scene of that name.
pub fn builtin_scene(name: &str) -> Option<Result<Scene, SceneError>> {
    BUILTIN.iter().find(|(n, _)| *n == name).map(|(n, text)| Scene::parse(&format!("scenes/catalogue/{n}.toml"), text))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::Episode;

    /// Closest approach of each object over the scene, by id.
    fn closest(name: &str) -> Vec<(u32, f64)> {
        let ep = Episode::from_scene(&builtin_scene(name).unwrap().unwrap());
        ep.distances().into_iter().map(|(id, d)| (id, d.into_iter().flatten().fold(f64::INFINITY, f64::min))).collect()
    }

    fn min_of(name: &str, id: u32) -> f64 {
        closest(name).into_iter().find(|(i, _)| *i == id).unwrap().1
    }

    #[test]
    fn catalogue_parses_and_has_intents() {
        let scenes = builtin_scenes().unwrap();
        assert!(scenes.len() >= 12);
        for s in &scenes {
            assert!(!s.intent.is_empty() && !s.name.is_empty());
        }
    }

    #[test]
    fn scenes_do_what_they_say() {
        for (scene, id) in [
            ("head_on", 1),
            ("side_left", 1),
            ("side_right", 1),
            ("overtake_behind", 1),
            ("pole_in_path", 50),
            ("wall_following", 60),
            ("converging", 1),
            ("converging", 2),
            ("curved_paths", 1),
        ] {
            let d = min_of(scene, id);
            assert!(d < 0.8, "{scene}/{id} comes only to {d:.2} m");
        }
        assert!((min_of("crossing_miss", 1) - 1.5).abs() < 0.02);
        // The missing slab passes within reach; the wearer stops 1 m before the step.
        assert!(min_of("drop_off", 80) < 0.5);
        assert!((min_of("drop_off", 81) - 1.0).abs() < 0.01);
        // The sign is 0.2 m off the line; the kerb stays 0.95 m to the right.
        assert!(min_of("head_height_sign", 90) < 0.3);
        assert!((min_of("head_height_sign", 91) - 0.95).abs() < 0.01);
        assert!((min_of("near_miss", 1) - 1.1).abs() < 0.02);
        let d = min_of("stops_short", 1);
        assert!(d > 1.3 && d < 1.5, "{d}");
        let d = min_of("curved_paths", 2);
        assert!(d > 1.2 && d < 1.8, "{d}");
        let crowd = closest("crowd");
        assert!(crowd.len() >= 6);
        let inside = crowd.iter().filter(|(_, d)| *d <= 1.0).count();
        assert!(inside >= 2 && inside < crowd.len(), "{crowd:?}");
        // The wall stays at 0.6 m while the wearer walks along it.
        let ep = Episode::from_scene(&builtin_scene("wall_following").unwrap().unwrap());
        assert!(
            ep.frames
                .iter()
                .all(|f| { (f.objects.iter().find(|o| o.id == 60).unwrap().p.length() - 0.6).abs() < 1e-9 })
        );
    }

    #[test]
    fn overtaker_starts_behind_the_field_of_view() {
        let ep = Episode::from_scene(&builtin_scene("overtake_behind").unwrap().unwrap());
        let p = ep.frames[0].objects[0].p;
        assert!(p.y.atan2(p.x).abs() > 85f64.to_radians());
    }
}
