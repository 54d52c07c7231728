//! Fits the decisions' confidence models (`deixis_core::confidence`) on the
//! simulator's trials of one seed and checks them on another; with
//! `--pixels`, also the models for decisions from estimated keypoints, on
//! pixel-level runs that `deixis simulate --pixels --write DIR` left.
//!
//! ```text
//! cargo run --release -p deixis-sim --example fit_confidence -- \
//!     crates/deixis-core/data/confidence.json [FIT_SEED REPEAT HELD_OUT_SEED] \
//!     [--pixels DIR,DIR,... --pixels-held-out DIR,DIR,...]
//! ```
//!
//! Defaults: fitted on seed 1 with 3 repeats of the Table 2, Table 3 and
//! gesture protocols, checked on seed 2 (1 repeat). Prints each method's
//! reliability curve and expected calibration error on the held-out trials.
//! A pixel-level folder is read as `deixis select` and `deixis eval` read
//! it: its one `*-truth.jsonl`, and every other `*.jsonl` but the
//! `*-decisions-*.jsonl` as a log; its decisions are made again from the
//! logs.

use deixis_core::confidence::features;
use deixis_core::confidence::{ece, fit, reliability, MethodModel, Model, BINS, FEATURES, FEATURE_NAMES};
use deixis_core::select::Method;
use deixis_sim::experiment::{judged_of, judged_trials, Judged};
use deixis_sim::protocol::SimRun;
use serde_json::json;
use std::path::Path;

const L2: f64 = 1e-3;
const ITERATIONS: usize = 100;
/// The largest log or truth file a folder may hold (the CLI's bound).
const MAX_FILE_BYTES: u64 = 1 << 30;

/// The logs and truth a `simulate --pixels --write` folder holds.
fn read_dir(dir: &Path) -> Result<SimRun, String> {
    let cannot = |e: String| format!("{}: {e}", dir.display());
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map_err(|e| cannot(e.to_string()))?
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter_map(|e| e.file_name().to_str().map(str::to_string))
        .filter(|n| n.ends_with(".jsonl") && !n.contains("-decisions-"))
        .collect();
    names.sort();
    // Sized before it is read, as `deixis select` and `eval` size theirs.
    let text = |n: &str| -> Result<String, String> {
        let p = dir.join(n);
        let len = std::fs::metadata(&p).map_err(|e| cannot(format!("{n}: {e}")))?.len();
        if len > MAX_FILE_BYTES {
            return Err(cannot(format!("{n}: {len} bytes, more than {MAX_FILE_BYTES}")));
        }
        std::fs::read_to_string(&p).map_err(|e| cannot(format!("{n}: {e}")))
    };
    let truths: Vec<&String> = names.iter().filter(|n| n.ends_with("-truth.jsonl")).collect();
    let [truth_name] = truths.as_slice() else {
        return Err(cannot(format!("{} truth files, not one", truths.len())));
    };
    let truth = deixis_core::log::read_truth(&text(truth_name)?).map_err(|e| cannot(format!("{truth_name}: {e}")))?;
    let mut logs = Vec::new();
    for n in names.iter().filter(|n| !n.ends_with("-truth.jsonl")) {
        let log = deixis_core::log::read_log(&text(n)?).map_err(|e| cannot(format!("{n}: {e}")))?;
        logs.push((n.trim_end_matches(".jsonl").to_string(), log));
    }
    if logs.is_empty() {
        return Err(cannot("no logs".into()));
    }
    Ok(SimRun { logs, truth })
}

/// The judged decisions of every method on the folders `dirs` (comma-separated).
fn judged_dirs(dirs: &str, methods: &[Method]) -> Result<Vec<Judged>, String> {
    let mut out = Vec::new();
    for d in dirs.split(',').filter(|d| !d.is_empty()) {
        out.extend(judged_of(&read_dir(Path::new(d))?, methods));
    }
    Ok(out)
}

/// One method's model fitted on `train`, checked on `held` (printed), and
/// its figures for the provenance.
fn fit_method(
    m: Method,
    train: &[Judged],
    held: &[Judged],
    estimated: bool,
    held_name: &str,
) -> (MethodModel, serde_json::Value) {
    let of = |j: &&Judged| j.decision.method == m.name();
    let samples = |window: bool| -> Vec<([f64; FEATURES], usize)> {
        train
            .iter()
            .filter(of)
            .filter(|j| j.decision.window.is_some() == window)
            .map(|j| (features(&j.decision), j.class()))
            .collect()
    };
    let (sw, sn) = (samples(true), samples(false));
    let window: [[f64; FEATURES]; 3] = fit(&sw, L2, ITERATIONS);
    let none: [[f64; FEATURES]; 2] = fit(&sn, L2, ITERATIONS);
    let model = MethodModel {
        method: m.name().to_string(),
        window,
        none: none[0],
        estimated,
    };
    let judge = |set: &[Judged]| -> Vec<(f64, bool)> {
        set.iter()
            .filter(of)
            .map(|j| {
                let c = model.assess(&features(&j.decision), j.decision.window.is_some());
                (c.of_decision(), j.right())
            })
            .collect()
    };
    let (pairs, train_pairs) = (judge(held), judge(train));
    let train_ece = ece(&reliability(&train_pairs, BINS)).unwrap_or(f64::NAN);
    let curve = reliability(&pairs, BINS);
    let e = ece(&curve).unwrap_or(f64::NAN);
    let kind = if estimated { "estimated keypoints" } else { "skeletons" };
    println!(
        "{} ({kind}): fitted on {} window and {} none decisions (ECE on them {train_ece:.4}); held out ({held_name}): {} decisions, ECE {e:.4}",
        m.name(),
        sw.len(),
        sn.len(),
        pairs.len()
    );
    println!("  confidence   decisions  mean conf  accuracy");
    for b in curve.iter().filter(|b| b.count > 0) {
        println!(
            "  {:.1}–{:.1}   {:>9}  {:>9.3}  {:>8.3}",
            b.lo, b.hi, b.count, b.confidence, b.accuracy
        );
    }
    let figures = json!({"fit_window": sw.len(), "fit_none": sn.len(), "held_out": pairs.len(), "ece_held_out": e});
    (model, figures)
}

fn main() -> Result<(), String> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut flag = |name: &str| -> Result<Option<String>, String> {
        match args.iter().position(|a| a == name) {
            None => Ok(None),
            Some(i) if i + 1 < args.len() => {
                let v = args.remove(i + 1);
                args.remove(i);
                Ok(Some(v))
            }
            Some(_) => Err(format!("{name} takes a comma-separated list of folders")),
        }
    };
    let (pixels, pixels_held) = (flag("--pixels")?, flag("--pixels-held-out")?);
    if pixels.is_some() != pixels_held.is_some() {
        return Err("--pixels and --pixels-held-out go together".into());
    }
    let out = args.first().ok_or(
        "usage: fit_confidence OUT.json [FIT_SEED REPEAT HELD_OUT_SEED] [--pixels DIRS --pixels-held-out DIRS]",
    )?;
    deixis_sim::check_replaceable(std::path::Path::new(out))?;
    let num = |i: usize, d: u64| -> Result<u64, String> {
        args.get(i)
            .map_or(Ok(d), |s| s.parse().map_err(|e| format!("argument {i} `{s}`: {e}")))
    };
    let (fit_seed, repeat, held_seed) = (num(1, 1)?, num(2, 3)?, num(3, 2)?);
    let methods = Method::ALL;
    let train = judged_trials(&methods, usize::try_from(repeat).map_err(|e| e.to_string())?, fit_seed);
    let held = judged_trials(&methods, 1, held_seed);
    let mut models = Vec::new();
    let mut scored = serde_json::Map::new();
    for m in methods {
        let (model, figures) = fit_method(m, &train, &held, false, &format!("seed {held_seed}"));
        scored.insert(m.name().to_string(), figures);
        models.push(model);
    }
    let mut provenance = json!({
        "fitted_by": "cargo run --release -p deixis-sim --example fit_confidence",
        "trials": "deixis_sim::experiment::judged_trials: Table 2, Table 3 and the gestures protocol, own T-pose calibration",
        "fit_seed": fit_seed,
        "fit_repeat": repeat,
        "held_out_seed": held_seed,
        "held_out_repeat": 1,
        "l2": L2,
        "iterations": ITERATIONS,
        "bins": BINS,
        "methods": scored,
    });
    if let (Some(p), Some(h)) = (&pixels, &pixels_held) {
        let (train, held) = (judged_dirs(p, &methods)?, judged_dirs(h, &methods)?);
        let mut scored = serde_json::Map::new();
        for m in methods {
            let (model, mut figures) = fit_method(m, &train, &held, true, h);
            // What the skeletons' model said of the same decisions.
            let skeletons = models.iter().find(|x| x.method == m.name() && !x.estimated);
            if let Some(sk) = skeletons {
                let pairs: Vec<(f64, bool)> = held
                    .iter()
                    .filter(|j| j.decision.method == m.name())
                    .map(|j| {
                        let c = sk.assess(&features(&j.decision), j.decision.window.is_some());
                        (c.of_decision(), j.right())
                    })
                    .collect();
                let e = ece(&reliability(&pairs, BINS)).unwrap_or(f64::NAN);
                println!("  the skeletons' model on the same held-out decisions: ECE {e:.4}");
                figures["ece_held_out_skeleton_model"] = json!(e);
            }
            scored.insert(m.name().to_string(), figures);
            models.push(model);
        }
        provenance["estimated"] = json!({
            "trials": "decisions made again from the logs of `deixis simulate --pixels --write` folders (BlazePose heavy and the refiner on rendered people)",
            "fit_folders": p,
            "held_out_folders": h,
            "methods": scored,
        });
    }
    let model = Model {
        features: FEATURE_NAMES.iter().map(|s| s.to_string()).collect(),
        provenance,
        methods: models,
    };
    let text = serde_json::to_string_pretty(&model).map_err(|e| e.to_string())?;
    // Beside the target, then renamed over it: never half-written; and
    // never over a FIFO, a device or a folder.
    deixis_sim::write_replacing(std::path::Path::new(out), &(text + "\n"))?;
    println!("wrote {out}");
    Ok(())
}
