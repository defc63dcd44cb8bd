//! A lab's earlier recordings: ROS 1 bags (format 2.0) and ROS 2 MCAP files (CDR), read into
//! their messages with the few message types `deixis import` converts (`sensor_msgs/Image`,
//! `sensor_msgs/CameraInfo`, `audio_common_msgs/AudioData` and `AudioDataStamped`).
//!
//! A bag is a sequence of records (`header_len`, header fields `name=value`, `data_len`, data);
//! messages and their connections sit in chunks, uncompressed or LZ4 (what `rosbag record
//! --lz4` writes). ROS 1 messages are packed little-endian; CDR aligns each primitive to its
//! size, counted from the end of the 4-byte encapsulation header.

use std::collections::BTreeMap;
use std::io::Read;

/// Why a file could not be read as a ROS recording.
#[derive(Debug, thiserror::Error)]
pub enum RosError {
    /// The file is not what it should be, at a byte offset.
    #[error("{what} at byte {offset}")]
    Malformed {
        /// What is wrong.
        what: String,
        /// Where (in the file, or in the chunk for records inside one).
        offset: usize,
    },
    /// A message does not decode as its type.
    #[error("{topic} ({datatype}) message at {time_ns} ns: {what}")]
    Message {
        /// The topic.
        topic: String,
        /// Its type.
        datatype: String,
        /// The message's time.
        time_ns: u64,
        /// What is wrong.
        what: String,
    },
    /// Something this reader does not read.
    #[error("{0}")]
    Unsupported(String),
}

/// How a message is serialised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wire {
    /// ROS 1: packed little-endian.
    Ros1,
    /// ROS 2: CDR with its encapsulation header.
    Cdr,
}

/// One message of a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct RosMessage {
    /// Topic.
    pub topic: String,
    /// Type (`sensor_msgs/Image`; ROS 2's `sensor_msgs/msg/Image` is given the same way).
    pub datatype: String,
    /// When it was recorded, ns.
    pub time_ns: u64,
    /// Serialised message.
    pub data: Vec<u8>,
    /// Its serialisation.
    pub wire: Wire,
}

const BAG_MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// Whether `bytes` is a ROS 1 bag.
pub fn is_bag(bytes: &[u8]) -> bool {
    bytes.starts_with(BAG_MAGIC)
}

fn malformed(what: impl Into<String>, offset: usize) -> RosError {
    RosError::Malformed {
        what: what.into(),
        offset,
    }
}

fn u32_at(bytes: &[u8], at: usize) -> Option<u32> {
    bytes
        .get(at..at + 4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// A record: its header fields and data.
struct Record<'a> {
    fields: BTreeMap<&'a str, &'a [u8]>,
    data: &'a [u8],
    offset: usize,
}

impl Record<'_> {
    fn op(&self) -> Option<u8> {
        self.fields.get("op").and_then(|v| v.first().copied())
    }
    fn u32(&self, name: &str) -> Result<u32, RosError> {
        self.fields
            .get(name)
            .and_then(|v| u32_at(v, 0))
            .ok_or_else(|| malformed(format!("record without its {name} field"), self.offset))
    }
    fn text(&self, name: &str) -> Option<String> {
        self.fields
            .get(name)
            .map(|v| String::from_utf8_lossy(v).into_owned())
    }
}

/// The records in `bytes` from `at` on.
fn records(bytes: &[u8], mut at: usize) -> Result<Vec<Record<'_>>, RosError> {
    let mut out = Vec::new();
    while at < bytes.len() {
        let start = at;
        let cut = || malformed("record cut short (the bag may be truncated)", start);
        let header_len = u32_at(bytes, at).ok_or_else(cut)? as usize;
        let header = bytes.get(at + 4..at + 4 + header_len).ok_or_else(cut)?;
        at += 4 + header_len;
        let data_len = u32_at(bytes, at).ok_or_else(cut)? as usize;
        let data = bytes.get(at + 4..at + 4 + data_len).ok_or_else(cut)?;
        at += 4 + data_len;
        let mut fields = BTreeMap::new();
        let mut h = 0;
        while h < header.len() {
            let len = u32_at(header, h).ok_or_else(|| malformed("header field cut short", start))?
                as usize;
            let field = header
                .get(h + 4..h + 4 + len)
                .ok_or_else(|| malformed("header field cut short", start))?;
            let eq = field
                .iter()
                .position(|b| *b == b'=')
                .ok_or_else(|| malformed("header field without '='", start))?;
            let name = std::str::from_utf8(&field[..eq])
                .map_err(|_| malformed("header field name is not text", start))?;
            fields.insert(name, &field[eq + 1..]);
            h += 4 + len;
        }
        out.push(Record {
            fields,
            data,
            offset: start,
        });
    }
    Ok(out)
}

/// Connection header fields (`topic`, `type`, ...) from a connection record's data.
fn connection_fields(data: &[u8], offset: usize) -> Result<BTreeMap<String, String>, RosError> {
    let mut out = BTreeMap::new();
    let mut h = 0;
    while h < data.len() {
        let len = u32_at(data, h).ok_or_else(|| malformed("connection field cut short", offset))?
            as usize;
        let field = data
            .get(h + 4..h + 4 + len)
            .ok_or_else(|| malformed("connection field cut short", offset))?;
        if let Some(eq) = field.iter().position(|b| *b == b'=') {
            out.insert(
                String::from_utf8_lossy(&field[..eq]).into_owned(),
                String::from_utf8_lossy(&field[eq + 1..]).into_owned(),
            );
        }
        h += 4 + len;
    }
    Ok(out)
}

/// Every message of a ROS 1 bag, in the order recorded (by time, then file order).
pub fn read_bag(bytes: &[u8]) -> Result<Vec<RosMessage>, RosError> {
    if !is_bag(bytes) {
        return Err(malformed("not a ROS 1 bag (no #ROSBAG V2.0 line)", 0));
    }
    let mut connections: BTreeMap<u32, (String, String)> = BTreeMap::new();
    let mut raw: Vec<(u32, u64, Vec<u8>)> = Vec::new();
    let mut take = |rs: Vec<Record<'_>>,
                    connections: &mut BTreeMap<u32, (String, String)>|
     -> Result<(), RosError> {
        for r in rs {
            match r.op() {
                Some(0x07) => {
                    let conn = r.u32("conn")?;
                    let f = connection_fields(r.data, r.offset)?;
                    let topic = f
                        .get("topic")
                        .cloned()
                        .or_else(|| r.text("topic"))
                        .unwrap_or_default();
                    let datatype = f.get("type").cloned().unwrap_or_default();
                    connections.insert(conn, (topic, datatype));
                }
                Some(0x02) => {
                    let conn = r.u32("conn")?;
                    let time = r
                        .fields
                        .get("time")
                        .filter(|t| t.len() == 8)
                        .ok_or_else(|| malformed("message without its time", r.offset))?;
                    let (sec, nsec) = (u32_at(time, 0).unwrap_or(0), u32_at(time, 4).unwrap_or(0));
                    raw.push((
                        conn,
                        u64::from(sec) * 1_000_000_000 + u64::from(nsec),
                        r.data.to_vec(),
                    ));
                }
                _ => {}
            }
        }
        Ok(())
    };
    for r in records(bytes, BAG_MAGIC.len())? {
        if r.op() != Some(0x05) {
            take(vec![r], &mut connections)?;
            continue;
        }
        let compression = r.text("compression").unwrap_or_default();
        let size = r.u32("size")? as usize;
        let inner = match compression.as_str() {
            "none" => r.data.to_vec(),
            "lz4" => {
                // Grown as the data comes, not reserved from the header: a hostile size (up
                // to 4 GiB) must not allocate, and a chunk that inflates past its size is
                // cut one byte over it and refused below.
                let mut out = Vec::new();
                lz4::Decoder::new(r.data)
                    .and_then(|d| d.take(size as u64 + 1).read_to_end(&mut out))
                    .map_err(|e| malformed(format!("LZ4 chunk: {e}"), r.offset))?;
                out
            }
            other => {
                return Err(RosError::Unsupported(format!(
                    "chunk at byte {} is compressed with {other:?}; this reader takes uncompressed and LZ4 bags (`rosbag compress --lz4 BAG`)",
                    r.offset
                )))
            }
        };
        if inner.len() != size {
            return Err(malformed(
                format!("chunk holds {} bytes, its header says {size}", inner.len()),
                r.offset,
            ));
        }
        take(records(&inner, 0)?, &mut connections)?;
    }
    let mut out = Vec::with_capacity(raw.len());
    for (conn, time_ns, data) in raw {
        let (topic, datatype) = connections.get(&conn).cloned().ok_or_else(|| {
            malformed(
                format!("message on connection {conn}, which the bag never declares"),
                0,
            )
        })?;
        out.push(RosMessage {
            topic,
            datatype,
            time_ns,
            data,
            wire: Wire::Ros1,
        });
    }
    out.sort_by_key(|m| m.time_ns);
    Ok(out)
}

/// Every CDR message of a ROS 2 MCAP file (and any other of its messages, as they are).
pub fn read_ros2_mcap(bytes: &[u8]) -> Result<Vec<RosMessage>, RosError> {
    let mut out = Vec::new();
    let stream = mcap::MessageStream::new(bytes).map_err(|e| malformed(e.to_string(), 0))?;
    for m in stream {
        let m = m.map_err(|e| {
            malformed(
                format!("{e} (a cut file reads up to the cut with `deixis recover`)"),
                0,
            )
        })?;
        let datatype = m
            .channel
            .schema
            .as_ref()
            .map_or_else(String::new, |s| s.name.replace("/msg/", "/"));
        let wire = if m.channel.message_encoding == "cdr" {
            Wire::Cdr
        } else if m.channel.message_encoding == "ros1" {
            Wire::Ros1
        } else {
            continue;
        };
        out.push(RosMessage {
            topic: m.channel.topic.clone(),
            datatype,
            time_ns: m.log_time,
            data: m.data.into_owned(),
            wire,
        });
    }
    out.sort_by_key(|m| m.time_ns);
    Ok(out)
}

/// Reads the fields of one serialised message.
struct Fields<'a> {
    data: &'a [u8],
    at: usize,
    /// CDR alignment origin (after the encapsulation header); `None` for ROS 1.
    origin: Option<usize>,
}

impl<'a> Fields<'a> {
    fn new(data: &'a [u8], wire: Wire) -> Result<Self, String> {
        match wire {
            Wire::Ros1 => Ok(Self {
                data,
                at: 0,
                origin: None,
            }),
            Wire::Cdr => {
                match data.get(..4) {
                    // CDR little-endian (XCDR1), with or without options.
                    Some([0, 1, _, _]) => Ok(Self {
                        data,
                        at: 4,
                        origin: Some(4),
                    }),
                    Some([0, 0, _, _]) => Err("big-endian CDR is not read".into()),
                    _ => Err("no CDR encapsulation header".into()),
                }
            }
        }
    }

    fn align(&mut self, n: usize) {
        if let Some(origin) = self.origin {
            let off = (self.at - origin) % n;
            if off != 0 {
                self.at += n - off;
            }
        }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let s = self
            .data
            .get(self.at..self.at + n)
            .ok_or_else(|| format!("cut short at byte {} (wanted {n} more)", self.at))?;
        self.at += n;
        Ok(s)
    }

    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }

    fn u32(&mut self) -> Result<u32, String> {
        self.align(4);
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn f64(&mut self) -> Result<f64, String> {
        self.align(8);
        let b = self.take(8)?;
        Ok(f64::from_le_bytes(b.try_into().map_err(|_| "f64")?))
    }

    fn string(&mut self) -> Result<String, String> {
        let n = self.u32()? as usize;
        let mut b = self.take(n)?;
        // CDR strings end with a NUL that the length counts.
        if self.origin.is_some() {
            b = b.strip_suffix(&[0]).unwrap_or(b);
        }
        String::from_utf8(b.to_vec()).map_err(|_| "a string that is not UTF-8".into())
    }

    fn bytes(&mut self) -> Result<&'a [u8], String> {
        let n = self.u32()? as usize;
        self.take(n)
    }

    /// `std_msgs/Header`: its stamp (ns) and frame id. ROS 1's carries a sequence number first.
    fn header(&mut self) -> Result<(u64, String), String> {
        if self.origin.is_none() {
            self.u32()?;
        }
        let sec = self.u32()?;
        let nsec = self.u32()?;
        let frame_id = self.string()?;
        Ok((u64::from(sec) * 1_000_000_000 + u64::from(nsec), frame_id))
    }
}

/// A `sensor_msgs/Image`.
#[derive(Clone, Debug, PartialEq)]
pub struct RosImage {
    /// Header stamp, ns.
    pub stamp_ns: u64,
    /// Frame id.
    pub frame_id: String,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`rgb8`, `bgr8`, `16UC1`, `32FC1`, ...).
    pub encoding: String,
    /// Big-endian pixel data.
    pub is_bigendian: bool,
    /// Bytes per row.
    pub step: u32,
    /// Pixels.
    pub data: Vec<u8>,
}

/// A `sensor_msgs/CameraInfo`'s pinhole part.
#[derive(Clone, Debug, PartialEq)]
pub struct RosCameraInfo {
    /// Header stamp, ns.
    pub stamp_ns: u64,
    /// Frame id.
    pub frame_id: String,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// The intrinsic matrix, row-major.
    pub k: [f64; 9],
}

/// Audio: `audio_common_msgs/AudioData` (no stamp) or `AudioDataStamped`.
#[derive(Clone, Debug, PartialEq)]
pub struct RosAudio {
    /// Header stamp, ns (stamped messages only).
    pub stamp_ns: Option<u64>,
    /// Samples as sent.
    pub data: Vec<u8>,
}

fn decode_with<T>(
    m: &RosMessage,
    f: impl FnOnce(&mut Fields<'_>) -> Result<T, String>,
) -> Result<T, RosError> {
    let err = |what: String| RosError::Message {
        topic: m.topic.clone(),
        datatype: m.datatype.clone(),
        time_ns: m.time_ns,
        what,
    };
    let mut fields = Fields::new(&m.data, m.wire).map_err(err)?;
    f(&mut fields).map_err(err)
}

impl RosImage {
    /// Decodes a `sensor_msgs/Image`.
    pub fn decode(m: &RosMessage) -> Result<Self, RosError> {
        decode_with(m, |f| {
            let (stamp_ns, frame_id) = f.header()?;
            let height = f.u32()?;
            let width = f.u32()?;
            let encoding = f.string()?;
            let is_bigendian = f.u8()? != 0;
            let step = f.u32()?;
            let data = f.bytes()?.to_vec();
            if (step as usize).saturating_mul(height as usize) > data.len() {
                return Err(format!(
                    "{width} x {height} image with step {step} needs {} bytes, has {}",
                    step as usize * height as usize,
                    data.len()
                ));
            }
            Ok(Self {
                stamp_ns,
                frame_id,
                height,
                width,
                encoding,
                is_bigendian,
                step,
                data,
            })
        })
    }
}

impl RosCameraInfo {
    /// Decodes a `sensor_msgs/CameraInfo` (up to its intrinsic matrix).
    pub fn decode(m: &RosMessage) -> Result<Self, RosError> {
        decode_with(m, |f| {
            let (stamp_ns, frame_id) = f.header()?;
            let height = f.u32()?;
            let width = f.u32()?;
            let _model = f.string()?;
            let d = f.u32()? as usize;
            for _ in 0..d {
                f.f64()?;
            }
            let mut k = [0.0; 9];
            for v in &mut k {
                *v = f.f64()?;
            }
            Ok(Self {
                stamp_ns,
                frame_id,
                height,
                width,
                k,
            })
        })
    }
}

impl RosAudio {
    /// Decodes `audio_common_msgs/AudioData` or `AudioDataStamped` (by the message's type).
    pub fn decode(m: &RosMessage) -> Result<Self, RosError> {
        let stamped = m.datatype.ends_with("AudioDataStamped");
        decode_with(m, |f| {
            let stamp_ns = if stamped { Some(f.header()?.0) } else { None };
            Ok(Self {
                stamp_ns,
                data: f.bytes()?.to_vec(),
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(out: &mut Vec<u8>, name: &str, value: &[u8]) {
        out.extend_from_slice(&((name.len() + 1 + value.len()) as u32).to_le_bytes());
        out.extend_from_slice(name.as_bytes());
        out.push(b'=');
        out.extend_from_slice(value);
    }

    fn record(out: &mut Vec<u8>, fields: &[(&str, &[u8])], data: &[u8]) {
        let mut h = Vec::new();
        for (n, v) in fields {
            field(&mut h, n, v);
        }
        out.extend_from_slice(&(h.len() as u32).to_le_bytes());
        out.extend_from_slice(&h);
        out.extend_from_slice(&(data.len() as u32).to_le_bytes());
        out.extend_from_slice(data);
    }

    #[test]
    fn a_cut_or_foreign_bag_says_where() {
        let mut bag = BAG_MAGIC.to_vec();
        let mut conn = Vec::new();
        field(&mut conn, "topic", b"/cam/image_raw");
        field(&mut conn, "type", b"sensor_msgs/Image");
        record(
            &mut bag,
            &[("op", &[7]), ("conn", &0u32.to_le_bytes())],
            &conn,
        );
        let mut time = 5u32.to_le_bytes().to_vec();
        time.extend_from_slice(&7u32.to_le_bytes());
        record(
            &mut bag,
            &[("op", &[2]), ("conn", &0u32.to_le_bytes()), ("time", &time)],
            b"xyz",
        );
        let all = read_bag(&bag).unwrap();
        assert_eq!(all.len(), 1);
        assert_eq!(all[0].topic, "/cam/image_raw");
        assert_eq!(all[0].time_ns, 5_000_000_007);
        let e = RosImage::decode(&all[0]).unwrap_err().to_string();
        assert!(
            e.starts_with("/cam/image_raw (sensor_msgs/Image) message at 5000000007 ns: cut short"),
            "{e}"
        );
        let e = read_bag(&bag[..bag.len() - 2]).unwrap_err().to_string();
        assert!(e.contains("cut short") && e.contains("at byte"), "{e}");
        assert!(read_bag(b"not a bag").is_err());
        let mut bz = BAG_MAGIC.to_vec();
        record(
            &mut bz,
            &[
                ("op", &[5]),
                ("compression", b"bz2"),
                ("size", &3u32.to_le_bytes()),
            ],
            b"abc",
        );
        let e = read_bag(&bz).unwrap_err().to_string();
        assert!(e.contains("\"bz2\"") && e.contains("--lz4"), "{e}");
    }

    #[test]
    fn cdr_aligns_from_the_encapsulation_header() {
        // A stamped audio message: header {stamp {sec, nanosec}, frame_id "m"}, data [1, 2, 3].
        let mut d = vec![0, 1, 0, 0];
        d.extend_from_slice(&3u32.to_le_bytes());
        d.extend_from_slice(&9u32.to_le_bytes());
        d.extend_from_slice(&2u32.to_le_bytes());
        d.extend_from_slice(b"m\0");
        d.extend_from_slice(&[0, 0]); // padding to 4
        d.extend_from_slice(&3u32.to_le_bytes());
        d.extend_from_slice(&[1, 2, 3]);
        let m = RosMessage {
            topic: "/audio".into(),
            datatype: "audio_common_msgs/AudioDataStamped".into(),
            time_ns: 0,
            data: d,
            wire: Wire::Cdr,
        };
        let a = RosAudio::decode(&m).unwrap();
        assert_eq!(a.stamp_ns, Some(3_000_000_009));
        assert_eq!(a.data, [1, 2, 3]);
    }
}
