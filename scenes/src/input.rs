//! Reading the text files a user hands in (scenes, trajectories, configs,
//! detections) with a size limit, so that a device node, a FIFO or a huge
//! file is a clear error and not an unbounded read.

use std::io::Read;
use std::path::Path;

use crate::SceneError;

/// Largest config or scene file read, bytes (a scene of 10 000 objects is
/// about 1 MiB).
pub const MAX_CONFIG_BYTES: u64 = 4 << 20;
/// Largest trajectory or detection CSV read, bytes (the largest ETH/UCY
/// file is 0.2 MiB; 256 MiB is about ten million rows).
pub const MAX_CSV_BYTES: u64 = 256 << 20;

/// The text of the regular file `path`, at most `limit` bytes, without a
/// leading UTF-8 byte-order mark. `what` names the kind of file in errors.
pub fn read_text(path: &Path, what: &str, limit: u64) -> Result<String, SceneError> {
    let file = path.display().to_string();
    let err = |msg: String| SceneError::Io { file: file.clone(), msg };
    let meta = std::fs::metadata(path).map_err(|e| err(e.to_string()))?;
    if !meta.is_file() {
        let kind = if meta.is_dir() { "a directory" } else { "not a regular file (a device, FIFO or socket)" };
        return Err(err(format!("is {kind}; a {what} must be a regular file")));
    }
    if meta.len() > limit {
        return Err(err(format!("{} bytes, more than the {limit}-byte limit for a {what}", meta.len())));
    }
    let f = std::fs::File::open(path).map_err(|e| err(e.to_string()))?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // The file may grow while it is read: never read past the limit.
    f.take(limit + 1).read_to_end(&mut bytes).map_err(|e| err(e.to_string()))?;
    if bytes.len() as u64 > limit {
        return Err(err(format!("more than the {limit}-byte limit for a {what}")));
    }
    let mut text = String::from_utf8(bytes).map_err(|e| {
        let line = e.as_bytes()[..e.utf8_error().valid_up_to()].iter().filter(|&&b| b == b'\n').count() + 1;
        SceneError::Invalid { file: file.clone(), line, msg: "not UTF-8 text".into() }
    })?;
    if text.starts_with('\u{feff}') {
        text.drain(..'\u{feff}'.len_utf8());
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_what_is_not_a_small_regular_file() {
        let dir = std::env::temp_dir().join(format!("pedrisk-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("a.csv");
        std::fs::write(&f, "\u{feff}t_s\n").unwrap();
        assert_eq!(read_text(&f, "trajectory file", 100).unwrap(), "t_s\n", "the BOM is dropped");
        let e = read_text(&f, "trajectory file", 3).unwrap_err().to_string();
        assert!(e.contains("limit for a trajectory file"), "{e}");
        let e = read_text(&dir, "scene file", 100).unwrap_err().to_string();
        assert!(e.contains("is a directory"), "{e}");
        let e = read_text(Path::new("/dev/zero"), "config file", 100).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        std::fs::write(&f, b"ok\n\xff").unwrap();
        let e = read_text(&f, "scene file", 100).unwrap_err().to_string();
        assert!(e.contains(":2: not UTF-8"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
