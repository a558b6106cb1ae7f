//! Reading rosbag2 MCAP recordings (a bag folder with `metadata.yaml` and
//! its `.mcap` file, or the `.mcap` file itself): every message with its
//! topic, schema name and log time, in file order, chunks decompressed
//! (zstd, lz4) by the `mcap` crate; and ROS 1 `.bag` files the same way
//! (the `rosbag` crate; bz2 and lz4 chunks), their types named as in ROS 2
//! (`sensor_msgs/Image` → `sensor_msgs/msg/Image`) with encoding `ros1`.
//! Decoding of the messages is `ros2::decode`. Errors name the file.

use std::path::{Path, PathBuf};

/// The `.mcap` file of a bag folder, or `path` itself when it is a file.
pub fn mcap_file(path: &Path) -> Result<PathBuf, crate::InputError> {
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
        0 => Err(format!("{}: no .mcap file in the bag folder", path.display()).into()),
        n => Err(format!("{}: {n} .mcap files; split bags are not supported, give one file", path.display()).into()),
    }
}

/// Whether `file` starts as a ROS 1 bag does (`#ROSBAG V2.0`).
pub fn is_ros1_bag(file: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 13];
    std::fs::File::open(file).and_then(|mut f| f.read_exact(&mut head)).is_ok() && &head == b"#ROSBAG V2.0\n"
}

/// A ROS 1 type name as ROS 2 names it (`sensor_msgs/Image` → `sensor_msgs/msg/Image`).
pub fn ros2_type_name(ros1: &str) -> String {
    match ros1.split_once('/') {
        Some((pkg, name)) if !name.contains('/') => format!("{pkg}/msg/{name}"),
        _ => ros1.to_string(),
    }
}

/// Whether a ROS 1 bag is one of librealsense's own recordings (its
/// `/device_0/…` topics), which `pedrisk replay` plays through librealsense.
pub fn is_librealsense_bag(file: &Path) -> bool {
    let mut found = false;
    let _ = read_ros1_connections(file, |topic, _| found |= topic.starts_with("/device_"));
    found
}

fn ros1_error(file: &Path, e: impl std::fmt::Display) -> String {
    format!("{}: ROS 1 bag: {e}", file.display())
}

/// Every connection (topic, ROS 2 type name) of a ROS 1 bag, from its index.
pub fn read_ros1_connections(file: &Path, mut visit: impl FnMut(&str, &str)) -> Result<(), String> {
    use rosbag::{IndexRecord, RosBag};
    guard_ros1(file, || {
        let bag = RosBag::new(file).map_err(|e| ros1_error(file, e))?;
        for record in bag.index_records() {
            if let IndexRecord::Connection(c) = record.map_err(|e| ros1_error(file, e))? {
                visit(c.topic, &ros2_type_name(c.tp));
            }
        }
        Ok(())
    })
}

/// The `index_pos` of a ROS 1 bag's header record, checked against the
/// file's length. The `rosbag` crate slices the file at it unchecked (a
/// recording cut short, or one still being written, has its index past the
/// end or at 0), so this is read first.
fn check_ros1_header(file: &Path) -> Result<(), String> {
    use std::io::Read;
    let len = std::fs::metadata(file).map_err(|e| ros1_error(file, e))?.len();
    let mut head = Vec::new();
    std::fs::File::open(file)
        .and_then(|f| f.take(64 * 1024).read_to_end(&mut head))
        .map_err(|e| ros1_error(file, e))?;
    let u32_at = |at: usize| head.get(at..at + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
    // "#ROSBAG V2.0\n", then the header record: u32 length, fields (u32 length, name=value).
    let header_len = u32_at(13).ok_or_else(|| ros1_error(file, "cut short in its header"))?;
    let fields = head.get(17..17 + header_len).ok_or_else(|| ros1_error(file, "cut short in its header"))?;
    let mut at = 0;
    let mut index_pos = None;
    while at + 4 <= fields.len() {
        let n = u32::from_le_bytes([fields[at], fields[at + 1], fields[at + 2], fields[at + 3]]) as usize;
        let field = fields.get(at + 4..at + 4 + n).ok_or_else(|| ros1_error(file, "malformed header"))?;
        if let Some(v) = field.strip_prefix(b"index_pos=")
            && v.len() == 8
        {
            index_pos = Some(u64::from_le_bytes([v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7]]));
        }
        at += 4 + n;
    }
    match index_pos {
        Some(p) if p > 17 && p <= len => Ok(()),
        Some(0) => Err(ros1_error(file, "it has no index (still being recorded, or not closed): `rosbag reindex` it")),
        Some(p) => Err(ros1_error(
            file,
            format!("its index is at byte {p} but the file has {len}: cut short (`rosbag reindex` may recover it)"),
        )),
        None => Err(ros1_error(file, "no index_pos in its header")),
    }
}

/// The `rosbag` crate parses untrusted bytes: its header is checked first
/// ([`check_ros1_header`]), and a panic left in it is turned into an error
/// naming the file, never a crash of the replay.
fn guard_ros1<T>(file: &Path, f: impl FnOnce() -> Result<T, String>) -> Result<T, String> {
    check_ros1_header(file)?;
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
        .unwrap_or_else(|_| Err(ros1_error(file, "malformed data (the bag reader stopped on it)")))
}

/// [`read_messages`] of a ROS 1 bag: chunks in file order, messages in each
/// as recorded.
pub fn read_ros1_messages(file: &Path, mut visit: impl FnMut(&BagMessage<'_>)) -> Result<u64, String> {
    use std::collections::HashMap;

    use rosbag::{ChunkRecord, MessageRecord, RosBag};
    guard_ros1(file, || {
        let bag = RosBag::new(file).map_err(|e| ros1_error(file, e))?;
        let mut connections: HashMap<u32, (String, String)> = HashMap::new();
        let mut n = 0;
        for record in bag.chunk_records() {
            let ChunkRecord::Chunk(chunk) = record.map_err(|e| ros1_error(file, e))? else { continue };
            for message in chunk.messages() {
                match message.map_err(|e| ros1_error(file, e))? {
                    MessageRecord::Connection(c) => {
                        connections.insert(c.id, (c.topic.to_string(), ros2_type_name(c.tp)));
                    }
                    MessageRecord::MessageData(m) => {
                        if let Some((topic, schema)) = connections.get(&m.conn_id) {
                            visit(&BagMessage { topic, schema, encoding: "ros1", log_time_ns: m.time, data: m.data });
                            n += 1;
                        }
                    }
                }
            }
        }
        Ok(n)
    })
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
pub fn read_messages(path: &Path, visit: impl FnMut(&BagMessage<'_>)) -> Result<u64, crate::InputError> {
    let file = mcap_file(path)?;
    if is_ros1_bag(&file) {
        return Ok(read_ros1_messages(&file, visit)?);
    }
    let f = std::fs::File::open(&file).map_err(|e| format!("{}: {e}", file.display()))?;
    // The reader asks for each record header and each zstd block apart
    // (about 90 reads per frame of three images, most under 64 bytes).
    let f = std::io::BufReader::with_capacity(1 << 20, f);
    Ok(read_messages_from(&file.display().to_string(), f, visit)?)
}

/// [`read_messages`] from any reader; `name` is what errors call it.
pub fn read_messages_from(
    name: &str,
    mut f: impl std::io::Read,
    mut visit: impl FnMut(&BagMessage<'_>),
) -> Result<u64, String> {
    use std::collections::HashMap;

    use mcap::records::Record;
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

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
                use mcap::records::op;
                if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
                    continue;
                }
                if !record_fits(opcode, data) {
                    return Err(format!("{name}: after {n} messages: a corrupt record (opcode {opcode:#04x})"));
                }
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
    let file = mcap_file(path).map_err(|e| e.0)?;
    // A ROS 1 bag has no MCAP summary: it is read in one linear pass.
    if is_ros1_bag(&file) {
        return Ok(None);
    }
    let f = std::fs::File::open(&file).map_err(|e| format!("{}: {e}", file.display()))?;
    read_summary_from(&file.display().to_string(), f)
}

/// [`read_summary`] from any seekable reader. Every record is checked
/// before the `mcap` crate parses it: its parser trusts the length prefixes
/// of strings and allocates them up front (a fuzzed file asked for 4 GiB).
#[allow(clippy::expect_used, reason = "invariants: 8 bytes")]
pub fn read_summary_from(
    name: &str,
    mut f: impl std::io::Read + std::io::Seek,
) -> Result<Option<mcap::Summary>, String> {
    use std::io::SeekFrom;
    use std::sync::Arc;

    use mcap::records::{Record, op};

    // Footer record (opcode, length, summary start, summary offset start, CRC) and the magic.
    const FOOTER: u64 = 1 + 8 + 8 + 8 + 4;
    let io = |e: std::io::Error| format!("{name}: {e}");
    let size = f.seek(SeekFrom::End(0)).map_err(io)?;
    if size < FOOTER + 8 + 8 {
        return Ok(None);
    }
    let mut tail = [0u8; (FOOTER + 8) as usize];
    f.seek(SeekFrom::Start(size - FOOTER - 8)).map_err(io)?;
    f.read_exact(&mut tail).map_err(io)?;
    if tail[..1] != [op::FOOTER] || tail[FOOTER as usize..] != mcap::MAGIC[..] {
        return Ok(None);
    }
    let summary_start = u64::from_le_bytes(tail[9..17].try_into().expect("8 bytes"));
    let summary_end = size - FOOTER - 8;
    if summary_start == 0 || summary_start < 8 || summary_start > summary_end {
        return Ok(None);
    }
    let len = summary_end - summary_start;
    if len > RECORD_LIMIT as u64 {
        return Ok(None);
    }
    let mut bytes = vec![0u8; len as usize];
    f.seek(SeekFrom::Start(summary_start)).map_err(io)?;
    f.read_exact(&mut bytes).map_err(io)?;

    let mut summary = mcap::Summary::default();
    let mut channels = Vec::new();
    let mut at = 0usize;
    while at < bytes.len() {
        let Some(head) = bytes.get(at..at + 9) else { return Ok(None) };
        let opcode = head[0];
        let body_len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        let Some(body) = usize::try_from(body_len).ok().and_then(|l| bytes.get(at + 9..(at + 9).checked_add(l)?))
        else {
            return Ok(None);
        };
        at += 9 + body.len();
        if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::CHUNK_INDEX | op::STATISTICS) {
            continue;
        }
        if !record_fits(opcode, body) {
            return Ok(None);
        }
        let Ok(record) = mcap::parse_record(opcode, body) else { return Ok(None) };
        match record {
            Record::Schema { header, data } => {
                let schema = mcap::Schema {
                    id: header.id,
                    name: header.name,
                    encoding: header.encoding,
                    data: std::borrow::Cow::Owned(data.into_owned()),
                };
                summary.schemas.insert(schema.id, Arc::new(schema));
            }
            Record::Channel(c) => channels.push(c),
            Record::ChunkIndex(c) => summary.chunk_indexes.push(c),
            Record::Statistics(s) => summary.stats = Some(s),
            _ => {}
        }
    }
    for c in channels {
        let schema = summary.schemas.get(&c.schema_id).cloned();
        if c.schema_id != 0 && schema.is_none() {
            return Ok(None);
        }
        let channel = mcap::Channel {
            id: c.id,
            topic: c.topic,
            schema,
            message_encoding: c.message_encoding,
            metadata: c.metadata,
        };
        summary.channels.insert(channel.id, Arc::new(channel));
    }
    Ok(Some(summary))
}

/// Whether every length-prefixed string, byte field and map of a record
/// lies inside the record, for the records whose parsing allocates by a
/// length prefix. Layouts are the MCAP spec's.
#[allow(clippy::expect_used, reason = "invariants: 4 bytes")]
fn record_fits(opcode: u8, body: &[u8]) -> bool {
    use mcap::records::op;

    #[derive(Clone, Copy)]
    enum F {
        Fixed(usize),
        Str,
        Bytes32,
        StrMap,
        /// A map or array of fixed-size entries: its byte length must be a
        /// whole number of them, or the crate's parser reads past it and
        /// every later field from the wrong place.
        Map(usize),
    }
    use F::*;
    let layout: &[F] = match opcode {
        op::HEADER => &[Str, Str],
        op::SCHEMA => &[Fixed(2), Str, Str, Bytes32],
        op::CHANNEL => &[Fixed(4), Str, Str, StrMap],
        op::MESSAGE => &[Fixed(22)],
        op::CHUNK => &[Fixed(28), Str, Fixed(8)],
        op::ATTACHMENT => &[Fixed(16), Str, Str],
        op::CHUNK_INDEX => &[Fixed(32), Map(10), Fixed(8), Str, Fixed(16)],
        op::ATTACHMENT_INDEX => &[Fixed(40), Str, Str],
        op::METADATA => &[Str, StrMap],
        op::METADATA_INDEX => &[Fixed(16), Str],
        op::STATISTICS => &[Fixed(42), Map(10)],
        op::MESSAGE_INDEX => &[Fixed(2), Map(16)],
        _ => &[],
    };
    let u32_at = |at: usize| body.get(at..at + 4).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize);
    let mut at = 0usize;
    for field in layout {
        let next = match *field {
            Fixed(n) => Some(at + n),
            Str | Bytes32 => u32_at(at).and_then(|n| (at + 4).checked_add(n)),
            Map(entry) => u32_at(at).filter(|n| n % entry == 0).and_then(|n| (at + 4).checked_add(n)),
            StrMap => u32_at(at).and_then(|n| {
                let end = (at + 4).checked_add(n)?;
                // Each key and value is a string inside the map.
                let mut p = at + 4;
                while p < end {
                    p = (p + 4).checked_add(u32_at(p)?)?;
                }
                (p == end).then_some(end)
            }),
        };
        match next {
            Some(n) if n <= body.len() => at = n,
            _ => return false,
        }
    }
    true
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
    visit: impl FnMut(&BagMessage<'_>),
) -> Result<Option<u64>, String> {
    let file = mcap_file(path).map_err(|e| e.0)?;
    let f = std::fs::File::open(&file).map_err(|e| format!("{}: {e}", file.display()))?;
    read_topic_indexed_from(&file.display().to_string(), f, summary, topic, visit)
}

/// [`read_topic_indexed`] from any seekable reader.
pub fn read_topic_indexed_from(
    name: &str,
    mut f: impl std::io::Read + std::io::Seek,
    summary: &mcap::Summary,
    topic: &str,
    mut visit: impl FnMut(&BagMessage<'_>),
) -> Result<Option<u64>, String> {
    use std::io::SeekFrom;

    use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions, ReadOrder};

    if summary.chunk_indexes.is_empty() {
        return Ok(None);
    }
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
                if length > RECORD_LIMIT {
                    return Err(format!("{name}: {topic}: chunk of {length} bytes at {offset} is corrupt"));
                }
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

#[cfg(test)]
mod tests {
    use std::io::Cursor;

    use super::*;

    fn seed(name: &str) -> Vec<u8> {
        std::fs::read(format!("{}/../fuzz/seeds/mcap_recording/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
    }

    /// The fuzz seeds, written by the Python `mcap` package with zstd, lz4
    /// and uncompressed chunks, read by all three paths alike.
    #[test]
    fn files_of_an_independent_writer_read_with_every_compression() {
        for c in ["zstd", "lz4", "none"] {
            let bytes = seed(&format!("tiny_{c}.mcap"));
            let mut seen = Vec::new();
            let n =
                read_messages_from(c, Cursor::new(&bytes), |m| seen.push((m.topic.to_string(), m.schema.to_string())))
                    .unwrap();
            assert_eq!(n, 7, "{c}");
            assert!(seen.contains(&("/camera/center/depth/image_rect_raw".into(), "sensor_msgs/msg/Image".into())));
            let summary = read_summary_from(c, Cursor::new(&bytes)).unwrap().expect("the file has a summary");
            let t = topics(&summary);
            assert_eq!(t["/camera/center/imu"].schema, "sensor_msgs/msg/Imu");
            assert_eq!(t["/camera/center/depth/image_rect_raw"].messages, Some(2));
            let mut images = (0u32, 0u16);
            let got =
                read_topic_indexed_from(c, Cursor::new(&bytes), &summary, "/camera/center/depth/image_rect_raw", |m| {
                    let mut img = crate::ros2::decode::ImageU16::default();
                    crate::ros2::decode::image_u16(m.data, &mut img).unwrap();
                    images.0 += 1;
                    images.1 = img.data[1];
                })
                .unwrap();
            assert_eq!((got, images.0), (Some(2), 2), "{c}");
            // The seed's second frame: 37 + 900 + 1.
            assert_eq!(images.1, 938);
        }
    }

    /// Found by the fuzzer: records whose strings claim 4 GiB, in the data
    /// and in the summary section. The reader refuses them instead of
    /// allocating (the process would abort).
    #[test]
    fn a_string_longer_than_its_record_is_refused() {
        let bytes = seed("regression-oom-string-length.mcap");
        let r = read_messages_from("regression", Cursor::new(&bytes), |_| {});
        assert!(r.is_err(), "{r:?}");
        let _ = read_summary_from("regression", Cursor::new(&bytes)).unwrap();
        for name in ["regression-oom-chunk-in-summary.mcap", "regression-oom-map-length.mcap"] {
            let bytes = seed(name);
            if let Some(summary) = read_summary_from("regression", Cursor::new(&bytes)).unwrap() {
                let _ = read_topic_indexed_from("regression", Cursor::new(&bytes), &summary, "/tf_static", |_| {});
            }
            let _ = read_messages_from("regression", Cursor::new(&bytes), |_| {});
        }
        let schema = [&3u16.to_le_bytes()[..], &u32::MAX.to_le_bytes()[..], b"x"].concat();
        assert!(!record_fits(mcap::records::op::SCHEMA, &schema));
        let ok =
            [&3u16.to_le_bytes()[..], &1u32.to_le_bytes(), b"x", &0u32.to_le_bytes(), &0u32.to_le_bytes()].concat();
        assert!(record_fits(mcap::records::op::SCHEMA, &ok));
    }
}
