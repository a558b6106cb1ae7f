//! XCDR1 little-endian (the `cdr` encoding of ROS 2 messages in MCAP):
//! a 4-byte encapsulation header, then primitives aligned to their own
//! size relative to the end of that header. Strings are a u32 length
//! (including the NUL) and their bytes; sequences a u32 count and their
//! elements.
//!
//! Written by hand: images are megabytes per message and are copied in one
//! `extend_from_slice`, and decoding checks every length against the
//! buffer so that a truncated or hostile message is an error, not a panic.

/// The encapsulation header of CDR little-endian.
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Appends CDR to a reusable buffer.
#[derive(Debug, Default)]
pub struct CdrWriter {
    pub buf: Vec<u8>,
}

impl CdrWriter {
    /// Starts a message (clears the buffer, keeps its capacity).
    pub fn begin(&mut self) {
        self.buf.clear();
        self.buf.extend_from_slice(&CDR_LE);
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }
    pub fn u16(&mut self, v: u16) {
        self.align(2);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    pub fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }
    /// A `uint8[]` holding u16 values little-endian (16UC1 image data).
    pub fn u16_as_bytes(&mut self, v: &[u16]) {
        self.u32((v.len() * 2) as u32);
        self.buf.reserve(v.len() * 2);
        for x in v {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }
    pub fn f64_array(&mut self, v: &[f64]) {
        for x in v {
            self.f64(*x);
        }
    }
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        self.f64_array(v);
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    #[error("message ends at byte {at} but {need} more are needed")]
    Truncated { at: usize, need: usize },
    #[error("unsupported CDR encapsulation {0:02x?} (expected little-endian CDR)")]
    Encapsulation([u8; 4]),
    #[error("string at byte {0} is not NUL-terminated UTF-8")]
    BadString(usize),
}

/// How a message is serialised: ROS 2's CDR, or ROS 1's own format
/// (little-endian, packed without alignment, no encapsulation header,
/// strings without a NUL, and a `seq` in every std_msgs/Header).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Wire {
    #[default]
    Cdr,
    Ros1,
}

impl Wire {
    /// The wire of a bag's message encoding (`cdr` in rosbag2, `ros1` in ROS 1 bags).
    pub fn of_encoding(encoding: &str) -> Option<Wire> {
        match encoding {
            "cdr" => Some(Wire::Cdr),
            "ros1" => Some(Wire::Ros1),
            _ => None,
        }
    }
}

/// Reads CDR written as above (or ROS 1 serialisation, [`Wire::Ros1`]),
/// with bounds checks on every field.
pub struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
    wire: Wire,
}

impl<'a> CdrReader<'a> {
    pub fn new(buf: &'a [u8]) -> Result<Self, CdrError> {
        if buf.len() < 4 {
            return Err(CdrError::Truncated { at: 0, need: 4 - buf.len() });
        }
        let head = [buf[0], buf[1], buf[2], buf[3]];
        if head[0] != 0 || head[1] != 1 {
            return Err(CdrError::Encapsulation(head));
        }
        Ok(Self { buf, pos: 4, wire: Wire::Cdr })
    }

    /// A reader of `buf` in `wire`'s serialisation.
    pub fn with_wire(buf: &'a [u8], wire: Wire) -> Result<Self, CdrError> {
        match wire {
            Wire::Cdr => Self::new(buf),
            Wire::Ros1 => Ok(Self { buf, pos: 0, wire }),
        }
    }

    /// The serialisation being read.
    pub fn wire(&self) -> Wire {
        self.wire
    }

    fn align(&mut self, n: usize) {
        if self.wire == Wire::Ros1 {
            return;
        }
        let rel = self.pos - 4;
        self.pos += (n - rel % n) % n;
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], CdrError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        match end {
            Some(end) => {
                let s = &self.buf[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            None => Err(CdrError::Truncated {
                at: self.pos,
                need: n.saturating_sub(self.buf.len().saturating_sub(self.pos)),
            }),
        }
    }

    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1)?[0])
    }
    pub fn bool(&mut self) -> Result<bool, CdrError> {
        Ok(self.u8()? != 0)
    }
    #[allow(clippy::expect_used, reason = "invariants: 2 bytes")]
    pub fn u16(&mut self) -> Result<u16, CdrError> {
        self.align(2);
        Ok(u16::from_le_bytes(self.take(2)?.try_into().expect("2 bytes")))
    }
    #[allow(clippy::expect_used, reason = "invariants: 4 bytes")]
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        self.align(4);
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    #[allow(clippy::expect_used, reason = "invariants: 4 bytes")]
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        self.align(4);
        Ok(i32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    #[allow(clippy::expect_used, reason = "invariants: 8 bytes")]
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        self.align(8);
        Ok(f64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    pub fn string(&mut self) -> Result<&'a str, CdrError> {
        let n = self.u32()? as usize;
        let at = self.pos;
        let b = self.take(n)?;
        if self.wire == Wire::Ros1 {
            return std::str::from_utf8(b).map_err(|_| CdrError::BadString(at));
        }
        match b.split_last() {
            Some((0, s)) => std::str::from_utf8(s).map_err(|_| CdrError::BadString(at)),
            None => Ok(""),
            _ => Err(CdrError::BadString(at)),
        }
    }
    pub fn bytes(&mut self) -> Result<&'a [u8], CdrError> {
        let n = self.u32()? as usize;
        self.take(n)
    }
    pub fn f64_array<const N: usize>(&mut self) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for x in &mut out {
            *x = self.f64()?;
        }
        Ok(out)
    }
    pub fn f64_seq(&mut self) -> Result<Vec<f64>, CdrError> {
        let n = self.u32()? as usize;
        // Each element takes 8 bytes: reject counts the buffer cannot hold
        // before allocating.
        if n > (self.buf.len() - self.pos) / 8 + 1 {
            return Err(CdrError::Truncated { at: self.pos, need: n * 8 });
        }
        (0..n).map(|_| self.f64()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_is_relative_to_the_header_and_round_trips() {
        let mut w = CdrWriter::default();
        w.begin();
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.u16(3);
        w.bytes(&[1, 2, 3]);
        w.u32(9);
        // u8 at 0, f64 padded to 8, string len at 16, "ab\0" 20..23, u16 at 24, ...
        assert_eq!(&w.buf[4..5], &[7]);
        assert_eq!(&w.buf[12..20], &1.5f64.to_le_bytes());
        assert_eq!(&w.buf[20..24], &3u32.to_le_bytes());
        let mut r = CdrReader::new(&w.buf).unwrap();
        assert_eq!(r.u8().unwrap(), 7);
        assert_eq!(r.f64().unwrap(), 1.5);
        assert_eq!(r.string().unwrap(), "ab");
        assert_eq!(r.u16().unwrap(), 3);
        assert_eq!(r.bytes().unwrap(), &[1, 2, 3]);
        assert_eq!(r.u32().unwrap(), 9);
    }

    #[test]
    fn truncated_and_hostile_input_are_errors() {
        assert!(CdrReader::new(&[0, 1]).is_err());
        assert!(matches!(CdrReader::new(&[1, 0, 0, 0]), Err(CdrError::Encapsulation(_))));
        let mut w = CdrWriter::default();
        w.begin();
        w.bytes(&[0; 100]);
        let cut = &w.buf[..50];
        assert!(matches!(CdrReader::new(cut).unwrap().bytes(), Err(CdrError::Truncated { .. })));
        // A sequence claiming 2^32−1 doubles in a 12-byte message.
        let mut w = CdrWriter::default();
        w.begin();
        w.u32(u32::MAX);
        assert!(CdrReader::new(&w.buf).unwrap().f64_seq().is_err());
        let mut w = CdrWriter::default();
        w.begin();
        w.u32(3);
        w.buf.extend_from_slice(b"abc");
        assert!(matches!(CdrReader::new(&w.buf).unwrap().string(), Err(CdrError::BadString(_))));
    }
}
