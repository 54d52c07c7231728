//! Frames from image files, folders of images and H.264 video (MP4/MOV),
//! decoded for real: JPEG and PNG by the `image` crate, the MP4 container by
//! `mp4`, H.264 by Cisco's OpenH264 (compiled from source by the `openh264`
//! crate; no system library needed).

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
        let mut decoder = openh264::decoder::Decoder::new().map_err(|e| MediaError(format!("H.264 decoder: {e}")))?;
        let mut head = Vec::new();
        for nal in [&sps, &pps] {
            head.extend_from_slice(&[0, 0, 0, 1]);
            head.extend_from_slice(nal);
        }
        decoder
            .decode(&head)
            .map_err(|e| MediaError(format!("{}: bad SPS/PPS: {e}", path.display())))?;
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

    /// The decoded picture as an image of its own (each frame is handed out
    /// owned, so it is written straight into its buffer, no copy).
    fn to_rgb(yuv: &openh264::decoder::DecodedYUV<'_>) -> Option<RgbImage> {
        use openh264::formats::YUVSource;
        let (w, h) = yuv.dimensions();
        let mut rgb = vec![0; w * h * 3];
        yuv.write_rgb8(&mut rgb);
        RgbImage::from_raw(w as u32, h as u32, rgb)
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
            // AVCC (length-prefixed NAL units) → Annex B (start codes).
            self.packet.clear();
            let b = &sample.bytes[..];
            let mut p = 0;
            let ls = self.length_size;
            while p + ls <= b.len() {
                let n = b[p..p + ls].iter().fold(0usize, |a, &x| (a << 8) | usize::from(x));
                p += ls;
                if n == 0 || p + n > b.len() {
                    break;
                }
                self.packet.extend_from_slice(&[0, 0, 0, 1]);
                self.packet.extend_from_slice(&b[p..p + n]);
                p += n;
            }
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
                        "{}: H.264 frame {id} does not decode: {e}",
                        self.name
                    ))));
                }
            }
        }
    }
}
