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

/// What the summary section says about a recording's topics.
#[derive(Clone, Debug, Default)]
pub struct TopicSummary {
    pub schema: String,
    pub encoding: String,
    /// Messages on the topic, when the file has statistics.
    pub messages: Option<u64>,
}

/// The summary section of an MCAP file (read from its end: footer, then
/// summary), or `None` when the file has none (a truncated recording, or a
/// writer that wrote no summary).
pub fn read_summary(path: &Path) -> Result<Option<mcap::Summary>, String> {
    use std::io::{Read, Seek};

    use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

    let file = mcap_file(path)?;
    let name = file.display();
    let mut f = std::fs::File::open(&file).map_err(|e| format!("{name}: {e}"))?;
    let size = f.metadata().map_err(|e| format!("{name}: {e}"))?.len();
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default().with_file_size(size).with_record_length_limit(RECORD_LIMIT),
    );
    while let Some(event) = reader.next_event() {
        // A file too damaged for its summary to be found is read linearly instead.
        let Ok(event) = event else { return Ok(None) };
        match event {
            SummaryReadEvent::ReadRequest(n) => {
                let got = f.read(reader.insert(n)).map_err(|e| format!("{name}: {e}"))?;
                reader.notify_read(got);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = f.seek(to).map_err(|e| format!("{name}: {e}"))?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// Topics of a summary with their schema names and message counts.
pub fn topics(summary: &mcap::Summary) -> std::collections::BTreeMap<String, TopicSummary> {
    summary
        .channels
        .values()
        .map(|c| {
            let messages = summary.stats.as_ref().map(|s| s.channel_message_counts.get(&c.id).copied().unwrap_or(0));
            let schema = c.schema.as_ref().map_or_else(String::new, |s| s.name.clone());
            (c.topic.clone(), TopicSummary { schema, encoding: c.message_encoding.clone(), messages })
        })
        .collect()
}

/// Calls `visit` with every message on `topic`, in file order, reading
/// only the chunks that the summary's chunk index lists for that topic.
/// `None` when the file has no usable index (read it linearly instead).
pub fn read_topic_indexed(
    path: &Path,
    summary: &mcap::Summary,
    topic: &str,
    mut visit: impl FnMut(&BagMessage<'_>),
) -> Result<Option<u64>, String> {
    use std::io::{Read, Seek, SeekFrom};

    use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions, ReadOrder};

    if summary.chunk_indexes.is_empty() {
        return Ok(None);
    }
    let file = mcap_file(path)?;
    let name = file.display();
    let mut f = std::fs::File::open(&file).map_err(|e| format!("{name}: {e}"))?;
    let options = IndexedReaderOptions::new()
        .include_topics([topic])
        .with_order(ReadOrder::File)
        .with_record_length_limit(RECORD_LIMIT);
    let Ok(mut reader) = IndexedReader::new_with_options(summary, options) else { return Ok(None) };
    let mut buf = Vec::new();
    let mut n = 0;
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| format!("{name}: {topic}: {e}"))? {
            IndexedReadEvent::ReadChunkRequest { offset, length } => {
                buf.resize(length, 0);
                f.seek(SeekFrom::Start(offset))
                    .and_then(|_| f.read_exact(&mut buf))
                    .map_err(|e| format!("{name}: {e}"))?;
                reader.insert_chunk_record_data(offset, &buf).map_err(|e| format!("{name}: {topic}: {e}"))?;
            }
            IndexedReadEvent::Message { header, data } => {
                let Some(channel) = summary.channels.get(&header.channel_id) else { continue };
                let schema = channel.schema.as_ref().map_or("", |s| s.name.as_str());
                visit(&BagMessage {
                    topic: &channel.topic,
                    schema,
                    encoding: &channel.message_encoding,
                    log_time_ns: header.log_time,
                    data,
                });
                n += 1;
            }
        }
    }
    Ok(Some(n))
}
