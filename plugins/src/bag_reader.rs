//! Reading rosbag2 MCAP recordings (a bag folder with `metadata.yaml` and
//! its `.mcap` file, or the `.mcap` file itself): every message with its
//! topic, schema name and log time, in file order, chunks decompressed
//! (zstd, lz4) by the `mcap` crate. Decoding of the messages is
//! `ros2::decode`. Errors name the file.

use std::path::{Path, PathBuf};

/// The `.mcap` file of a bag folder, or `path` itself when it is a file.
pub fn mcap_file(path: &Path) -> Result<PathBuf, String> {
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    let entries = std::fs::read_dir(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    match files.len() {
        1 => Ok(files.remove(0)),
        0 => Err(format!("{}: no .mcap file in the bag folder", path.display())),
        n => Err(format!("{}: {n} .mcap files; split bags are not supported, give one file", path.display())),
    }
}

/// One message as `visit` sees it.
pub struct BagMessage<'a> {
    pub topic: &'a str,
    /// The schema's name, e.g. `sensor_msgs/msg/Image`.
    pub schema: &'a str,
    /// The channel's message encoding (`cdr` for ROS 2).
    pub encoding: &'a str,
    pub log_time_ns: u64,
    pub data: &'a [u8],
}

/// Calls `visit` for every message of the recording at `path`; returns how
/// many there were. A truncated or corrupt file is an error naming it, after
/// the messages before the damage were visited.
pub fn read_messages(path: &Path, mut visit: impl FnMut(&BagMessage<'_>)) -> Result<u64, String> {
    let file = mcap_file(path)?;
    let bytes = std::fs::read(&file).map_err(|e| format!("{}: {e}", file.display()))?;
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| format!("{}: not an MCAP file: {e}", file.display()))?;
    let mut n = 0;
    for m in stream {
        let m = m.map_err(|e| format!("{}: after {n} messages: {e}", file.display()))?;
        let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        visit(&BagMessage {
            topic: &m.channel.topic,
            schema,
            encoding: &m.channel.message_encoding,
            log_time_ns: m.log_time,
            data: &m.data,
        });
        n += 1;
    }
    Ok(n)
}
