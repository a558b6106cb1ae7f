//! The text readers a user's files go through, on arbitrary bytes: a
//! trajectory CSV (and every episode it yields), a scene TOML and a config
//! TOML. Each must return a value or an error, never panic, hang or
//! allocate without bound (the reliability issue's trajectory of two rows a
//! billion seconds apart allocated 120 GB).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(set) = pedrisk_scenes::TrajectorySet::parse("fuzz.csv", "fuzz", text) {
        // Episodes are bounded by the input (gaps and spans are capped).
        for k in 0..set.users.len().min(4) {
            let _ = set.episode(k);
        }
    }
    if let Ok(scene) = pedrisk_scenes::Scene::parse("fuzz.toml", text) {
        let _ = pedrisk_scenes::Episode::from_scene(&scene);
    }
    let _ = pedrisk::Config::parse("fuzz.toml", text);
});
