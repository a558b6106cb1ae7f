//! Finding a run's inputs: scenes by name or path, trajectory files in
//! folders, the shared real data, and the check that two inputs' runs do
//! not share a name.

use std::path::{Path, PathBuf};

use pedrisk_scenes::{Scene, catalogue};

use crate::error::EngineError;

/// A built-in scene by name, or a scene file by path.
pub fn load_scene(name_or_path: &str) -> Result<Scene, EngineError> {
    let path = Path::new(name_or_path);
    if path.extension().is_some_and(|e| e == "toml") || path.is_file() {
        return Ok(Scene::load(path)?);
    }
    catalogue::builtin_scene(name_or_path)
        .unwrap_or_else(|| {
            Err(pedrisk_scenes::SceneError::Io {
                file: name_or_path.to_string(),
                msg: "no built-in scene of that name (see `pedrisk scenes`) and no such file".into(),
            })
        })
        .map_err(EngineError::from)
}

/// Refuses two inputs whose runs share a name: their run files go to
/// `<out>/<name>/` and would write over each other (and the last would win
/// in the table). `inputs` are (run name, the input as the user named it).
pub fn refuse_colliding_names(inputs: impl IntoIterator<Item = (String, String)>) -> Result<(), EngineError> {
    let mut seen = std::collections::BTreeMap::new();
    for (name, input) in inputs {
        if let Some(first) = seen.insert(name.clone(), input.clone()) {
            return Err(EngineError::Usage(format!(
                "{first} and {input} are both named `{name}`: their runs would collide; rename one"
            )));
        }
    }
    Ok(())
}

/// The entries of directory `dir` that `keep` accepts, in name order (not recursive).
fn files_in_dir(dir: &Path, keep: impl Fn(&Path) -> bool) -> Result<Vec<PathBuf>, EngineError> {
    let read = std::fs::read_dir(dir).map_err(|e| EngineError::Usage(format!("{}: {e}", dir.display())))?;
    let mut files: Vec<PathBuf> = read.filter_map(|e| e.ok().map(|e| e.path())).filter(|f| keep(f)).collect();
    files.sort();
    Ok(files)
}

pub fn trajectory_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, EngineError> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            files.extend(files_in_dir(p, |f| {
                f.extension().is_some_and(|x| x == "csv")
                    && !f.file_stem().is_some_and(|s| s.to_string_lossy().ends_with("_vehicles"))
            })?);
        } else if p.exists() {
            // A FIFO or a device is refused by the reader, with its kind.
            files.push(p.clone());
        } else {
            return Err(EngineError::Usage(format!("{}: no such file or directory", p.display())));
        }
    }
    // Runs are named by file stem.
    refuse_colliding_names(files.iter().map(|f| {
        (f.file_stem().map_or_else(String::new, |s| s.to_string_lossy().into_owned()), f.display().to_string())
    }))?;
    if files.is_empty() && !paths.is_empty() {
        return Err(EngineError::Usage(format!(
            "no trajectory files (*.csv) in {}",
            paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        )));
    }
    Ok(files)
}

/// Where the shared real data lives: `PEDRISK_DATA`, else `../shared/data`
/// beside the checkout.
pub fn shared_data_dir(manifest_dir: &Path) -> PathBuf {
    std::env::var_os("PEDRISK_DATA").map(PathBuf::from).unwrap_or_else(|| manifest_dir.join("../shared/data"))
}

/// The scene files of `paths`: files as given, directories as their
/// `*.toml` files in name order (not recursive).
pub fn scene_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, EngineError> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let files = files_in_dir(p, |f| f.is_file() && f.extension().is_some_and(|x| x == "toml"))?;
            if files.is_empty() {
                return Err(EngineError::Usage(format!("{}: no .toml scene files", p.display())));
            }
            out.extend(files);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}
