//! Property tests of the trajectory CSV and scene TOML readers (the
//! reliability issue's hostile-input suite): any value in any cell gives a
//! finite episode or an error naming the file and a line, never a panic, a
//! non-finite number in the output or an allocation beyond the input's
//! meaning.
#![allow(clippy::unwrap_used, reason = "tests fail loudly")]

use proptest::prelude::*;

use crate::{Episode, Scene, SceneError, TrajectorySet};

/// Cell values an adversary would try, beside ordinary numbers.
fn hostile_number() -> impl Strategy<Value = String> {
    prop_oneof![
        (-50.0f64..50.0).prop_map(|v| v.to_string()),
        Just("NaN".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("4294967296".to_string()),
        Just("-1".to_string()),
        Just("1e9".to_string()),
        Just("".to_string()),
        Just("0x10".to_string()),
        "[ -~]{0,6}",
    ]
}

fn episode_is_finite(e: &Episode) -> bool {
    e.frames.iter().all(|f| f.t_s.is_finite() && f.objects.iter().all(|o| o.p.is_finite() && o.v.is_finite()))
}

/// Two walkers, 0.4 s steps (ETH/UCY's rate), the wearer walking 6 m.
fn walk_rows() -> Vec<[String; 4]> {
    let mut rows = Vec::new();
    for k in 0..16 {
        let t = k as f64 * 0.4;
        rows.push([t.to_string(), "1".into(), (k as f64 * 0.4).to_string(), "0".into()]);
        rows.push([t.to_string(), "2".into(), (8.0 - k as f64 * 0.3).to_string(), "0.4".into()]);
    }
    rows
}

fn csv(rows: &[[String; 4]]) -> String {
    let mut s = String::from("t_s,id,x_m,y_m\n");
    for r in rows {
        s.push_str(&r.join(","));
        s.push('\n');
    }
    s
}

fn check_error(e: &SceneError, file: &str, max_line: usize) -> Result<(), TestCaseError> {
    match e {
        SceneError::Invalid { file: f, line, .. } => {
            prop_assert_eq!(f.as_str(), file);
            prop_assert!((1..=max_line).contains(line), "line {} of {}: {}", line, max_line, e);
        }
        SceneError::Io { file: f, .. } => prop_assert_eq!(f.as_str(), file),
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn any_cell_of_a_trajectory_gives_a_finite_episode_or_an_error_at_its_line(
        cells in proptest::collection::vec((any::<prop::sample::Index>(), 0usize..4, hostile_number()), 1..4),
    ) {
        let mut rows = walk_rows();
        let n = rows.len();
        for (row, col, value) in &cells {
            rows[row.index(n)][*col] = value.clone();
        }
        match TrajectorySet::parse("walk.csv", "walk", &csv(&rows)) {
            Ok(set) => {
                for k in 0..set.users.len() {
                    let e = set.episode(k);
                    prop_assert!(episode_is_finite(&e));
                    // Bounded by the input's meaning: at most the file's span at its frame rate.
                    prop_assert!(e.frames.len() <= 100, "{} frames", e.frames.len());
                }
            }
            Err(e) => check_error(&e, "walk.csv", n + 1)?,
        }
    }

    #[test]
    fn any_text_as_a_trajectory_file_is_parsed_or_refused(text in "[0-9a-z_,.\\-\n eE]{0,400}") {
        let with_header = format!("t_s,id,x_m,y_m\n{text}");
        for t in [text.as_str(), with_header.as_str()] {
            if let Err(e) = TrajectorySet::parse("any.csv", "any", t) {
                check_error(&e, "any.csv", t.lines().count() + 1)?;
            }
        }
    }

    #[test]
    fn any_number_in_a_scene_gives_a_finite_episode_or_an_error(
        start in hostile_number(),
        speed in hostile_number(),
        duration in hostile_number(),
        radius in hostile_number(),
    ) {
        let text = format!(
            "name = \"p\"\nintent = \"property\"\nduration_s = {duration}\n[user]\nstart = [0, {start}]\n\
             path = [{{ to = [10, 0], speed = {speed} }}]\n[[objects]]\nid = 1\nkind = \"person\"\n\
             radius_m = {radius}\nstart = [8, 0.3]\npath = [{{ to = [0, 0.3], speed = 1.4 }}]\n"
        );
        match Scene::parse("p.toml", &text) {
            Ok(scene) => {
                let e = Episode::from_scene(&scene);
                prop_assert!(episode_is_finite(&e));
            }
            Err(e) => check_error(&e, "p.toml", text.lines().count() + 1)?,
        }
    }
}
