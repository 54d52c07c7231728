//! Untrimmed streams (no `trial`): each pointing hold found and decided
//! once (`deixis_core::hold`), scored as events.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::engine::SelectOptions;
use deixis_core::hold::HoldParams;
use deixis_core::log::{decision_to_json, read_log, write_log};
use deixis_core::select::Method;
use deixis_sim::experiment::untrimmed_score;
use deixis_sim::protocol::{untrimmed, STREAM_S};

/// 24 streams of 60 s, seed 1 (119 pointing gestures at a window, 153
/// 4-s stretches without pointing), as measured by
/// `cargo run --release -p deixis-sim --example untrimmed -- 24 1`.
const STREAMS: usize = 24;
const EVENTS: usize = 119;
/// `fused-ray`: TP, FP, FN and the quiet stretches.
const FUSED: (usize, usize, usize, usize, usize) = (104, 7, 15, 153, 153);
/// A few events either way (a change of a hold's edges moves one or two).
const EVENT_TOL: usize = 3;

#[test]
fn each_pointing_gesture_is_decided_once_and_nothing_elsewhere() {
    let streams = untrimmed(STREAMS, 1);
    let events: usize = streams
        .iter()
        .map(|s| s.segments.iter().filter(|g| g.pointing() && g.window.is_some()).count())
        .sum();
    assert_eq!(events, EVENTS);
    for s in &streams {
        assert!(s.log.frames.iter().all(|f| f.trial.is_none()));
        let end = s.segments.last().unwrap().t1;
        assert!((end - STREAM_S).abs() < 0.1, "{}: {end} s", s.name);
    }
    let (score, decisions) = untrimmed_score(&streams, SelectOptions::default(), HoldParams::default());
    eprintln!("{score:?}, F1 {:?}", score.f1());
    let (tp, fp, fn_, stretches, quiet) = FUSED;
    assert!(score.tp.abs_diff(tp) <= EVENT_TOL, "TP {} (measured {tp})", score.tp);
    assert!(score.fp.abs_diff(fp) <= EVENT_TOL, "FP {} (measured {fp})", score.fp);
    assert!(
        score.fn_.abs_diff(fn_) <= EVENT_TOL,
        "FN {} (measured {fn_})",
        score.fn_
    );
    assert_eq!(score.stretches, stretches);
    assert!(score.quiet + 1 >= quiet, "quiet {} of {stretches}", score.quiet);
    // Every decision names its hold and carries its span.
    for ds in &decisions {
        for (i, d) in ds.iter().enumerate() {
            assert_eq!(d.trial, format!("hold-{}", i + 1));
            let [a, b] = d.span_s.unwrap();
            // At most 4 s and a frame.
            assert!(
                a <= b && b - a <= HoldParams::default().max_s + 1.0 / 16.0 + 1e-9,
                "{a}-{b}"
            );
            let line = decision_to_json(d);
            assert!(line.contains("\"t_start\":") && line.contains("\"t_end\":"), "{line}");
        }
    }
    // Deterministic, and the same through the log's text (as `select` reads it).
    let again = untrimmed(1, 1).remove(0);
    let text = write_log(&streams[0].log);
    assert_eq!(write_log(&again.log), text);
    let read = read_log(&text).unwrap();
    let (s1, d1) = untrimmed_score(&[streams[0].clone()], SelectOptions::default(), HoldParams::default());
    let back = deixis_sim::protocol::Stream {
        log: read,
        ..streams[0].clone()
    };
    let (s2, d2) = untrimmed_score(&[back], SelectOptions::default(), HoldParams::default());
    assert_eq!((s1, d1.len()), (s2, d2.len()));
}

#[test]
fn the_paper_methods_decide_per_hold_too() {
    let streams = untrimmed(6, 1);
    for m in [Method::Paper2d, Method::Paper3d] {
        let opts = SelectOptions {
            method: m,
            ..SelectOptions::default()
        };
        let (_, ds) = untrimmed_score(&streams, opts, HoldParams::default());
        assert!(ds.iter().flatten().all(|d| d.span_s.is_some() && d.method == m.name()));
    }
}
