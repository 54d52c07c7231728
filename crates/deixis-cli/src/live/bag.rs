//! `--mcap FILE`: the session as a ROS 2 bag in MCAP (the storage of
//! rosbag2 since ROS 2 Iron, read by `ros2 bag play`, Foxglove and the
//! `mcap` libraries): messages CDR-encoded, schemas as ROS 2 `.msg` text.
//!
//! | topic | type | what |
//! |---|---|---|
//! | `/deixis/events` | `std_msgs/msg/String` | every event, its JSON line |
//! | `/deixis/frame` | `std_msgs/msg/String` | each processed frame's observation-log line: the skeletons (BODY_25), the window boxes, the map points, the camera's SLAM pose |
//! | `/deixis/target/camera` | `geometry_msgs/msg/PointStamped` | the decided window's centre, `camera_optical_frame` (x right, y down, z ahead), m |
//! | `/deixis/target/world` | `geometry_msgs/msg/PointStamped` | the same in the SLAM's map, `deixis_map`, m |
//! | `/deixis/target/body` | `geometry_msgs/msg/PointStamped` | the same in `base_link` (REP 103: x ahead, y left, z up), m |
//! | `/deixis/setpoint/body` | `geometry_msgs/msg/PointStamped` | the stand-off point, `base_link`, m |
//! | `/camera/image/compressed` | `sensor_msgs/msg/CompressedImage` | with `--mcap-images`: each processed frame as the live view draws it, half size, JPEG |

use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

const TIME: &str = "================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

const HEADER: &str = "================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
";

fn point_stamped_schema() -> String {
    format!(
        "std_msgs/Header header\ngeometry_msgs/Point point\n{HEADER}{TIME}================================================================================\nMSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
    )
}

fn compressed_image_schema() -> String {
    format!("std_msgs/Header header\nstring format\nuint8[] data\n{HEADER}{TIME}")
}

/// A little-endian CDR message (XCDR1, as ROS 2's default middleware
/// writes): the encapsulation header, then each field at its alignment
/// counted from the end of the header.
pub struct Cdr(Vec<u8>);

impl Cdr {
    /// An empty message.
    pub fn new() -> Cdr {
        Cdr(vec![0x00, 0x01, 0x00, 0x00])
    }

    fn align(&mut self, n: usize) {
        while (self.0.len() - 4) % n != 0 {
            self.0.push(0);
        }
    }

    fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }

    fn i32(&mut self, v: i32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }

    fn f64(&mut self, v: f64) {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
    }

    /// A string: its length with the terminating NUL, the bytes, the NUL.
    fn string(&mut self, s: &str) {
        self.u32(u32::try_from(s.len() + 1).unwrap_or(u32::MAX));
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }

    fn bytes(&mut self, b: &[u8]) {
        self.u32(u32::try_from(b.len()).unwrap_or(u32::MAX));
        self.0.extend_from_slice(b);
    }

    /// A `std_msgs/Header`.
    fn header(&mut self, stamp_ns: u64, frame: &str) {
        self.i32(i32::try_from(stamp_ns / 1_000_000_000).unwrap_or(i32::MAX));
        self.u32((stamp_ns % 1_000_000_000) as u32);
        self.string(frame);
    }

    /// The encoded message.
    pub fn into_bytes(self) -> Vec<u8> {
        self.0
    }
}

impl Default for Cdr {
    fn default() -> Self {
        Cdr::new()
    }
}

/// A `std_msgs/msg/String`.
pub fn string_msg(s: &str) -> Vec<u8> {
    let mut c = Cdr::new();
    c.string(s);
    c.into_bytes()
}

/// A `geometry_msgs/msg/PointStamped`.
pub fn point_msg(stamp_ns: u64, frame: &str, p: [f64; 3]) -> Vec<u8> {
    let mut c = Cdr::new();
    c.header(stamp_ns, frame);
    for v in p {
        c.f64(v);
    }
    c.into_bytes()
}

/// A `sensor_msgs/msg/CompressedImage`.
pub fn image_msg(stamp_ns: u64, frame: &str, format: &str, data: &[u8]) -> Vec<u8> {
    let mut c = Cdr::new();
    c.header(stamp_ns, frame);
    c.string(format);
    c.bytes(data);
    c.into_bytes()
}

/// The point topics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Point {
    /// The target in the camera's optical frame.
    TargetCamera,
    /// The target in the SLAM's map.
    TargetWorld,
    /// The target in the drone's body (FLU).
    TargetBody,
    /// The stand-off point in the drone's body (FLU).
    SetpointBody,
}

impl Point {
    const ALL: [Point; 4] = [
        Point::TargetCamera,
        Point::TargetWorld,
        Point::TargetBody,
        Point::SetpointBody,
    ];

    fn topic(self) -> &'static str {
        match self {
            Point::TargetCamera => "/deixis/target/camera",
            Point::TargetWorld => "/deixis/target/world",
            Point::TargetBody => "/deixis/target/body",
            Point::SetpointBody => "/deixis/setpoint/body",
        }
    }

    fn frame(self) -> &'static str {
        match self {
            Point::TargetCamera => "camera_optical_frame",
            Point::TargetWorld => "deixis_map",
            Point::TargetBody | Point::SetpointBody => "base_link",
        }
    }
}

/// FRD (forward, right, down; MAVLink's body frame) to FLU (ROS's
/// `base_link`).
pub fn frd_to_flu(p: [f64; 3]) -> [f64; 3] {
    [p[0], -p[1], -p[2]]
}

/// The open bag.
pub struct Bag {
    w: mcap::Writer<BufWriter<std::fs::File>>,
    events: u16,
    frames: u16,
    points: [u16; 4],
    image: u16,
    seq: u32,
}

/// Nanoseconds since the Unix epoch, now.
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

impl Bag {
    /// Creates the bag at `path` with its schemas and channels.
    pub fn create(path: &Path) -> Result<Bag> {
        let f = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(None)
            .library("deixis")
            .create(BufWriter::new(f))
            .with_context(|| format!("cannot start the MCAP file {}", path.display()))?;
        let cdr = "cdr";
        let none = BTreeMap::new();
        let s = w.add_schema("std_msgs/msg/String", "ros2msg", b"string data\n")?;
        let events = w.add_channel(s, "/deixis/events", cdr, &none)?;
        let frames = w.add_channel(s, "/deixis/frame", cdr, &none)?;
        let p = w.add_schema(
            "geometry_msgs/msg/PointStamped",
            "ros2msg",
            point_stamped_schema().as_bytes(),
        )?;
        let mut points = [0; 4];
        for (slot, k) in points.iter_mut().zip(Point::ALL) {
            *slot = w.add_channel(p, k.topic(), cdr, &none)?;
        }
        let i = w.add_schema(
            "sensor_msgs/msg/CompressedImage",
            "ros2msg",
            compressed_image_schema().as_bytes(),
        )?;
        let image = w.add_channel(i, "/camera/image/compressed", cdr, &none)?;
        Ok(Bag {
            w,
            events,
            frames,
            points,
            image,
            seq: 0,
        })
    }

    fn put(&mut self, channel: u16, t_ns: u64, data: &[u8]) -> Result<()> {
        self.seq = self.seq.wrapping_add(1);
        let h = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.seq,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.w.write_to_known_channel(&h, data)?;
        Ok(())
    }

    /// An event's JSON line.
    pub fn event(&mut self, line: &str) -> Result<()> {
        let t = now_ns();
        self.put(self.events, t, &string_msg(line))
    }

    /// A processed frame's observation-log line.
    pub fn frame(&mut self, line: &str) -> Result<()> {
        let t = now_ns();
        self.put(self.frames, t, &string_msg(line))
    }

    /// A point.
    pub fn point(&mut self, k: Point, p: [f64; 3]) -> Result<()> {
        let t = now_ns();
        let i = Point::ALL.iter().position(|x| *x == k).unwrap_or(0);
        self.put(self.points[i], t, &point_msg(t, k.frame(), p))
    }

    /// A JPEG frame.
    pub fn image(&mut self, jpeg: &[u8]) -> Result<()> {
        let t = now_ns();
        self.put(self.image, t, &image_msg(t, "camera_optical_frame", "jpeg", jpeg))
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<()> {
        self.w.finish()?;
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn cdr_aligns_from_the_end_of_the_encapsulation_header() {
        // Header: sec 1, nanosec 2, frame "ab" (len 3 with NUL), then the
        // three doubles at the next multiple of 8.
        let m = point_msg(1_000_000_002, "ab", [1.0, -2.0, 0.5]);
        assert_eq!(&m[..4], &[0, 1, 0, 0]);
        assert_eq!(&m[4..8], &1i32.to_le_bytes());
        assert_eq!(&m[8..12], &2u32.to_le_bytes());
        assert_eq!(&m[12..16], &3u32.to_le_bytes());
        assert_eq!(&m[16..19], b"ab\0");
        // 15 bytes of payload so far: padded to 16, x at payload offset 16.
        assert_eq!(&m[19..20], &[0]);
        assert_eq!(&m[20..28], &1.0f64.to_le_bytes());
        assert_eq!(&m[36..44], &0.5f64.to_le_bytes());
        assert_eq!(m.len(), 44);
        let s = string_msg("hi");
        assert_eq!(s, vec![0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0]);
    }

    #[test]
    fn a_bag_reads_back_with_the_mcap_reader() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.mcap");
        let mut b = Bag::create(&p).unwrap();
        b.event("{\"event\":\"start\"}").unwrap();
        b.frame("{\"t\":0.5}").unwrap();
        b.point(Point::TargetBody, frd_to_flu([10.0, 1.5, -0.5])).unwrap();
        b.image(&[0xFF, 0xD8, 0xFF, 0xD9]).unwrap();
        b.finish().unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let mut got: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .map(|m| {
                (
                    m.channel.topic.clone(),
                    m.channel.schema.as_ref().unwrap().name.clone(),
                    m.data.to_vec(),
                )
            })
            .collect();
        assert_eq!(got.len(), 4);
        assert_eq!(got[0].0, "/deixis/events");
        assert_eq!(got[0].2, string_msg("{\"event\":\"start\"}"));
        let frame = got.remove(1);
        assert_eq!(
            (frame.0.as_str(), frame.1.as_str()),
            ("/deixis/frame", "std_msgs/msg/String")
        );
        assert_eq!(frame.2, string_msg("{\"t\":0.5}"));
        assert_eq!(
            (got[1].0.as_str(), got[1].1.as_str()),
            ("/deixis/target/body", "geometry_msgs/msg/PointStamped")
        );
        // y left = −right, z up = −down.
        let d = &got[1].2;
        let x = |o: usize| f64::from_le_bytes(d[o..o + 8].try_into().unwrap());
        let n = d.len();
        assert_eq!((x(n - 24), x(n - 16), x(n - 8)), (10.0, -1.5, 0.5));
        assert_eq!(got[2].1, "sensor_msgs/msg/CompressedImage");
        assert!(got[2].2.ends_with(&[4, 0, 0, 0, 0xFF, 0xD8, 0xFF, 0xD9]));
    }
}
