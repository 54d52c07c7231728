//! Frames from image files, folders of images and H.264 video (MP4/MOV),
//! decoded for real: JPEG and PNG by the `image` crate, the MP4 container by
//! `mp4`, H.264 by Cisco's OpenH264 (compiled from source by the `openh264`
//! crate; no system library needed). And the other way: frames written as
//! H.264 in an MP4 ([`VideoWriter`], OpenH264's encoder).

use std::path::{Path, PathBuf};

use image::RgbImage;

/// A failure to open or decode an input.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct MediaError(pub String);

/// One decoded frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The file it came from (the video's name for every video frame).
    pub source: String,
    /// Index in the input (0 for a single image).
    pub index: u64,
    /// Time, s: the frame's index over the video's frame rate (for images,
    /// the index over `fps` when given, else the index).
    pub t: f64,
    /// The pixels.
    pub image: RgbImage,
}

const IMAGE_EXT: [&str; 5] = ["jpg", "jpeg", "png", "jpe", "jfif"];
const VIDEO_EXT: [&str; 4] = ["mp4", "m4v", "mov", "3gp"];

fn ext_in(p: &Path, list: &[&str]) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| list.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

/// Whether the path names a video by its extension.
pub fn is_video(p: &Path) -> bool {
    ext_in(p, &VIDEO_EXT)
}

/// Decodes one image file to RGB, with a message naming the file.
pub fn read_image(p: &Path) -> Result<RgbImage, MediaError> {
    let bytes = std::fs::read(p).map_err(|e| MediaError(format!("cannot read {}: {e}", p.display())))?;
    let img =
        image::load_from_memory(&bytes).map_err(|e| MediaError(format!("cannot decode image {}: {e}", p.display())))?;
    Ok(img.to_rgb8())
}

/// The frames of an input: an image, a folder of images (in name order) or
/// a video. Frames are decoded one at a time as the iterator is advanced.
pub enum Frames {
    /// Image files.
    Images {
        /// Files in order.
        files: Vec<PathBuf>,
        /// Next index.
        next: usize,
        /// Frame rate for timestamps, if any.
        fps: Option<f64>,
    },
    /// An H.264 video.
    Video(Box<VideoReader>),
}

impl Frames {
    /// Opens `path`; `fps` times a folder of images (ignored for video).
    pub fn open(path: &Path, fps: Option<f64>) -> Result<Frames, MediaError> {
        let meta = std::fs::metadata(path).map_err(|e| MediaError(format!("cannot open {}: {e}", path.display())))?;
        if meta.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(|e| MediaError(format!("cannot list {}: {e}", path.display())))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| ext_in(p, &IMAGE_EXT))
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(MediaError(format!("no JPEG or PNG images in {}", path.display())));
            }
            Ok(Frames::Images { files, next: 0, fps })
        } else if is_video(path) {
            Ok(Frames::Video(Box::new(VideoReader::open(path)?)))
        } else {
            Ok(Frames::Images {
                files: vec![path.to_path_buf()],
                next: 0,
                fps,
            })
        }
    }
}

impl Iterator for Frames {
    type Item = Result<Frame, MediaError>;
    fn next(&mut self) -> Option<Self::Item> {
        match self {
            Frames::Images { files, next, fps } => {
                let p = files.get(*next)?.clone();
                let index = *next as u64;
                *next += 1;
                let t = fps.filter(|f| *f > 0.0).map_or(index as f64, |f| index as f64 / f);
                let source = p
                    .file_name()
                    .map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned());
                Some(read_image(&p).map(|image| Frame {
                    source,
                    index,
                    t,
                    image,
                }))
            }
            Frames::Video(v) => v.next(),
        }
    }
}

/// An MP4/MOV file's H.264 track, decoded frame by frame.
pub struct VideoReader {
    name: String,
    mp4: mp4::Mp4Reader<std::io::BufReader<std::fs::File>>,
    track: u32,
    samples: u32,
    next_sample: u32,
    decoder: openh264::decoder::Decoder,
    length_size: usize,
    fps: f64,
    index: u64,
    pending: std::collections::VecDeque<RgbImage>,
    flushed: bool,
    failed: bool,
    packet: Vec<u8>,
}

impl VideoReader {
    /// Opens a video and readies the decoder with the track's SPS and PPS.
    pub fn open(path: &Path) -> Result<VideoReader, MediaError> {
        let name = path
            .file_name()
            .map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
        let f = std::fs::File::open(path).map_err(|e| MediaError(format!("cannot open {}: {e}", path.display())))?;
        let size = f
            .metadata()
            .map_err(|e| MediaError(format!("cannot open {}: {e}", path.display())))?
            .len();
        let mp4 = mp4::Mp4Reader::read_header(std::io::BufReader::new(f), size)
            .map_err(|e| MediaError(format!("{}: not a readable MP4/MOV file: {e}", path.display())))?;
        let (track, t) = mp4
            .tracks()
            .iter()
            .find(|(_, t)| matches!(t.media_type(), Ok(mp4::MediaType::H264)))
            .ok_or_else(|| {
                MediaError(format!(
                    "{}: no H.264 video track (only H.264 is decoded)",
                    path.display()
                ))
            })?;
        let track = *track;
        let sps = t
            .sequence_parameter_set()
            .map_err(|e| MediaError(format!("{}: no SPS: {e}", path.display())))?
            .to_vec();
        let pps = t
            .picture_parameter_set()
            .map_err(|e| MediaError(format!("{}: no PPS: {e}", path.display())))?
            .to_vec();
        let length_size = t
            .trak
            .mdia
            .minf
            .stbl
            .stsd
            .avc1
            .as_ref()
            .map_or(4, |a| usize::from(a.avcc.length_size_minus_one & 3) + 1);
        let fps = t.frame_rate();
        let samples = t.sample_count();
        let mut decoder = openh264::decoder::Decoder::new()
            .map_err(|e| MediaError(format!("the H.264 decoder does not start: {}", h264_said(&e))))?;
        let mut head = Vec::new();
        for nal in [&sps, &pps] {
            head.extend_from_slice(&[0, 0, 0, 1]);
            head.extend_from_slice(nal);
        }
        decoder.decode(&head).map_err(|e| {
            MediaError(format!(
                "{}: its H.264 parameter sets (SPS/PPS) do not decode: {}",
                path.display(),
                h264_said(&e)
            ))
        })?;
        Ok(VideoReader {
            name,
            mp4,
            track,
            samples,
            next_sample: 1,
            decoder,
            length_size,
            fps: if fps.is_finite() && fps > 0.0 { fps } else { 30.0 },
            index: 0,
            pending: Default::default(),
            flushed: false,
            failed: false,
            packet: Vec::new(),
        })
    }

    /// The track's frame rate.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    fn to_rgb(yuv: &openh264::decoder::DecodedYUV<'_>) -> Option<RgbImage> {
        yuv_to_rgb(yuv)
    }

    fn frame(&mut self, image: RgbImage) -> Frame {
        let index = self.index;
        self.index += 1;
        Frame {
            source: self.name.clone(),
            index,
            t: index as f64 / self.fps,
            image,
        }
    }
}

impl Iterator for VideoReader {
    type Item = Result<Frame, MediaError>;
    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(img) = self.pending.pop_front() {
                return Some(Ok(self.frame(img)));
            }
            if self.failed {
                return None;
            }
            if self.next_sample > self.samples {
                if self.flushed {
                    return None;
                }
                self.flushed = true;
                match self.decoder.flush_remaining() {
                    Ok(frames) => {
                        for y in frames {
                            if let Some(img) = Self::to_rgb(&y) {
                                self.pending.push_back(img);
                            }
                        }
                    }
                    Err(e) => {
                        self.failed = true;
                        return Some(Err(MediaError(format!("{}: H.264 flush: {e}", self.name))));
                    }
                }
                continue;
            }
            let id = self.next_sample;
            self.next_sample += 1;
            let sample = match self.mp4.read_sample(self.track, id) {
                Ok(Some(s)) => s,
                Ok(None) => continue,
                Err(e) => {
                    // A file cut short: the frames before stay decoded.
                    self.failed = true;
                    return Some(Err(MediaError(format!(
                        "{}: video ends early at frame {} of {} ({e})",
                        self.name, id, self.samples
                    ))));
                }
            };
            self.packet.clear();
            avcc_to_annex_b(&sample.bytes, self.length_size, &mut self.packet);
            match self.decoder.decode(&self.packet) {
                Ok(Some(y)) => {
                    if let Some(img) = Self::to_rgb(&y) {
                        self.pending.push_back(img);
                    }
                }
                Ok(None) => {}
                Err(e) => {
                    self.failed = true;
                    return Some(Err(MediaError(format!(
                        "{}: H.264 frame {id} does not decode: {}",
                        self.name,
                        h264_said(&e)
                    ))));
                }
            }
        }
    }
}

/// Writes frames as an H.264 video in an MP4 file (OpenH264's encoder, the
/// `mp4` crate's muxer): what a drone's recorder gives, for runs of the
/// pipeline on encoded video.
pub struct VideoWriter {
    path: PathBuf,
    mp4: Option<mp4::Mp4Writer<std::io::BufWriter<std::fs::File>>>,
    encoder: openh264::encoder::Encoder,
    size: (u32, u32),
    timescale: u32,
    index: u64,
}

/// One encoded frame, split for MP4: parameter sets (for the track's
/// header) and the rest as one sample of length-prefixed NAL units.
struct Coded {
    sps: Option<Vec<u8>>,
    pps: Option<Vec<u8>>,
    sample: Vec<u8>,
    is_sync: bool,
    skipped: bool,
}

impl Coded {
    fn of(bits: &openh264::encoder::EncodedBitStream<'_>) -> Coded {
        use openh264::encoder::FrameType;
        let (mut sps, mut pps, mut sample) = (None, None, Vec::new());
        for l in 0..bits.num_layers() {
            let Some(layer) = bits.layer(l) else { continue };
            for n in 0..layer.nal_count() {
                let Some(nal) = layer.nal_unit(n).map(strip_start_code) else {
                    continue;
                };
                match nal.first().map(|b| b & 0x1f) {
                    Some(7) => sps = Some(nal.to_vec()),
                    Some(8) => pps = Some(nal.to_vec()),
                    Some(_) => {
                        sample.extend_from_slice(&(nal.len() as u32).to_be_bytes());
                        sample.extend_from_slice(nal);
                    }
                    None => {}
                }
            }
        }
        let kind = bits.frame_type();
        Coded {
            sps,
            pps,
            skipped: kind == FrameType::Skip || sample.is_empty(),
            is_sync: matches!(kind, FrameType::IDR | FrameType::I),
            sample,
        }
    }
}

/// A NAL unit of an Annex B stream without its start code.
fn strip_start_code(nal: &[u8]) -> &[u8] {
    nal.strip_prefix(&[0, 0, 0, 1][..])
        .or_else(|| nal.strip_prefix(&[0, 0, 1][..]))
        .unwrap_or(nal)
}

/// Appends the NAL units of an AVCC sample (each prefixed by its length in
/// `length_size` big-endian bytes, as MP4 stores them) to `out` as Annex B
/// (each after a start code), as the decoder reads them; a unit cut short
/// or of length 0 ends the sample.
fn avcc_to_annex_b(sample: &[u8], length_size: usize, out: &mut Vec<u8>) {
    let mut p = 0;
    while p + length_size <= sample.len() {
        let n = sample[p..p + length_size]
            .iter()
            .fold(0usize, |a, &x| (a << 8) | usize::from(x));
        p += length_size;
        if n == 0 || p + n > sample.len() {
            break;
        }
        out.extend_from_slice(&[0, 0, 0, 1]);
        out.extend_from_slice(&sample[p..p + n]);
        p += n;
    }
}

/// OpenH264's encoder for `width` × `height` frames (both even, at most
/// 4096) at `fps` and `bitrate_bps`, as a drone's recorder or video link
/// would encode them: the bit rate held by rate control, a key frame each
/// second. `what` names the output in errors.
fn encoder(
    what: &str,
    width: u32,
    height: u32,
    fps: f64,
    bitrate_bps: u32,
) -> Result<openh264::encoder::Encoder, MediaError> {
    use openh264::encoder::{BitRate, Encoder, EncoderConfig, FrameRate, IntraFramePeriod, RateControlMode};
    if width == 0 || height == 0 || width % 2 != 0 || height % 2 != 0 || width > 4096 || height > 4096 {
        return Err(MediaError(format!(
            "{what}: H.264 frames must have even sides up to 4096 px, not {width}x{height}"
        )));
    }
    if !(fps.is_finite() && (1.0..=240.0).contains(&fps)) || bitrate_bps < 10_000 {
        return Err(MediaError(format!(
            "{what}: frame rate {fps} (1-240) or bit rate {bitrate_bps} bit/s (>= 10000) out of range"
        )));
    }
    let config = EncoderConfig::new()
        .bitrate(BitRate::from_bps(bitrate_bps))
        .max_frame_rate(FrameRate::from_hz(fps as f32))
        // The bit rate held by the encoder's rate control, which may
        // skip a frame to do so (the caller encodes it again).
        .rate_control_mode(RateControlMode::Bitrate)
        .skip_frames(true)
        // A key frame each second: a stream served from the file can be
        // joined mid-way (RTSP, RTP over UDP), and seeking is quick.
        .intra_frame_period(IntraFramePeriod::from_num_frames((fps.round() as u32).max(1)));
    Encoder::with_api_config(openh264::OpenH264API::from_source(), config)
        .map_err(|e| MediaError(format!("the H.264 encoder does not start: {}", h264_said(&e))))
}

/// Encodes `frame` (of `size`), encoding it again as an intra frame when
/// the rate control skips it, so that no frame is lost (the frames' times
/// are their indices). `what` names the output in errors.
fn encode_whole(
    encoder: &mut openh264::encoder::Encoder,
    size: (u32, u32),
    frame: &RgbImage,
    what: &str,
    index: u64,
) -> Result<Coded, MediaError> {
    use openh264::formats::{RgbSliceU8, YUVBuffer};
    if frame.dimensions() != size {
        return Err(MediaError(format!(
            "{what}: frame {index} is {}x{}, the video {}x{}",
            frame.width(),
            frame.height(),
            size.0,
            size.1
        )));
    }
    let yuv = YUVBuffer::from_rgb_source(RgbSliceU8::new(frame.as_raw(), (size.0 as usize, size.1 as usize)));
    let fail = |e: openh264::Error| MediaError(format!("{what}: frame {index} does not encode: {}", h264_said(&e)));
    let mut coded = Coded::of(&encoder.encode(&yuv).map_err(fail)?);
    if coded.skipped {
        encoder.force_intra_frame();
        coded = Coded::of(&encoder.encode(&yuv).map_err(fail)?);
    }
    if coded.skipped {
        return Err(MediaError(format!(
            "{what}: the encoder skips frame {index} even as an intra frame: the bit rate is too low"
        )));
    }
    Ok(coded)
}

/// Frames through an H.264 link and back, in memory: each frame encoded by
/// OpenH264 (as [`VideoWriter`] encodes, rate control and a key frame each
/// second) and decoded at once, so that what comes out carries the codec's
/// blocks, ringing and smoothing at the link's bit rate, as a drone's
/// stream does. OpenH264's baseline stream has no reordered frames, so each
/// frame decodes as soon as it is coded.
pub struct H264Link {
    encoder: openh264::encoder::Encoder,
    decoder: openh264::decoder::Decoder,
    size: (u32, u32),
    index: u64,
    packet: Vec<u8>,
}

impl H264Link {
    /// A link for `width` × `height` frames (both even) at `fps`,
    /// `bitrate_bps`.
    pub fn new(width: u32, height: u32, fps: f64, bitrate_bps: u32) -> Result<H264Link, MediaError> {
        let encoder = encoder("the H.264 link", width, height, fps, bitrate_bps)?;
        let decoder = openh264::decoder::Decoder::new()
            .map_err(|e| MediaError(format!("the H.264 decoder does not start: {}", h264_said(&e))))?;
        Ok(H264Link {
            encoder,
            decoder,
            size: (width, height),
            index: 0,
            packet: Vec::new(),
        })
    }

    /// `frame` as it arrives at the other end of the link, decoded into
    /// its own buffer (no new image a frame).
    pub fn pass(&mut self, frame: &mut RgbImage) -> Result<(), MediaError> {
        let index = self.index;
        let coded = encode_whole(&mut self.encoder, self.size, frame, "the H.264 link", index)?;
        // The parameter sets and the sample's NAL units, as Annex B.
        self.packet.clear();
        for nal in [&coded.sps, &coded.pps].into_iter().flatten() {
            self.packet.extend_from_slice(&[0, 0, 0, 1]);
            self.packet.extend_from_slice(nal);
        }
        avcc_to_annex_b(&coded.sample, 4, &mut self.packet);
        let said = |e: openh264::Error| {
            MediaError(format!(
                "the H.264 link: frame {index} does not decode: {}",
                h264_said(&e)
            ))
        };
        use openh264::formats::YUVSource;
        let decoded = self.decoder.decode(&self.packet).map_err(said)?;
        self.index += 1;
        match decoded {
            Some(yuv) if yuv.dimensions() == (self.size.0 as usize, self.size.1 as usize) => {
                yuv.write_rgb8(frame);
                Ok(())
            }
            _ => Err(MediaError(format!(
                "the H.264 link: frame {index} came out of the decoder late, empty or of another size"
            ))),
        }
    }

    /// Frames passed so far.
    pub fn frames(&self) -> u64 {
        self.index
    }
}

impl VideoWriter {
    /// A new video of `width` × `height` frames (both even) at `fps`,
    /// encoded at `bitrate_bps`.
    pub fn create(path: &Path, width: u32, height: u32, fps: f64, bitrate_bps: u32) -> Result<VideoWriter, MediaError> {
        let encoder = encoder(&path.display().to_string(), width, height, fps, bitrate_bps)?;
        let file =
            std::fs::File::create(path).map_err(|e| MediaError(format!("cannot create {}: {e}", path.display())))?;
        let brand = |s: &str| {
            s.parse::<mp4::FourCC>()
                .map_err(|e| MediaError(format!("MP4 brand {s}: {e}")))
        };
        let config = mp4::Mp4Config {
            major_brand: brand("isom")?,
            minor_version: 512,
            compatible_brands: vec![brand("isom")?, brand("iso2")?, brand("avc1")?, brand("mp41")?],
            timescale: 1000,
        };
        let mp4 = mp4::Mp4Writer::write_start(std::io::BufWriter::new(file), &config)
            .map_err(|e| MediaError(format!("{}: {e}", path.display())))?;
        Ok(VideoWriter {
            path: path.to_path_buf(),
            mp4: Some(mp4),
            encoder,
            size: (width, height),
            // A frame lasts 1000 ticks.
            timescale: (fps * 1000.0).round() as u32,
            index: 0,
        })
    }

    /// Encodes one frame (of the video's size) and appends it.
    pub fn write(&mut self, frame: &RgbImage) -> Result<(), MediaError> {
        let coded = encode_whole(
            &mut self.encoder,
            self.size,
            frame,
            &self.path.display().to_string(),
            self.index,
        )?;
        let Coded {
            sps,
            pps,
            sample,
            is_sync,
            ..
        } = coded;
        let Some(mp4) = self.mp4.as_mut() else {
            return Err(MediaError(format!("{}: already finished", self.path.display())));
        };
        let err = |e: mp4::Error| MediaError(format!("{}: {e}", self.path.display()));
        if self.index == 0 {
            let (Some(sps), Some(pps)) = (sps, pps) else {
                return Err(MediaError(format!(
                    "{}: the encoder gave no SPS/PPS with the first frame",
                    self.path.display()
                )));
            };
            mp4.add_track(&mp4::TrackConfig {
                track_type: mp4::TrackType::Video,
                timescale: self.timescale,
                language: "und".into(),
                media_conf: mp4::MediaConfig::AvcConfig(mp4::AvcConfig {
                    width: self.size.0 as u16,
                    height: self.size.1 as u16,
                    seq_param_set: sps,
                    pic_param_set: pps,
                }),
            })
            .map_err(err)?;
        }
        mp4.write_sample(
            1,
            &mp4::Mp4Sample {
                start_time: self.index * 1000,
                duration: 1000,
                rendering_offset: 0,
                is_sync,
                bytes: bytes::Bytes::from(sample),
            },
        )
        .map_err(err)?;
        self.index += 1;
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.index
    }

    /// Writes the index and closes the file.
    pub fn finish(mut self) -> Result<(), MediaError> {
        let Some(mut mp4) = self.mp4.take() else { return Ok(()) };
        let path = self.path.display().to_string();
        mp4.write_end().map_err(|e| MediaError(format!("{path}: {e}")))?;
        use std::io::Write;
        mp4.into_writer()
            .flush()
            .map_err(|e| MediaError(format!("{path}: {e}")))
    }
}

/// A decoded picture as an image of its own (each frame is handed out
/// owned, so it is written straight into its buffer, no copy).
pub(crate) fn yuv_to_rgb(yuv: &openh264::decoder::DecodedYUV<'_>) -> Option<RgbImage> {
    use openh264::formats::YUVSource;
    let (w, h) = yuv.dimensions();
    let mut rgb = vec![0; w * h * 3];
    yuv.write_rgb8(&mut rgb);
    RgbImage::from_raw(w as u32, h as u32, rgb)
}

/// OpenH264's error in words: its native codes and conversion messages mean
/// little to a user, so say what they mean and keep the original after it.
pub fn h264_said(e: &openh264::Error) -> String {
    let raw = e.to_string();
    let meaning = if raw.contains("Native") {
        "the data is damaged or uses H.264 features OpenH264 does not read (it reads the Constrained Baseline profile best)"
    } else if raw.contains("covert") || raw.contains("convert") {
        "a size or setting is out of what OpenH264 accepts (frame sides must be even and at most 3840x2160 for the encoder)"
    } else {
        "OpenH264 failed"
    };
    format!("{meaning} (OpenH264: {raw})")
}
