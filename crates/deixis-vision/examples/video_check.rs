//! Decodes a video and prints each frame's size and mean colour.
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let p = std::env::args().nth(1).unwrap_or_default();
    for f in deixis_vision::media::Frames::open(std::path::Path::new(&p), None)? {
        let f = f?;
        let m: f64 = f.image.as_raw().iter().map(|&v| f64::from(v)).sum::<f64>() / f.image.as_raw().len() as f64;
        println!(
            "{} {} t={:.3} {}x{} mean {m:.1}",
            f.source,
            f.index,
            f.t,
            f.image.width(),
            f.image.height()
        );
    }
    Ok(())
}
