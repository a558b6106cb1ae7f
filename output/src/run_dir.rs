//! A run's output directory and its `run.json` manifest.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::{OutputError, write_atomic};

/// The manifest's name, at the top of a run directory.
pub const MANIFEST: &str = "run.json";
/// A manifest larger than this is not one pedrisk wrote.
const MAX_MANIFEST_BYTES: u64 = 64 << 20;

/// What a run records about itself in `run.json`.
#[derive(Clone, Debug)]
pub struct RunInfo {
    /// The command (`evaluate`, `replay`, …).
    pub command: String,
    /// pedrisk's version.
    pub version: String,
    /// The git commit it was built from ("unknown" outside a checkout).
    pub commit: String,
    /// The inputs, as the user named them (files, scenes, recordings).
    pub inputs: Vec<String>,
    /// [`fingerprint`] of the effective config's TOML.
    pub config_fingerprint: String,
}

/// FNV-1a, 64 bits, as 16 hex digits: tells two configs or inputs apart in a
/// manifest. Not a cryptographic hash (nothing here needs one), written by
/// hand because it is six lines.
pub fn fingerprint(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// A directory a run writes into. [`RunDir::begin`] claims it (new, empty,
/// or an earlier run's when replacing was asked for) and writes `run.json`
/// with `"complete": false`; [`RunDir::finish`] rewrites it with
/// `"complete": true` and every file of the run with its size. A run that
/// fails or is interrupted leaves `"complete": false`, and the next run into
/// the directory is told so.
#[derive(Debug)]
pub struct RunDir {
    dir: PathBuf,
    header: serde_json::Map<String, Value>,
}

impl RunDir {
    /// Claims `dir` for a run. `force` replaces an earlier run's directory
    /// (everything in it is removed first, so no stale file of the earlier
    /// run is left beside the new ones); a non-empty directory without a
    /// pedrisk manifest is never claimed.
    pub fn begin(dir: &Path, force: bool, info: &RunInfo) -> Result<RunDir, OutputError> {
        match std::fs::metadata(dir) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                std::fs::create_dir_all(dir).map_err(|e| OutputError::io(dir, e))?;
            }
            Err(e) => return Err(OutputError::io(dir, e)),
            Ok(meta) if !meta.is_dir() => {
                return Err(OutputError::io(dir, std::io::Error::other("exists and is not a directory")));
            }
            Ok(_) => {
                let mut entries = std::fs::read_dir(dir).map_err(|e| OutputError::io(dir, e))?;
                if entries.next().is_some() {
                    match earlier_run(dir) {
                        None => return Err(OutputError::ForeignDir { dir: dir.to_path_buf() }),
                        Some(complete) if !force => {
                            let state = if complete { "complete" } else { "unfinished" };
                            return Err(OutputError::UsedRunDir { dir: dir.to_path_buf(), state });
                        }
                        Some(_) => clear(dir)?,
                    }
                }
            }
        }
        let mut header = serde_json::Map::new();
        header.insert("pedrisk_run".into(), json!(1));
        header.insert("command".into(), json!(info.command));
        header.insert("version".into(), json!(info.version));
        header.insert("commit".into(), json!(info.commit));
        header.insert("inputs".into(), json!(info.inputs));
        header.insert("config_fingerprint".into(), json!(info.config_fingerprint));
        let run = RunDir { dir: dir.to_path_buf(), header };
        run.write_manifest(false, None)?;
        Ok(run)
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// Marks the run complete: `run.json` lists every file now in the
    /// directory (relative paths, sorted, with sizes).
    pub fn finish(self) -> Result<(), OutputError> {
        let mut files = Vec::new();
        list_files(&self.dir, "", &mut files)?;
        files.sort();
        let listed: Vec<Value> = files.into_iter().map(|(path, bytes)| json!({"path": path, "bytes": bytes})).collect();
        self.write_manifest(true, Some(listed))
    }

    fn write_manifest(&self, complete: bool, files: Option<Vec<Value>>) -> Result<(), OutputError> {
        let mut m = self.header.clone();
        m.insert("complete".into(), json!(complete));
        if let Some(files) = files {
            m.insert("files".into(), Value::Array(files));
        }
        let text = serde_json::to_string_pretty(&Value::Object(m)).unwrap_or_default() + "\n";
        write_atomic(&self.dir.join(MANIFEST), text.as_bytes())
    }
}

/// `Some(complete)` when `dir/run.json` is a pedrisk manifest.
fn earlier_run(dir: &Path) -> Option<bool> {
    let path = dir.join(MANIFEST);
    let meta = std::fs::symlink_metadata(&path).ok()?;
    if !meta.is_file() || meta.len() > MAX_MANIFEST_BYTES {
        return None;
    }
    let value: Value = serde_json::from_slice(&std::fs::read(&path).ok()?).ok()?;
    value.get("pedrisk_run")?;
    Some(value.get("complete").and_then(Value::as_bool).unwrap_or(false))
}

/// Empties a directory an earlier run wrote. Symlinks are removed, never
/// followed.
fn clear(dir: &Path) -> Result<(), OutputError> {
    for entry in std::fs::read_dir(dir).map_err(|e| OutputError::io(dir, e))? {
        let entry = entry.map_err(|e| OutputError::io(dir, e))?;
        let path = entry.path();
        let kind = entry.file_type().map_err(|e| OutputError::io(&path, e))?;
        if kind.is_dir() { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) }
            .map_err(|e| OutputError::io(&path, e))?;
    }
    Ok(())
}

fn list_files(dir: &Path, prefix: &str, out: &mut Vec<(String, u64)>) -> Result<(), OutputError> {
    for entry in std::fs::read_dir(dir).map_err(|e| OutputError::io(dir, e))? {
        let entry = entry.map_err(|e| OutputError::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let rel = if prefix.is_empty() { name.clone() } else { format!("{prefix}/{name}") };
        if prefix.is_empty() && name == MANIFEST {
            continue;
        }
        let kind = entry.file_type().map_err(|e| OutputError::io(&entry.path(), e))?;
        if kind.is_dir() {
            list_files(&entry.path(), &rel, out)?;
        } else if !name.starts_with(crate::atomic::TEMP_PREFIX) {
            let bytes = entry.metadata().map_err(|e| OutputError::io(&entry.path(), e))?.len();
            out.push((rel, bytes));
        }
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    fn info() -> RunInfo {
        RunInfo {
            command: "evaluate".into(),
            version: "0.1.0".into(),
            commit: "unknown".into(),
            inputs: vec!["a.csv".into()],
            config_fingerprint: fingerprint(b"[risk]\n"),
        }
    }

    fn manifest(dir: &Path) -> Value {
        serde_json::from_slice(&std::fs::read(dir.join(MANIFEST)).unwrap()).unwrap()
    }

    #[test]
    fn a_used_directory_is_refused_unless_forced_and_forcing_leaves_no_stale_file() {
        let root = std::env::temp_dir().join(format!("pedrisk_rundir_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let dir = root.join("out");
        let run = RunDir::begin(&dir, false, &info()).unwrap();
        assert_eq!(manifest(&dir)["complete"], json!(false));
        std::fs::create_dir_all(dir.join("ep1")).unwrap();
        std::fs::write(dir.join("ep1/truth.csv"), "t_s\n").unwrap();
        std::fs::write(dir.join("table.json"), "{}").unwrap();
        run.finish().unwrap();
        let m = manifest(&dir);
        assert_eq!(m["complete"], json!(true));
        assert_eq!(m["files"], json!([{"path": "ep1/truth.csv", "bytes": 4}, {"path": "table.json", "bytes": 2}]));

        let e = RunDir::begin(&dir, false, &info()).unwrap_err();
        assert!(matches!(e, OutputError::UsedRunDir { state: "complete", .. }) && e.is_usage(), "{e}");
        let run = RunDir::begin(&dir, true, &info()).unwrap();
        assert!(!dir.join("ep1").exists(), "the earlier run's episode is gone");
        drop(run);
        // Not finished: the next run is told so.
        let e = RunDir::begin(&dir, false, &info()).unwrap_err();
        assert!(e.to_string().contains("unfinished"), "{e}");

        // A directory of someone else's files is never claimed.
        let foreign = root.join("mine");
        std::fs::create_dir_all(&foreign).unwrap();
        std::fs::write(foreign.join("notes.txt"), "mine").unwrap();
        for force in [false, true] {
            assert!(matches!(RunDir::begin(&foreign, force, &info()), Err(OutputError::ForeignDir { .. })));
        }
        assert_eq!(std::fs::read_to_string(foreign.join("notes.txt")).unwrap(), "mine");
        // A file where the directory should be is a write failure.
        let file = root.join("file");
        std::fs::write(&file, "x").unwrap();
        assert!(!RunDir::begin(&file, true, &info()).unwrap_err().is_usage());
    }

    #[test]
    fn fingerprints_tell_inputs_apart() {
        assert_eq!(fingerprint(b""), "cbf29ce484222325");
        assert_ne!(fingerprint(b"a"), fingerprint(b"b"));
    }
}
