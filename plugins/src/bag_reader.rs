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

/// Records longer than this are refused as corrupt rather than allocated
/// (a depth chunk of three 848×480 images is about 2.5 MB).
pub const RECORD_LIMIT: usize = 256 << 20;

/// Calls `visit` for every message of the recording at `path`; returns how
/// many there were. A truncated or corrupt file is an error naming it, after
/// the messages before the damage were visited.
///
/// The file is streamed: memory holds one chunk (decompressed) and a read
/// buffer, whatever the file's size. Chunk CRCs are checked where the writer
/// set them (rosbags leaves them 0).
pub fn read_messages(path: &Path, mut visit: impl FnMut(&BagMessage<'_>)) -> Result<u64, String> {
    use std::collections::HashMap;
    use std::io::Read;

    use mcap::records::Record;
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

    let file = mcap_file(path)?;
    let name = file.display();
    let mut f = std::fs::File::open(&file).map_err(|e| format!("{name}: {e}"))?;
    let options = LinearReaderOptions::default().with_validate_chunk_crcs(true).with_record_length_limit(RECORD_LIMIT);
    let mut reader = LinearReader::new_with_options(options);
    let mut schemas: HashMap<u16, String> = HashMap::new();
    // Channel id → topic, message encoding, schema id.
    let mut channels: HashMap<u16, (String, String, u16)> = HashMap::new();
    let mut n = 0u64;
    let mut bytes_read = 0u64;
    while let Some(event) = reader.next_event() {
        let event = event.map_err(|e| {
            if bytes_read == 0 || (n == 0 && channels.is_empty()) {
                format!("{name}: not an MCAP file: {e}")
            } else {
                format!("{name}: after {n} messages: {e}")
            }
        })?;
        match event {
            LinearReadEvent::ReadRequest(want) => {
                let buf = reader.insert(want);
                let got = loop {
                    match f.read(buf) {
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        r => break r.map_err(|e| format!("{name}: {e}"))?,
                    }
                };
                bytes_read += got as u64;
                reader.notify_read(got);
            }
            LinearReadEvent::Record { opcode, data } => {
                let record =
                    mcap::parse_record(opcode, data).map_err(|e| format!("{name}: after {n} messages: {e}"))?;
                match record {
                    Record::Schema { header, .. } => {
                        schemas.insert(header.id, header.name);
                    }
                    Record::Channel(c) => {
                        channels.insert(c.id, (c.topic, c.message_encoding, c.schema_id));
                    }
                    Record::Message { header, data } => {
                        let Some((topic, encoding, schema_id)) = channels.get(&header.channel_id) else {
                            return Err(format!(
                                "{name}: message {n} is on channel {} that was never announced",
                                header.channel_id
                            ));
                        };
                        visit(&BagMessage {
                            topic,
                            schema: schemas.get(schema_id).map_or("", |s| s.as_str()),
                            encoding,
                            log_time_ns: header.log_time,
                            data: &data,
                        });
                        n += 1;
                    }
                    _ => {}
                }
            }
        }
    }
    Ok(n)
}
