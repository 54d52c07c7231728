//! The decisions' confidence (`deixis_core::confidence`) on held-out
//! simulated trials: fitted on seed 1 (3 repeats), checked here on seed 2.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::confidence::ece;
use deixis_core::select::Method;
use deixis_sim::experiment::{judged_trials, reliability_of, Judged};

/// Expected calibration error on seed 2 (Table 2, Table 3 and the gestures,
/// 1124 trials per method) as `fit_confidence` measured it when it wrote
/// `data/confidence.json`, and on Table 2 and 3 alone (500 trials).
const ECE_ALL: [(Method, f64); 3] = [
    (Method::FusedRay, 0.0074),
    (Method::Paper2d, 0.0348),
    (Method::Paper3d, 0.0617),
];
const ECE_POINTING: [(Method, f64); 3] = [
    (Method::FusedRay, 0.0202),
    (Method::Paper2d, 0.0934),
    (Method::Paper3d, 0.1400),
];
/// How far a figure may move (the bins' edges make it jump a little when
/// a decision's evidence changes).
const ECE_TOL: f64 = 0.005;
/// The bar for the default method.
const ECE_BAR: f64 = 0.05;

#[test]
fn held_out_decisions_are_calibrated() {
    let judged = judged_trials(&Method::ALL, 1, 2);
    for ((m, all), (_, pointing)) in ECE_ALL.iter().zip(ECE_POINTING) {
        let mine: Vec<Judged> = judged
            .iter()
            .filter(|j| j.decision.method == m.name())
            .cloned()
            .collect();
        assert_eq!(mine.len(), 1124, "{}", m.name());
        assert!(mine.iter().all(|j| j.decision.confidence.is_some()));
        let e_all = ece(&reliability_of(&mine)).unwrap();
        let paper: Vec<Judged> = mine
            .iter()
            .filter(|j| !j.decision.trial.starts_with("g-"))
            .cloned()
            .collect();
        let e_pointing = ece(&reliability_of(&paper)).unwrap();
        eprintln!(
            "{}: ECE {e_all:.4} on all {} trials, {e_pointing:.4} on the {} of Tables 2 and 3",
            m.name(),
            mine.len(),
            paper.len()
        );
        assert!(
            (e_all - all).abs() < ECE_TOL,
            "{}: ECE {e_all:.4}, measured {all}",
            m.name()
        );
        assert!(
            (e_pointing - pointing).abs() < ECE_TOL,
            "{}: ECE {e_pointing:.4} on Tables 2 and 3, measured {pointing}",
            m.name()
        );
    }
    // The default method meets the bar on both sets; the paper's methods
    // are calibrated on the mix but not on the pointing trials alone (their
    // votes do not tell their misses from the trials meant for none).
    assert!(ECE_ALL[0].1 <= ECE_BAR && ECE_POINTING[0].1 <= ECE_BAR);
}
