//! Audio cues rendered to WAV (`pedrisk cues`) and read back: panning law,
//! repetition rate against risk, the onset-only profile, and silence.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use pedrisk_components::{CueProfile, Method, MostRelevant};
use pedrisk_plugins::cue_audio::render_wav;
use pedrisk_systems::cue::object_cue;

fn read_wav(path: &std::path::Path) -> (hound::WavSpec, Vec<[f64; 2]>) {
    let mut r = hound::WavReader::open(path).unwrap();
    let spec = r.spec();
    let s: Vec<i16> = r.samples::<i16>().map(|x| x.unwrap()).collect();
    (spec, s.chunks_exact(2).map(|f| [f[0] as f64 / 32767.0, f[1] as f64 / 32767.0]).collect())
}

/// Beeps: runs of sound separated by at least 10 ms of silence.
fn count_beeps(frames: &[[f64; 2]], rate: u32) -> usize {
    let gap = rate as usize / 100;
    let (mut n, mut quiet) = (0, usize::MAX);
    for f in frames {
        if f[0] != 0.0 || f[1] != 0.0 {
            if quiet > gap {
                n += 1;
            }
            quiet = 0;
        } else {
            quiet = quiet.saturating_add(1);
        }
    }
    n
}

fn relevant(azimuth_deg: f64, distance_m: f64, risk: f64) -> MostRelevant {
    MostRelevant {
        track: None,
        method: Some(Method::Risk),
        azimuth_rad: azimuth_deg.to_radians(),
        distance_m,
        value: risk,
    }
}

/// `seconds` of one command, 15 frames a second, rendered to a WAV file.
fn render(dir: &std::path::Path, name: &str, m: &MostRelevant, seconds: usize) -> Vec<[f64; 2]> {
    let p = CueProfile::default();
    let cmd = object_cue(&p, m);
    let log: Vec<_> = (0..seconds * 15).map(|k| (k as f64 / 15.0, cmd)).collect();
    let path = dir.join(name);
    render_wav(&path, &log, p.beep_ms, p.interaural_delay_us, 48_000).unwrap();
    let (spec, frames) = read_wav(&path);
    assert_eq!((spec.channels, spec.sample_rate, spec.bits_per_sample), (2, 48_000, 16));
    frames
}

#[test]
fn an_object_60_degrees_left_is_louder_left_by_the_panning_law() {
    let dir = tempfile::tempdir().unwrap();
    let frames = render(dir.path(), "left60.wav", &relevant(60.0, 2.0, 0.5), 4);
    let e = |ch: usize| frames.iter().map(|f| f[ch] * f[ch]).sum::<f64>();
    // Equal power: p = −60/90, φ = (p + 1)·π/4 = 15°, L/R energy = cot²(15°) = 13.93.
    let expected = (15f64.to_radians().tan()).powi(-2);
    let ratio = e(0) / e(1);
    assert!((ratio / expected - 1.0).abs() < 0.01, "L/R energy {ratio}, panning law {expected}");
    // Mirrored to the right, the ratio inverts; straight ahead it is 1.
    let right = render(dir.path(), "right60.wav", &relevant(-60.0, 2.0, 0.5), 4);
    let r = right.iter().map(|f| f[1] * f[1]).sum::<f64>() / right.iter().map(|f| f[0] * f[0]).sum::<f64>();
    assert!((r / expected - 1.0).abs() < 0.01, "{r}");
    let ahead = render(dir.path(), "ahead.wav", &relevant(0.0, 2.0, 0.5), 2);
    let a = ahead.iter().map(|f| f[0] * f[0]).sum::<f64>() / ahead.iter().map(|f| f[1] * f[1]).sum::<f64>();
    assert!((a - 1.0).abs() < 1e-3, "{a}");
}

#[test]
fn the_repetition_rate_rises_monotonically_with_risk() {
    let dir = tempfile::tempdir().unwrap();
    // Far away, so closeness is 0 and risk alone sets the urgency.
    let counts: Vec<usize> = (0..=10)
        .map(|i| {
            let risk = i as f64 / 10.0;
            let frames = render(dir.path(), &format!("risk{i}.wav"), &relevant(20.0, 10.0, risk), 10);
            count_beeps(&frames, 48_000)
        })
        .collect();
    assert!(counts.windows(2).all(|w| w[1] > w[0]), "beeps in 10 s by risk 0, 0.1, …, 1: {counts:?}");
    // 1.5 Hz at risk 0 and 8 Hz at risk 1 (the profile's defaults).
    assert!((14..=16).contains(&counts[0]) && (79..=81).contains(&counts[10]), "{counts:?}");
}

/// `pedrisk cues` on a built-in scene; returns the WAV's frames and the
/// warning onsets the command reports.
fn cues_run(scene: &str, mode: &str) -> (Vec<[f64; 2]>, usize) {
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join(format!("{scene}.wav"));
    let o = common::pedrisk(&["cues", scene, "--wav", wav.to_str().unwrap(), "--mode", mode]);
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let onsets: usize = stdout
        .split(", ")
        .find_map(|p| p.strip_suffix(" warning onsets"))
        .and_then(|n| n.rsplit(' ').next()?.parse().ok())
        .unwrap_or_else(|| panic!("no warning onsets in {stdout}"));
    (read_wav(&wav).1, onsets)
}

#[test]
fn the_onset_profile_gives_one_cue_per_warning_episode() {
    let mut total = 0;
    for scene in ["crowd", "converging", "head_on", "side_left"] {
        let (frames, onsets) = cues_run(scene, "onset");
        assert_eq!(count_beeps(&frames, 48_000), onsets, "{scene}");
        total += onsets;
        // The continuous profile repeats through each episode.
        let (frames, _) = cues_run(scene, "continuous");
        assert!(count_beeps(&frames, 48_000) > 5 * onsets, "{scene}");
    }
    assert!(total >= 5, "the scenes warn {total} times");
}

#[test]
fn no_warning_no_sound() {
    // crossing_miss: the object passes wide; no method warns.
    let (frames, onsets) = cues_run("crossing_miss", "continuous");
    assert_eq!(onsets, 0);
    assert!(frames.len() > 48_000 * 10);
    assert!(frames.iter().all(|f| f[0] == 0.0 && f[1] == 0.0));
}

#[test]
fn bad_arguments_are_errors() {
    let o = common::pedrisk(&["cues", "no_such_scene", "--wav", "/tmp/x.wav"]);
    assert_eq!(o.status.code(), Some(2));
    let o = common::pedrisk(&["cues", "head_on", "--wav", "/nonexistent/dir/x.wav"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/dir"));
}

#[test]
fn live_without_cameras_exits_3() {
    // With the realsense feature: no devices found; without: not built in. Never a panic.
    let o = common::pedrisk(&["live"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("RealSense") && !stderr.contains("panicked"), "{stderr}");
}

#[test]
fn without_a_sound_card_play_says_so_and_the_run_goes_on() {
    // CI has no sound card (and a build may lack the audio feature): a
    // message on stderr, exit 0, and the WAV written all the same.
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("c.wav");
    let o = common::pedrisk(&["cues", "crossing_miss", "--wav", wav.to_str().unwrap(), "--play"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("audio:") && !stderr.contains("panicked"), "{stderr}");
    assert!(wav.is_file());
}
