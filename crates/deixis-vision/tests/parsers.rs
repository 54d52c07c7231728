//! Property tests of the binary readers: a TFLite model with bytes changed
//! or cut, and an MP4 video with bytes changed or cut, give an error or a
//! result — never a panic.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use std::sync::OnceLock;

fn detector() -> &'static [u8] {
    static B: OnceLock<Vec<u8>> = OnceLock::new();
    B.get_or_init(|| {
        std::fs::read(deixis_vision::blazepose::default_model_dir().join("pose_detection.tflite"))
            .expect("the models: run scripts/fetch-models.sh")
    })
}

fn video() -> &'static [u8] {
    static B: OnceLock<Vec<u8>> = OnceLock::new();
    B.get_or_init(|| std::fs::read(deixis_core::testdata::path("openpose/sign-video/video.mp4")).unwrap())
}

fn mutate(src: &[u8], edits: &[(usize, u8)], cut: usize) -> Vec<u8> {
    let mut b = src.to_vec();
    for &(at, v) in edits {
        let n = b.len();
        b[at % n] = v;
    }
    b.truncate(b.len() - cut % b.len());
    b
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    #[test]
    fn tflite_reader_survives_any_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        let _ = deixis_vision::tflite::read(&bytes);
    }

    #[test]
    fn tflite_preparation_survives_a_damaged_model(
        edits in proptest::collection::vec((0usize..3_000_000, any::<u8>()), 1..8),
        cut in prop_oneof![Just(0usize), 0usize..3_000_000],
    ) {
        let b = mutate(detector(), &edits, cut);
        if let Ok(mut g) = deixis_vision::tflite::read(&b) {
            if deixis_vision::tflite::prepare(&mut g).is_ok() {
                let _ = deixis_vision::tflite::write(&g);
                let _ = deixis_vision::onnx::to_onnx(&g);
            }
        }
    }

    #[test]
    fn video_reader_survives_a_damaged_file(
        edits in proptest::collection::vec((0usize..60_000, any::<u8>()), 0..6),
        cut in 0usize..60_000,
    ) {
        let b = mutate(video(), &edits, cut);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.mp4");
        std::fs::write(&p, &b).unwrap();
        if let Ok(frames) = deixis_vision::media::Frames::open(&p, None) {
            for f in frames.take(12) {
                if f.is_err() {
                    break;
                }
            }
        }
    }
}
