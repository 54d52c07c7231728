//! Converts a TFLite model to ONNX and compares tract's outputs on both.
use deixis_vision::infer::{Backend, Tract};
fn main() -> Result<(), Box<dyn std::error::Error>> {
    for p in std::env::args().skip(1) {
        let bytes = std::fs::read(&p)?;
        let onnx = deixis_vision::onnx::tflite_to_onnx(&bytes)?;
        std::fs::write(
            format!(
                "/tmp/{}.onnx",
                std::path::Path::new(&p)
                    .file_stem()
                    .and_then(|s| s.to_str())
                    .unwrap_or("m")
            ),
            &onnx,
        )?;
        let mut a = Tract::from_tflite_bytes(&bytes)?;
        let mut b = Tract::from_onnx_bytes(&onnx)?;
        let n: usize = a.input_shape().iter().product();
        let input: Vec<f32> = (0..n).map(|i| ((i * 7919) % 255) as f32 / 255.0).collect();
        let (mut oa, mut ob) = (Vec::new(), Vec::new());
        a.run(&input, &mut oa)?;
        let t = std::time::Instant::now();
        b.run(&input, &mut ob)?;
        println!("{p}: onnx {} bytes, onnx run {:?}", onnx.len(), t.elapsed());
        for (x, y) in oa.iter().zip(ob.iter()) {
            let d = x.iter().zip(y.iter()).map(|(p, q)| (p - q).abs()).fold(0f32, f32::max);
            let m = x.iter().map(|v| v.abs()).fold(0f32, f32::max);
            println!("  {} values, max |diff| {d:e} (max |value| {m})", x.len());
        }
    }
    Ok(())
}
