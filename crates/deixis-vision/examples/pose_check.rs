//! Compares our BlazePose landmarks with MediaPipe's golden file.
use deixis_vision::blazepose::*;
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let golden: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(
        "crates/deixis-vision/tests/data/mediapipe-people.json",
    )?)?;
    let mut est = PoseEstimator::load_tract(
        &default_model_dir(),
        PoseOptions {
            tracking: false,
            tiles: std::env::var("TILES").is_ok(),
            ..Default::default()
        },
    )?;
    for e in golden["images"].as_array().into_iter().flatten() {
        let name = e["image"].as_str().unwrap_or("");
        let img = image::open(format!("../shared/data/people/{name}"))?.to_rgb8();
        let t = std::time::Instant::now();
        let people = est.process(&img)?;
        let dt = t.elapsed();
        let mut line = format!("{name}: {} people {:?}", people.len(), dt);
        if let Some(g) = e["landmarks"].as_array() {
            let gx: Vec<(f64, f64, f64)> = g
                .iter()
                .map(|l| {
                    (
                        l[0].as_f64().unwrap_or(0.0),
                        l[1].as_f64().unwrap_or(0.0),
                        l[3].as_f64().unwrap_or(0.0),
                    )
                })
                .collect();
            let best = people
                .iter()
                .map(|p| {
                    let mut d: Vec<f64> = (0..33)
                        .filter(|&k| gx[k].2 > 0.5)
                        .map(|k| (p.landmarks[k].x - gx[k].0).hypot(p.landmarks[k].y - gx[k].1))
                        .collect();
                    d.sort_by(f64::total_cmp);
                    d.get(d.len() / 2).copied().unwrap_or(f64::NAN)
                })
                .fold(f64::INFINITY, f64::min);
            line += &format!(" median visible err {best:.2} px");
        }
        println!("{line}");
    }
    Ok(())
}
