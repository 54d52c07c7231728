//! Live video: H.264 over RTP (RFC 6184), the usual drone video link, from
//! a UDP port (`udp://:5600`) or an RTSP server (`rtsp://HOST:PORT/PATH`,
//! RTP interleaved on the RTSP connection, RFC 2326 §10.12), decoded by
//! OpenH264 as the MP4 reader does.
//!
//! Everything read from the network is bounds-checked: a malformed packet is
//! skipped and counted, never a panic; a NAL unit or access unit past
//! [`MAX_ACCESS_UNIT`] is dropped; a stream that sends nothing for
//! [`IDLE`] ends with an error saying so.

use crate::media::{h264_said, yuv_to_rgb, Frame, MediaError};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpStream, ToSocketAddrs, UdpSocket};
use std::time::{Duration, Instant};

/// The largest access unit (one frame's NAL units) kept, bytes.
pub const MAX_ACCESS_UNIT: usize = 8 << 20;
/// A stream silent this long has ended.
pub const IDLE: Duration = Duration::from_secs(5);
/// RTP's clock for video, Hz.
const CLOCK: f64 = 90_000.0;
const START: [u8; 4] = [0, 0, 0, 1];

/// One RTP packet's fields that matter here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rtp<'a> {
    /// Marker bit: the last packet of an access unit.
    pub marker: bool,
    /// Payload type.
    pub payload_type: u8,
    /// Sequence number.
    pub seq: u16,
    /// Timestamp (90 kHz for video).
    pub timestamp: u32,
    /// The payload.
    pub payload: &'a [u8],
}

/// Parses an RTP packet (RFC 3550 §5.1), `None` if malformed.
pub fn parse_rtp(p: &[u8]) -> Option<Rtp<'_>> {
    if p.len() < 12 || p[0] >> 6 != 2 {
        return None;
    }
    let cc = usize::from(p[0] & 0x0F);
    let mut start = 12 + 4 * cc;
    if p[0] & 0x10 != 0 {
        let ext = p.get(start + 2..start + 4)?;
        start += 4 + 4 * usize::from(u16::from_be_bytes([ext[0], ext[1]]));
    }
    let mut end = p.len();
    if p[0] & 0x20 != 0 {
        let pad = usize::from(*p.last()?);
        end = end.checked_sub(pad)?;
    }
    if start > end {
        return None;
    }
    Some(Rtp {
        marker: p[1] & 0x80 != 0,
        payload_type: p[1] & 0x7F,
        seq: u16::from_be_bytes([p[2], p[3]]),
        timestamp: u32::from_be_bytes([p[4], p[5], p[6], p[7]]),
        payload: &p[start..end],
    })
}

/// Reassembles H.264 access units (Annex B byte stream) from RTP payloads:
/// single NAL units, STAP-A aggregates and FU-A fragments. A lost packet
/// drops the fragmented NAL unit it was part of.
#[derive(Debug, Default)]
pub struct Depacketizer {
    au: Vec<u8>,
    au_ts: Option<u32>,
    in_fu: bool,
    last_seq: Option<u16>,
    /// Packets that were malformed or out of place, skipped.
    pub skipped: u64,
    /// Packets lost (gaps in the sequence numbers).
    pub lost: u64,
}

impl Depacketizer {
    /// Feeds one packet; returns a finished access unit (and its timestamp)
    /// when this packet ends one.
    pub fn push(&mut self, r: &Rtp<'_>) -> Option<(Vec<u8>, u32)> {
        let mut done = None;
        if let Some(last) = self.last_seq {
            let gap = r.seq.wrapping_sub(last);
            if gap == 0 || gap > 0x8000 {
                // A duplicate or a late packet.
                self.skipped += 1;
                return None;
            }
            if gap > 1 {
                self.lost += u64::from(gap - 1);
                self.in_fu = false;
            }
        }
        self.last_seq = Some(r.seq);
        // A new timestamp starts a new access unit (the marker may be lost).
        if self.au_ts.is_some_and(|t| t != r.timestamp) && !self.au.is_empty() {
            done = self.take();
        }
        self.au_ts = Some(r.timestamp);
        let p = r.payload;
        let Some(&h) = p.first() else {
            self.skipped += 1;
            return done;
        };
        match h & 0x1F {
            1..=23 => self.nal(&[p]),
            24 => {
                // STAP-A: 16-bit sizes, then NAL units.
                let mut rest = &p[1..];
                while rest.len() >= 2 {
                    let n = usize::from(u16::from_be_bytes([rest[0], rest[1]]));
                    let Some(nal) = rest.get(2..2 + n) else {
                        self.skipped += 1;
                        break;
                    };
                    if !nal.is_empty() {
                        self.nal(&[nal]);
                    }
                    rest = &rest[2 + n..];
                }
            }
            28 => {
                let Some(&fu) = p.get(1) else {
                    self.skipped += 1;
                    return done;
                };
                let (start, end) = (fu & 0x80 != 0, fu & 0x40 != 0);
                if start {
                    let header = (h & 0xE0) | (fu & 0x1F);
                    self.nal(&[&[header], &p[2..]]);
                    self.in_fu = true;
                } else if self.in_fu {
                    self.extend(&p[2..]);
                } else {
                    self.skipped += 1;
                }
                if end {
                    self.in_fu = false;
                }
            }
            _ => self.skipped += 1,
        }
        if r.marker && done.is_none() {
            done = self.take();
        }
        done
    }

    fn nal(&mut self, parts: &[&[u8]]) {
        self.extend(&START);
        for p in parts {
            self.extend(p);
        }
    }

    fn extend(&mut self, b: &[u8]) {
        if self.au.len() + b.len() > MAX_ACCESS_UNIT {
            self.au.clear();
            self.skipped += 1;
            self.in_fu = false;
        } else {
            self.au.extend_from_slice(b);
        }
    }

    fn take(&mut self) -> Option<(Vec<u8>, u32)> {
        let ts = self.au_ts?;
        self.in_fu = false;
        if self.au.is_empty() {
            return None;
        }
        Some((std::mem::take(&mut self.au), ts))
    }
}

/// Where RTP packets come from.
enum Transport {
    Udp(UdpSocket),
    Rtsp {
        reader: BufReader<TcpStream>,
        writer: TcpStream,
        url: String,
        session: String,
        cseq: u32,
        channel: u8,
        last_keepalive: Instant,
        keepalive: Duration,
    },
}

/// A live H.264/RTP stream, decoded: frames with their RTP time.
pub struct LiveStream {
    name: String,
    transport: Transport,
    depack: Depacketizer,
    decoder: openh264::decoder::Decoder,
    payload_type: Option<u8>,
    buf: Vec<u8>,
    ts0: Option<u32>,
    ts_unwrapped: i64,
    last_ts: u32,
    index: u64,
    /// Access units that did not decode (before the first key frame, or
    /// damaged), skipped.
    pub undecoded: u64,
}

fn err(m: impl Into<String>) -> MediaError {
    MediaError(m.into())
}

/// Whether `s` names a live stream (`udp://` or `rtsp://`).
pub fn is_stream(s: &str) -> bool {
    s.starts_with("udp://") || s.starts_with("rtsp://")
}

impl LiveStream {
    /// Opens `udp://[HOST]:PORT` (listens; HOST defaults to all addresses)
    /// or `rtsp://HOST[:PORT]/PATH` (DESCRIBE, SETUP over TCP, PLAY).
    pub fn open(url: &str) -> Result<LiveStream, MediaError> {
        let decoder = openh264::decoder::Decoder::new()
            .map_err(|e| err(format!("the H.264 decoder does not start: {}", h264_said(&e))))?;
        let (transport, payload_type, sprop) = if let Some(rest) = url.strip_prefix("udp://") {
            let addr = if rest.starts_with(':') {
                format!("0.0.0.0{rest}")
            } else {
                rest.to_string()
            };
            let sock = UdpSocket::bind(&addr).map_err(|e| err(format!("{url}: cannot listen on {addr}: {e}")))?;
            sock.set_read_timeout(Some(IDLE))
                .map_err(|e| err(format!("{url}: {e}")))?;
            (Transport::Udp(sock), None, Vec::new())
        } else if url.starts_with("rtsp://") {
            rtsp_connect(url)?
        } else {
            return Err(err(format!("{url}: not a stream (udp://:PORT or rtsp://HOST/PATH)")));
        };
        let mut s = LiveStream {
            name: url.to_string(),
            transport,
            depack: Depacketizer::default(),
            decoder,
            payload_type,
            buf: vec![0; 65_536],
            ts0: None,
            ts_unwrapped: 0,
            last_ts: 0,
            index: 0,
            undecoded: 0,
        };
        // The SDP's parameter sets first, so that the first key frame decodes.
        if !sprop.is_empty() {
            let _ = s.decoder.decode(&sprop);
        }
        Ok(s)
    }

    /// Packets skipped as malformed, and lost.
    pub fn packets(&self) -> (u64, u64) {
        (self.depack.skipped, self.depack.lost)
    }

    /// The next RTP packet's bytes into `self.buf`; its length.
    fn packet(&mut self) -> Result<usize, MediaError> {
        match &mut self.transport {
            Transport::Udp(sock) => match sock.recv(&mut self.buf) {
                Ok(n) => Ok(n),
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                    Err(err(format!("{}: no video for {} s", self.name, IDLE.as_secs())))
                }
                Err(e) => Err(err(format!("{}: {e}", self.name))),
            },
            Transport::Rtsp {
                reader,
                writer,
                url,
                session,
                cseq,
                channel,
                last_keepalive,
                keepalive,
            } => {
                if last_keepalive.elapsed() >= *keepalive {
                    *cseq += 1;
                    let req = format!("GET_PARAMETER {url} RTSP/1.0\r\nCSeq: {cseq}\r\nSession: {session}\r\n\r\n");
                    writer
                        .write_all(req.as_bytes())
                        .map_err(|e| err(format!("{url}: the connection failed: {e}")))?;
                    *last_keepalive = Instant::now();
                }
                loop {
                    let mut first = [0u8; 1];
                    read_exact(reader, &mut first, url)?;
                    if first[0] == b'$' {
                        let mut h = [0u8; 3];
                        read_exact(reader, &mut h, url)?;
                        let n = usize::from(u16::from_be_bytes([h[1], h[2]]));
                        if n > self.buf.len() {
                            self.buf.resize(n, 0);
                        }
                        read_exact(reader, &mut self.buf[..n], url)?;
                        if h[0] == *channel {
                            return Ok(n);
                        }
                        // RTCP or another track: not ours.
                    } else {
                        // An RTSP response (to a keep-alive): its head and body.
                        let mut line = vec![first[0]];
                        let mut rest = String::new();
                        read_line(reader, &mut rest, url)?;
                        line.extend_from_slice(rest.as_bytes());
                        let mut length = 0usize;
                        loop {
                            let mut l = String::new();
                            read_line(reader, &mut l, url)?;
                            if l.trim().is_empty() {
                                break;
                            }
                            if let Some((k, v)) = l.split_once(':') {
                                if k.trim().eq_ignore_ascii_case("content-length") {
                                    length = v.trim().parse().unwrap_or(0).min(1 << 16);
                                }
                            }
                        }
                        let mut body = vec![0u8; length];
                        read_exact(reader, &mut body, url)?;
                    }
                }
            }
        }
    }

    fn time(&mut self, ts: u32) -> f64 {
        let t0 = *self.ts0.get_or_insert(ts);
        if self.index == 0 && self.ts_unwrapped == 0 {
            self.last_ts = t0;
        }
        // Unwrap the 32-bit clock: a signed step from the last timestamp.
        self.ts_unwrapped += i64::from(ts.wrapping_sub(self.last_ts) as i32);
        self.last_ts = ts;
        self.ts_unwrapped.max(0) as f64 / CLOCK
    }
}

fn read_exact(r: &mut BufReader<TcpStream>, b: &mut [u8], url: &str) -> Result<(), MediaError> {
    r.read_exact(b).map_err(|e| match e.kind() {
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut => {
            err(format!("{url}: no video for {} s", IDLE.as_secs()))
        }
        std::io::ErrorKind::UnexpectedEof => err(format!("{url}: the server closed the stream")),
        _ => err(format!("{url}: {e}")),
    })
}

fn read_line(r: &mut BufReader<TcpStream>, s: &mut String, url: &str) -> Result<(), MediaError> {
    // Bounded: a line of over 8 KiB is not RTSP.
    let n = r
        .by_ref()
        .take(8192)
        .read_line(s)
        .map_err(|e| err(format!("{url}: {e}")))?;
    if n == 0 {
        return Err(err(format!("{url}: the server closed the connection")));
    }
    Ok(())
}

impl Iterator for LiveStream {
    type Item = Result<Frame, MediaError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let n = match self.packet() {
                Ok(n) => n,
                Err(e) => return Some(Err(e)),
            };
            let buf = std::mem::take(&mut self.buf);
            let got = match parse_rtp(&buf[..n]) {
                Some(r) if self.payload_type.is_none_or(|pt| pt == r.payload_type) => self.depack.push(&r),
                _ => {
                    self.depack.skipped += 1;
                    None
                }
            };
            self.buf = buf;
            let Some((au, ts)) = got else { continue };
            match self.decoder.decode(&au) {
                Ok(Some(yuv)) => {
                    let Some(image) = yuv_to_rgb(&yuv) else {
                        self.undecoded += 1;
                        continue;
                    };
                    let t = self.time(ts);
                    let index = self.index;
                    self.index += 1;
                    return Some(Ok(Frame {
                        source: self.name.clone(),
                        index,
                        t,
                        image,
                    }));
                }
                Ok(None) => {}
                Err(_) => self.undecoded += 1,
            }
        }
    }
}

/// An RTSP response: status, headers (lower-case names), body.
struct Response {
    status: u16,
    headers: Vec<(String, String)>,
    body: String,
}

impl Response {
    fn header(&self, k: &str) -> Option<&str> {
        self.headers.iter().find(|(n, _)| n == k).map(|(_, v)| v.as_str())
    }
}

fn request(
    w: &mut TcpStream,
    r: &mut BufReader<TcpStream>,
    url: &str,
    method: &str,
    target: &str,
    cseq: u32,
    extra: &str,
) -> Result<Response, MediaError> {
    let req = format!("{method} {target} RTSP/1.0\r\nCSeq: {cseq}\r\nUser-Agent: deixis\r\n{extra}\r\n");
    w.write_all(req.as_bytes())
        .map_err(|e| err(format!("{url}: {method}: {e}")))?;
    let mut status_line = String::new();
    read_line(r, &mut status_line, url)?;
    let status: u16 = status_line
        .strip_prefix("RTSP/1.0 ")
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| err(format!("{url}: {method}: not an RTSP answer: {:?}", status_line.trim())))?;
    let mut headers = Vec::new();
    for _ in 0..100 {
        let mut l = String::new();
        read_line(r, &mut l, url)?;
        if l.trim().is_empty() {
            break;
        }
        if let Some((k, v)) = l.split_once(':') {
            headers.push((k.trim().to_ascii_lowercase(), v.trim().to_string()));
        }
    }
    let length: usize = headers
        .iter()
        .find(|(k, _)| k == "content-length")
        .and_then(|(_, v)| v.parse().ok())
        .unwrap_or(0);
    if length > 1 << 16 {
        return Err(err(format!("{url}: {method}: a body of {length} bytes")));
    }
    let mut body = vec![0u8; length];
    read_exact(r, &mut body, url)?;
    let resp = Response {
        status,
        headers,
        body: String::from_utf8_lossy(&body).to_string(),
    };
    if resp.status != 200 {
        return Err(err(format!(
            "{url}: {method}: the server answered {}",
            status_line.trim()
        )));
    }
    Ok(resp)
}

/// The video track of an SDP: (payload type, control, parameter sets as
/// Annex B).
pub fn sdp_video(sdp: &str) -> Option<(u8, Option<String>, Vec<u8>)> {
    let mut in_video = false;
    let mut pt = None;
    let mut control = None;
    let mut sprop = Vec::new();
    for l in sdp.lines().map(str::trim) {
        if let Some(m) = l.strip_prefix("m=") {
            if pt.is_some() {
                break;
            }
            in_video = m.starts_with("video");
            if in_video {
                pt = m.split_whitespace().nth(3).and_then(|p| p.parse::<u8>().ok());
            }
            continue;
        }
        if !in_video {
            continue;
        }
        if let Some(c) = l.strip_prefix("a=control:") {
            control = Some(c.trim().to_string());
        }
        if let Some(f) = l.strip_prefix("a=fmtp:") {
            for kv in f.split(';') {
                if let Some(v) = kv
                    .trim()
                    .split_once(' ')
                    .map_or(kv.trim(), |x| x.1)
                    .strip_prefix("sprop-parameter-sets=")
                {
                    for set in v.split(',') {
                        if let Some(b) = base64(set.trim()) {
                            sprop.extend_from_slice(&START);
                            sprop.extend_from_slice(&b);
                        }
                    }
                }
            }
        }
    }
    Some((pt?, control, sprop))
}

/// Standard base64 (padding optional); `None` if malformed.
fn base64(s: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let mut acc = 0u32;
    let mut bits = 0;
    for c in s.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            b'=' => break,
            _ => return None,
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    Some(out)
}

type Opened = (Transport, Option<u8>, Vec<u8>);

fn rtsp_connect(url: &str) -> Result<Opened, MediaError> {
    let rest = &url["rtsp://".len()..];
    let hostport = rest.split('/').next().unwrap_or("");
    if hostport.contains('@') {
        return Err(err(format!("{url}: RTSP with a user and password is not supported")));
    }
    let addr = if hostport.contains(':') {
        hostport.to_string()
    } else {
        format!("{hostport}:554")
    };
    let sock = addr
        .to_socket_addrs()
        .map_err(|e| err(format!("{url}: {addr}: {e}")))?
        .next()
        .ok_or_else(|| err(format!("{url}: {addr}: no address")))?;
    let w = TcpStream::connect_timeout(&sock, IDLE).map_err(|e| err(format!("{url}: cannot connect: {e}")))?;
    w.set_read_timeout(Some(IDLE)).map_err(|e| err(format!("{url}: {e}")))?;
    let _ = w.set_nodelay(true);
    let mut r = BufReader::new(w.try_clone().map_err(|e| err(format!("{url}: {e}")))?);
    let mut w = w;
    let d = request(&mut w, &mut r, url, "DESCRIBE", url, 1, "Accept: application/sdp\r\n")?;
    let (pt, control, sprop) =
        sdp_video(&d.body).ok_or_else(|| err(format!("{url}: the server's SDP has no video track")))?;
    let base = d
        .header("content-base")
        .or_else(|| d.header("content-location"))
        .unwrap_or(url)
        .trim_end_matches('/')
        .to_string();
    let track = match control.as_deref() {
        None | Some("*") => base.clone(),
        Some(c) if c.starts_with("rtsp://") => c.to_string(),
        Some(c) => format!("{base}/{c}"),
    };
    let s = request(
        &mut w,
        &mut r,
        url,
        "SETUP",
        &track,
        2,
        "Transport: RTP/AVP/TCP;unicast;interleaved=0-1\r\n",
    )?;
    let session_header = s
        .header("session")
        .ok_or_else(|| err(format!("{url}: SETUP: no session")))?
        .to_string();
    let mut parts = session_header.split(';');
    let session = parts.next().unwrap_or("").trim().to_string();
    let timeout = parts
        .filter_map(|p| p.trim().strip_prefix("timeout="))
        .find_map(|v| v.parse::<u64>().ok())
        .unwrap_or(60);
    let channel = s
        .header("transport")
        .and_then(|t| t.split(';').find_map(|p| p.trim().strip_prefix("interleaved=")))
        .and_then(|v| v.split('-').next())
        .and_then(|v| v.parse::<u8>().ok())
        .unwrap_or(0);
    request(
        &mut w,
        &mut r,
        url,
        "PLAY",
        &base,
        3,
        &format!("Session: {session}\r\nRange: npt=0.000-\r\n"),
    )?;
    Ok((
        Transport::Rtsp {
            reader: r,
            writer: w,
            url: url.to_string(),
            session,
            cseq: 3,
            channel,
            last_keepalive: Instant::now(),
            keepalive: Duration::from_secs((timeout / 2).max(5)),
        },
        Some(pt),
        sprop,
    ))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn rtp(seq: u16, ts: u32, marker: bool, payload: &[u8]) -> Vec<u8> {
        let mut p = vec![0x80, 96 | if marker { 0x80 } else { 0 }];
        p.extend_from_slice(&seq.to_be_bytes());
        p.extend_from_slice(&ts.to_be_bytes());
        p.extend_from_slice(&[0, 0, 0, 1]);
        p.extend_from_slice(payload);
        p
    }

    #[test]
    fn single_stap_and_fragmented_nal_units_reassemble() {
        let mut d = Depacketizer::default();
        // STAP-A with SPS (7) and PPS (8).
        let stap = [24u8, 0, 2, 0x67, 1, 0, 2, 0x68, 2];
        let a = rtp(1, 100, false, &stap);
        assert_eq!(d.push(&parse_rtp(&a).unwrap()), None);
        // An IDR slice (5) in three FU-A fragments.
        for (i, (fu, part)) in [(0x85u8, [10u8, 11]), (0x05, [12, 13]), (0x45, [14, 15])]
            .iter()
            .enumerate()
        {
            let mut pl = vec![0x7C, *fu];
            pl.extend_from_slice(part);
            let p = rtp(2 + i as u16, 100, i == 2, &pl);
            let got = d.push(&parse_rtp(&p).unwrap());
            if i == 2 {
                let (au, ts) = got.unwrap();
                assert_eq!(ts, 100);
                assert_eq!(
                    au,
                    [0, 0, 0, 1, 0x67, 1, 0, 0, 0, 1, 0x68, 2, 0, 0, 0, 1, 0x65, 10, 11, 12, 13, 14, 15]
                );
            } else {
                assert_eq!(got, None);
            }
        }
        // A single NAL unit with a new timestamp and the marker.
        let p = rtp(5, 200, true, &[0x41, 9, 9]);
        assert_eq!(
            d.push(&parse_rtp(&p).unwrap()),
            Some((vec![0, 0, 0, 1, 0x41, 9, 9], 200))
        );
        assert_eq!((d.skipped, d.lost), (0, 0));
    }

    #[test]
    fn a_lost_fragment_drops_its_nal_unit() {
        let mut d = Depacketizer::default();
        d.push(&parse_rtp(&rtp(1, 1, false, &[0x7C, 0x85, 1])).unwrap());
        // Packet 2 lost; 3 is the fragment's end.
        let got = d.push(&parse_rtp(&rtp(3, 1, true, &[0x7C, 0x45, 3])).unwrap());
        assert_eq!(
            got,
            Some((vec![0, 0, 0, 1, 0x65, 1], 1)),
            "the start kept, the orphan end skipped"
        );
        assert_eq!((d.lost, d.skipped), (1, 1));
    }

    #[test]
    fn the_sdp_gives_the_video_track() {
        let sdp = "v=0\r\nm=audio 0 RTP/AVP 97\r\na=control:stream=1\r\nm=video 0 RTP/AVP 96\r\na=rtpmap:96 H264/90000\r\na=fmtp:96 packetization-mode=1;sprop-parameter-sets=Z0IAH5WoFAFuQA==,aM48gA==\r\na=control:stream=0\r\n";
        let (pt, control, sprop) = sdp_video(sdp).unwrap();
        assert_eq!((pt, control.as_deref()), (96, Some("stream=0")));
        assert_eq!(&sprop[..5], &[0, 0, 0, 1, 0x67]);
        assert!(sprop.windows(5).any(|w| w == [0, 0, 0, 1, 0x68]));
        assert_eq!(sdp_video("v=0\r\nm=audio 0 RTP/AVP 0\r\n"), None);
        assert_eq!(base64("aGk="), Some(b"hi".to_vec()));
        assert_eq!(base64("a*"), None);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        /// No packet, however malformed, panics the parser or the
        /// depacketizer, and an access unit stays within its bound.
        #[test]
        fn any_packets_are_taken_without_a_panic(packets in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..64), 0..40)) {
            let mut d = Depacketizer::default();
            for p in &packets {
                if let Some(r) = parse_rtp(p) {
                    if let Some((au, _)) = d.push(&r) {
                        prop_assert!(au.len() <= MAX_ACCESS_UNIT);
                    }
                }
            }
            let _ = sdp_video(&String::from_utf8_lossy(&packets.concat()));
        }
    }
}
