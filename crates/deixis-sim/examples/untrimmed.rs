//! Untrimmed streams decided per pointing hold, scored as events:
//! `cargo run --release -p deixis-sim --example untrimmed -- [STREAMS SEED]`.

use deixis_core::engine::SelectOptions;
use deixis_core::hold::HoldParams;
use deixis_core::select::Method;
use deixis_sim::experiment::untrimmed_score;
use deixis_sim::protocol::untrimmed;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize, d: u64| -> Result<u64, String> {
        args.get(i)
            .map_or(Ok(d), |s| s.parse().map_err(|e| format!("argument {i} `{s}`: {e}")))
    };
    let (n, seed) = (num(0, 24)?, num(1, 1)?);
    let streams = untrimmed(usize::try_from(n).map_err(|e| e.to_string())?, seed);
    let events: usize = streams
        .iter()
        .map(|s| s.segments.iter().filter(|g| g.pointing() && g.window.is_some()).count())
        .sum();
    println!(
        "{} streams of 60 s (seed {seed}), {events} pointing gestures at a window",
        streams.len()
    );
    for m in Method::ALL {
        let opts = SelectOptions {
            method: m,
            ..SelectOptions::default()
        };
        let (s, ds) = untrimmed_score(&streams, opts, HoldParams::default());
        let decided: usize = ds.iter().map(Vec::len).sum();
        println!(
            "{}: {decided} holds decided; TP {} FP {} FN {}; event F1 {:.3}; quiet 4-s stretches {}/{} ({:.1}%)",
            m.name(),
            s.tp,
            s.fp,
            s.fn_,
            s.f1().unwrap_or(f64::NAN),
            s.quiet,
            s.stretches,
            100.0 * s.quiet_share().unwrap_or(f64::NAN)
        );
        if std::env::var_os("VERBOSE").is_some() && m == Method::FusedRay {
            for (st, d) in streams.iter().zip(&ds) {
                println!("{}", st.name);
                for g in &st.segments {
                    println!("  {:6.2}-{:6.2} {:12} {:?}", g.t0, g.t1, g.what, g.window);
                }
                for x in d {
                    println!(
                        "  decided {:?} {:?} {:?}",
                        x.span_s,
                        x.window,
                        x.gesture.map(|g| g.pointing)
                    );
                }
            }
        }
    }
    Ok(())
}
