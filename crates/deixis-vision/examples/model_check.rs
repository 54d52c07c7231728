//! Loads a TFLite model through the preparation and tract, runs it on zeros
//! and prints the outputs' sizes and the time of one call.
use deixis_vision::infer::{Backend, Tract};
fn main() -> Result<(), Box<dyn std::error::Error>> {
    for p in std::env::args().skip(1) {
        let t0 = std::time::Instant::now();
        let mut m = Tract::load(std::path::Path::new(&p))?;
        let n: usize = m.input_shape().iter().product();
        println!("{p}: loaded in {:?}, input {:?}", t0.elapsed(), m.input_shape());
        let mut out = Vec::new();
        let input = vec![0.5f32; n];
        for _ in 0..3 {
            let t = std::time::Instant::now();
            m.run(&input, &mut out)?;
            println!(
                "  run {:?}: {:?}",
                t.elapsed(),
                out.iter().map(|o| o.len()).collect::<Vec<_>>()
            );
        }
    }
    Ok(())
}
