//! `pedrisk scenes`: the built-in scenes with their intent.

use pedrisk_scenes::{Scene, catalogue};

use crate::error::EngineError;

/// Runs `scenes` and returns what it prints.
pub fn scenes() -> Result<String, EngineError> {
    let mut list = String::new();
    for (name, text) in catalogue::BUILTIN {
        let scene = Scene::parse(name, text)?;
        list.push_str(&format!("{name:16} {}\n", scene.intent));
    }
    Ok(list)
}
