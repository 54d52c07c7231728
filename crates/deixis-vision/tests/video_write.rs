//! H.264/MP4 writing, read back through the project's own decoder.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_vision::media::{Frames, H264Link, VideoWriter};
use image::RgbImage;

/// A textured frame that moves by `shift` px (smooth value noise, so that the
/// encoder has detail to keep and motion to predict).
fn frame(w: u32, h: u32, shift: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let (u, v) = (f64::from(x + shift), f64::from(y));
        let g = 128.0 + 60.0 * (u / 9.0).sin() * (v / 7.0).cos() + 40.0 * ((u + v) / 23.0).sin();
        let g = g.round().clamp(0.0, 255.0) as u8;
        image::Rgb([g, g, g])
    })
}

#[test]
fn frames_written_read_back_alike() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.mp4");
    let (w, h) = (320, 240);
    let mut v = VideoWriter::create(&path, w, h, 30.0, 2_000_000).unwrap();
    for i in 0..20 {
        v.write(&frame(w, h, 2 * i)).unwrap();
    }
    assert_eq!(v.frames(), 20);
    v.finish().unwrap();
    let back: Vec<_> = Frames::open(&path, None).unwrap().map(|f| f.unwrap()).collect();
    assert_eq!(back.len(), 20);
    for (i, f) in back.iter().enumerate() {
        assert_eq!(f.index, i as u64);
        assert!((f.t - i as f64 / 30.0).abs() < 1e-9, "frame {i} at {} s", f.t);
        let want = frame(w, h, 2 * i as u32);
        // PSNR of the grey level (the codec's colour conversion and
        // quantisation are the only losses).
        let mse = f
            .image
            .pixels()
            .zip(want.pixels())
            .map(|(a, b)| (f64::from(a[1]) - f64::from(b[1])).powi(2))
            .sum::<f64>()
            / f64::from(w * h);
        let psnr = 10.0 * (255.0 * 255.0 / mse.max(1e-9)).log10();
        assert!(psnr > 30.0, "frame {i}: PSNR {psnr:.1} dB");
    }
}

/// PSNR of the grey level (green channel) of `a` against `b`, dB.
fn psnr(a: &RgbImage, b: &RgbImage) -> f64 {
    let mse = a
        .pixels()
        .zip(b.pixels())
        .map(|(x, y)| (f64::from(x[1]) - f64::from(y[1])).powi(2))
        .sum::<f64>()
        / f64::from(a.width() * a.height());
    10.0 * (255.0 * 255.0 / mse.max(1e-9)).log10()
}

/// The link in memory gives each frame as the same encoder's MP4 file,
/// read back, gives it: byte for byte, frame for frame, and the same on
/// every run. A lower bit rate costs detail.
#[test]
fn the_h264_link_gives_what_the_file_gives() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("link.mp4");
    let (w, h) = (320, 240);
    let mut v = VideoWriter::create(&path, w, h, 16.0, 300_000).unwrap();
    let mut link = H264Link::new(w, h, 16.0, 300_000).unwrap();
    let mut again = H264Link::new(w, h, 16.0, 300_000).unwrap();
    let mut passed = Vec::new();
    for i in 0..24 {
        let f = frame(w, h, 3 * i);
        v.write(&f).unwrap();
        let (mut out, mut out_again) = (f.clone(), f.clone());
        link.pass(&mut out).unwrap();
        again.pass(&mut out_again).unwrap();
        assert_eq!(out, out_again, "frame {i} differs between runs");
        passed.push(out);
    }
    assert_eq!(link.frames(), 24);
    v.finish().unwrap();
    let back: Vec<_> = Frames::open(&path, None).unwrap().map(|f| f.unwrap().image).collect();
    assert_eq!(back.len(), passed.len());
    for (i, (a, b)) in back.iter().zip(&passed).enumerate() {
        assert!(a == b, "frame {i}: the link's picture is not the file's");
    }
    // Compression is there, and grows as the rate falls.
    let mean_psnr = |bps: u32| {
        let mut l = H264Link::new(w, h, 16.0, bps).unwrap();
        (0..24)
            .map(|i| {
                let f = frame(w, h, 3 * i);
                let mut out = f.clone();
                l.pass(&mut out).unwrap();
                psnr(&out, &f)
            })
            .sum::<f64>()
            / 24.0
    };
    let (high, low) = (mean_psnr(2_000_000), mean_psnr(100_000));
    eprintln!("link PSNR: {high:.2} dB at 2 Mbit/s, {low:.2} dB at 100 kbit/s");
    // Measured: 45.71 and 40.47 dB (OpenH264 is deterministic; the
    // tolerance is for another CPU's code path).
    assert!(
        (high - 45.71).abs() < 0.5 && (low - 40.47).abs() < 0.5,
        "{high:.2} / {low:.2} dB"
    );
    // A frame of another size than the link's, and bad settings.
    let e = link.pass(&mut frame(160, 120, 0)).unwrap_err();
    assert!(e.to_string().contains("160x120"), "{e}");
    assert!(H264Link::new(321, 240, 16.0, 300_000).is_err());
    assert!(H264Link::new(320, 240, 16.0, 10).is_err());
}

#[test]
fn bad_sizes_and_rates_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mp4");
    for (w, h, fps, bps) in [
        (321, 240, 30.0, 2_000_000),
        (0, 240, 30.0, 2_000_000),
        (320, 240, f64::NAN, 2_000_000),
        (320, 240, 30.0, 10),
    ] {
        let e = VideoWriter::create(&path, w, h, fps, bps).err().unwrap();
        assert!(e.to_string().contains("bad.mp4"), "{e}");
    }
    // A frame of another size than the video's.
    let mut v = VideoWriter::create(&path, 320, 240, 30.0, 2_000_000).unwrap();
    let e = v.write(&frame(160, 120, 0)).unwrap_err();
    assert!(e.to_string().contains("160x120"), "{e}");
}

/// At a bit rate far too low for the frames, the rate control wants to skip
/// frames: every frame is still in the file (a skipped one encoded again
/// as an intra frame), or the writer says the rate is too low; never a
/// frame silently lost.
#[test]
fn a_starved_bit_rate_loses_no_frame() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("starved.mp4");
    let mut v = VideoWriter::create(&path, 320, 240, 30.0, 10_000).unwrap();
    let mut written = 0;
    for i in 0..30 {
        match v.write(&frame(320, 240, 17 * i)) {
            Ok(()) => written += 1,
            Err(e) => {
                assert!(e.to_string().contains("bit rate is too low"), "{e}");
                break;
            }
        }
    }
    v.finish().unwrap();
    let back = Frames::open(&path, None)
        .unwrap()
        .inspect(|f| assert!(f.is_ok(), "{f:?}"))
        .count();
    eprintln!("10 kbit/s: {written} frames written, {back} read back");
    assert_eq!(back, written);
}
