//! Runs the selectors on a simulated run and scores them by the columns of
//! the paper's tables, beside the paper's own figures.

use crate::protocol::SimRun;
use deixis_core::calibration::Calibration;
use deixis_core::engine::{Engine, SelectOptions};
use deixis_core::log::{Decision, Truth};
use deixis_core::metrics::{judge, Confusion, Judgement, ScoreError};
use deixis_core::select::Method;
use std::collections::HashMap;

/// Decisions of one method on every log of a run, in log order.
pub fn decide(run: &SimRun, opts: SelectOptions) -> Vec<Decision> {
    let mut out = Vec::new();
    for (_, log) in &run.logs {
        let cal = log
            .header
            .calibration
            .clone()
            .unwrap_or_else(|| Calibration::general(&log.header.camera, None));
        Engine::new(opts).run(&log.header, &cal, &log.frames, |_| {}, |d| out.push(d));
    }
    out
}

/// Counts the outcomes of the trials `keep` accepts, scored as `deixis eval`
/// scores them ([`deixis_core::metrics::judge`]): a truth trial without a
/// decision, or decided twice, is an error.
pub fn score(truth: &[Truth], decisions: &[Decision], keep: impl Fn(&Truth) -> bool) -> Result<Confusion, ScoreError> {
    Ok(judge_decisions(truth, decisions)?.confusion(truth, keep))
}

/// Every truth trial's outcome under `decisions` ([`deixis_core::metrics::judge`]).
pub fn judge_decisions(truth: &[Truth], decisions: &[Decision]) -> Result<Judgement, ScoreError> {
    judge(truth, decisions.iter().map(|d| (d.trial.as_str(), d.window.as_deref())))
}

/// The paper's published figures for one column of its tables (None where
/// the paper gives none or "N/A").
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PaperFigures {
    /// MCC.
    pub mcc: Option<f64>,
    /// F1.
    pub f1: Option<f64>,
    /// Accuracy.
    pub accuracy: Option<f64>,
    /// Precision.
    pub precision: Option<f64>,
    /// Recall.
    pub recall: Option<f64>,
}

/// A column of a paper table: its label, which trials it pools, which of the
/// paper's methods it reports and the paper's figures.
#[derive(Debug, Clone)]
pub struct Column {
    /// Label as in the paper.
    pub label: String,
    /// The paper's method of this column.
    pub paper_method: Method,
    /// The paper's figures.
    pub paper: PaperFigures,
    /// Which trials: experiment labels (empty: any) and row (None: any).
    pub experiments: Vec<String>,
    /// Row filter.
    pub row: Option<i64>,
}

impl Column {
    /// Whether the column pools this trial.
    pub fn keeps(&self, t: &Truth) -> bool {
        (self.experiments.is_empty() || t.experiment.as_ref().is_some_and(|e| self.experiments.contains(e)))
            && self.row.is_none_or(|r| t.row == Some(r))
    }
}

fn pf(mcc: Option<f64>, f1: f64, acc: f64, prec: Option<f64>, rec: Option<f64>) -> PaperFigures {
    PaperFigures {
        mcc,
        f1: Some(f1),
        accuracy: Some(acc),
        precision: prec,
        recall: rec,
    }
}

/// Table 2 of the seed paper (Medeiros et al., Robomech J 8:14, 2021,
/// "Summary of experiments on simulation environment").
pub fn table2_columns() -> Vec<Column> {
    let e = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let exp123 = e(&["exp1", "exp2", "exp3"]);
    vec![
        Column {
            label: "Exp0 (2D)".into(),
            paper_method: Method::Paper2d,
            paper: pf(None, 0.344, 0.20, Some(0.20), Some(1.0)),
            experiments: e(&["exp0"]),
            row: None,
        },
        Column {
            label: "Exp1".into(),
            paper_method: Method::Paper3d,
            paper: pf(Some(0.639), 0.75, 0.83, Some(0.66), Some(0.85)),
            experiments: e(&["exp1"]),
            row: None,
        },
        Column {
            label: "Exp2".into(),
            paper_method: Method::Paper3d,
            paper: pf(Some(0.683), 0.75, 0.83, Some(1.0), Some(0.66)),
            experiments: e(&["exp2"]),
            row: None,
        },
        Column {
            label: "Exp3".into(),
            paper_method: Method::Paper3d,
            paper: pf(None, 0.933, 0.875, Some(1.0), Some(0.87)),
            experiments: e(&["exp3"]),
            row: None,
        },
        Column {
            label: "Row1 (3 m)".into(),
            paper_method: Method::Paper3d,
            paper: pf(Some(0.891), 0.952, 0.94, Some(1.0), Some(0.90)),
            experiments: exp123.clone(),
            row: Some(1),
        },
        Column {
            label: "Row2 (5 m)".into(),
            paper_method: Method::Paper3d,
            paper: pf(Some(0.631), 0.814, 0.81, Some(0.84), Some(0.78)),
            experiments: exp123.clone(),
            row: Some(2),
        },
        Column {
            label: "Row3 (7 m)".into(),
            paper_method: Method::Paper3d,
            paper: pf(Some(0.500), 0.740, 0.74, Some(0.83), Some(0.66)),
            experiments: exp123.clone(),
            row: Some(3),
        },
        Column {
            label: "Exp123".into(),
            paper_method: Method::Paper3d,
            paper: pf(Some(0.701), 0.857, 0.84, Some(0.91), Some(0.80)),
            experiments: exp123,
            row: None,
        },
    ]
}

/// Table 3 of the seed paper ("Summary of experiments on real-world
/// environment"; only MCC, F1 and accuracy are published).
pub fn table3_columns() -> Vec<Column> {
    let t3 = vec!["table3".to_string()];
    let mut cols = Vec::new();
    let d2 = [
        (0.39, 0.65, 0.49),
        (0.23, 0.48, 0.33),
        (0.09, 0.39, 0.25),
        (-0.26, 0.28, 0.16),
        (0.1, 0.45, 0.3),
    ];
    let d3 = [
        (0.53, 0.81, 0.73),
        (0.19, 0.78, 0.65),
        (0.1, 0.70, 0.55),
        (-0.003, 0.58, 0.41),
        (0.26, 0.73, 0.59),
    ];
    for (m, figs) in [(Method::Paper2d, d2), (Method::Paper3d, d3)] {
        let tag = if m == Method::Paper2d { "2D" } else { "3D" };
        for (i, &(mcc, f1, acc)) in figs.iter().enumerate() {
            let (label, row) = if i < 4 {
                (format!("{tag} R{} ({} m)", i + 1, 10 + 5 * i), Some(i as i64 + 1))
            } else {
                (format!("{tag} AllRows"), None)
            };
            cols.push(Column {
                label,
                paper_method: m,
                paper: pf(Some(mcc), f1, acc, None, None),
                experiments: t3.clone(),
                row,
            });
        }
    }
    cols
}

/// F1 of each method at each point of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// What varies, with its unit.
    pub x_label: String,
    /// The values it takes.
    pub xs: Vec<f64>,
    /// Per method: F1 at each x (None where undefined).
    pub f1: Vec<(Method, Vec<Option<f64>>)>,
    /// Trials behind each point.
    pub trials: Vec<usize>,
}

/// F1 against keypoint noise on Table 2's Exp1–3: the independent part takes
/// each σ, the correlated part keeps its default ratio to it (1.5 : 2).
pub fn sweep_noise(methods: &[Method], sigmas_px: &[f64], repeat: usize, seed: u64) -> Result<Sweep, ScoreError> {
    let mut f1: Vec<(Method, Vec<Option<f64>>)> = methods.iter().map(|m| (*m, Vec::new())).collect();
    let mut trials = Vec::new();
    for &s in sigmas_px {
        let mut p = crate::protocol::table2(repeat);
        p.noise.keypoint_sigma_px = s;
        p.noise.keypoint_corr_sigma_px = 0.75 * s;
        let run = crate::protocol::run(&p, seed, crate::protocol::CalibrationMode::True, |_, _| {});
        let keep = |t: &Truth| t.experiment.as_deref().is_some_and(|e| e != "exp0");
        for (m, v) in f1.iter_mut() {
            let d = decide(
                &run,
                SelectOptions {
                    method: *m,
                    ..SelectOptions::default()
                },
            );
            v.push(score(&run.truth, &d, keep)?.f1());
        }
        trials.push(run.truth.iter().filter(|t| keep(t)).count());
    }
    Ok(Sweep {
        x_label: "keypoint noise σ (px)".into(),
        xs: sigmas_px.to_vec(),
        f1,
        trials,
    })
}

/// F1 against the user's distance from the building: Table 3 by row.
pub fn sweep_distance(methods: &[Method], repeat: usize, seed: u64) -> Result<Sweep, ScoreError> {
    let p = crate::protocol::table3(repeat, seed);
    let run = crate::protocol::run(&p, seed, crate::protocol::CalibrationMode::True, |_, _| {});
    let decisions: Vec<(Method, Vec<Decision>)> = methods
        .iter()
        .map(|m| {
            (
                *m,
                decide(
                    &run,
                    SelectOptions {
                        method: *m,
                        ..SelectOptions::default()
                    },
                ),
            )
        })
        .collect();
    let rows = [1i64, 2, 3, 4];
    let mut f1 = Vec::with_capacity(decisions.len());
    for (m, d) in &decisions {
        let judged = judge_decisions(&run.truth, d)?;
        let by_row = rows
            .iter()
            .map(|&r| judged.confusion(&run.truth, |t| t.row == Some(r)).f1())
            .collect();
        f1.push((*m, by_row));
    }
    let trials = rows
        .iter()
        .map(|&r| run.truth.iter().filter(|t| t.row == Some(r)).count())
        .collect();
    Ok(Sweep {
        x_label: "user–building distance (m)".into(),
        xs: vec![10.0, 15.0, 20.0, 25.0],
        f1,
        trials,
    })
}

/// A decision beside the window truly pointed at (for fitting and checking
/// the decisions' confidence, [`deixis_core::confidence`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Judged {
    /// The decision, with its confidence.
    pub decision: Decision,
    /// The truth: the window meant, or none.
    pub truth: Option<String>,
}

impl Judged {
    /// Whether the decision is right.
    pub fn right(&self) -> bool {
        self.decision.window == self.truth
    }

    /// The decision's class for the confidence models: for a window
    /// decision 0 (that window), 1 (none meant), 2 (another window); for a
    /// none decision 0 (none meant), 1 (a window).
    pub fn class(&self) -> usize {
        match (&self.decision.window, &self.truth) {
            (Some(_), _) if self.right() => 0,
            (Some(_), None) => 1,
            (Some(_), Some(_)) => 2,
            (None, None) => 0,
            (None, Some(_)) => 1,
        }
    }
}

/// The trials the confidence is fitted and checked on, for one seed: the
/// paper's Table 2 and Table 3 protocols and the non-pointing gestures,
/// `repeat` times each, every method of `methods`, each user's own T-pose
/// calibration. In protocol, then method, then trial order.
pub fn judged_trials(methods: &[Method], repeat: usize, seed: u64) -> Vec<Judged> {
    use crate::protocol::{gestures, run, table2, table3, CalibrationMode};
    let mut out = Vec::new();
    for p in [table2(repeat), table3(repeat, seed), gestures(repeat, seed)] {
        out.extend(judged_of(&run(&p, seed, CalibrationMode::True, |_, _| {}), methods));
    }
    out
}

/// Every method of `methods` decided on every log of `sim` (default
/// options) and paired with its trial's truth, in method, then log order;
/// a decision of no trial of the truth is not judged. A pixel-level run's
/// logs, written by `simulate --pixels --write` and read back, give the
/// decisions `deixis select` gives.
pub fn judged_of(sim: &SimRun, methods: &[Method]) -> Vec<Judged> {
    let truth: HashMap<&str, Option<&str>> = sim
        .truth
        .iter()
        .map(|t| (t.trial.as_str(), t.window.as_deref()))
        .collect();
    let mut out = Vec::new();
    for &m in methods {
        let opts = SelectOptions {
            method: m,
            ..SelectOptions::default()
        };
        for d in decide(sim, opts) {
            if let Some(t) = truth.get(d.trial.as_str()) {
                let truth = t.map(str::to_string);
                out.push(Judged { decision: d, truth });
            }
        }
    }
    out
}

/// The reliability curve of the judged decisions' confidences (those
/// without one are left out).
pub fn reliability_of(judged: &[Judged]) -> Vec<deixis_core::confidence::Bin> {
    let pairs: Vec<(f64, bool)> = judged
        .iter()
        .filter_map(|j| Some((j.decision.confidence?.of_decision(), j.right())))
        .collect();
    deixis_core::confidence::reliability(&pairs, deixis_core::confidence::BINS)
}

/// An untrimmed stream's decisions scored as events.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EventScore {
    /// Pointing gestures at a window decided once, for that window.
    pub tp: usize,
    /// Windows decided elsewhere: a second time for one gesture, the wrong
    /// window, outside every pointing gesture at a window.
    pub fp: usize,
    /// Pointing gestures at a window not decided for it.
    pub fn_: usize,
    /// 4-s stretches without a pointing gesture.
    pub stretches: usize,
    /// Of them, those in which no window was decided.
    pub quiet: usize,
}

impl EventScore {
    /// Adds another stream's score.
    pub fn add(&mut self, o: &EventScore) {
        self.tp += o.tp;
        self.fp += o.fp;
        self.fn_ += o.fn_;
        self.stretches += o.stretches;
        self.quiet += o.quiet;
    }

    /// Event F1 (`None` with no event and no decision).
    pub fn f1(&self) -> Option<f64> {
        let d = 2 * self.tp + self.fp + self.fn_;
        (d > 0).then(|| 2.0 * self.tp as f64 / d as f64)
    }

    /// Share of the stretches without a pointing gesture that decided
    /// nothing.
    pub fn quiet_share(&self) -> Option<f64> {
        (self.stretches > 0).then(|| self.quiet as f64 / self.stretches as f64)
    }
}

/// Length of the stretches without pointing that must decide nothing, s.
pub const QUIET_STRETCH_S: f64 = 4.0;

/// Scores a stream's decisions as events. A decision naming a window
/// belongs to the segment its hold overlaps most (by `t_start`/`t_end`; a
/// decision without them is placed nowhere and counts as a false positive).
/// The time without pointing is cut into whole [`QUIET_STRETCH_S`]
/// stretches from the start of each run of non-pointing segments; a stretch
/// is quiet when no window decision's hold has its middle in it.
pub fn score_stream(stream: &crate::protocol::Stream, decisions: &[Decision]) -> EventScore {
    let segs = &stream.segments;
    let mut s = EventScore::default();
    let mut decided = vec![0usize; segs.len()];
    let mut right = vec![false; segs.len()];
    for d in decisions {
        let Some(w) = &d.window else { continue };
        let Some([a, b]) = d.span_s else {
            s.fp += 1;
            continue;
        };
        let overlap = |g: &crate::protocol::Segment| (b.min(g.t1) - a.max(g.t0)).max(0.0);
        let best = (0..segs.len())
            .filter(|&i| overlap(&segs[i]) > 0.0 || (a == b && a >= segs[i].t0 && a < segs[i].t1))
            .max_by(|&i, &j| overlap(&segs[i]).total_cmp(&overlap(&segs[j])));
        match best {
            Some(i) if segs[i].pointing() && segs[i].window.as_ref() == Some(w) && decided[i] == 0 => {
                decided[i] += 1;
                right[i] = true;
            }
            Some(i) => {
                decided[i] += 1;
                s.fp += 1;
            }
            None => s.fp += 1,
        }
    }
    for (i, g) in segs.iter().enumerate() {
        if g.pointing() && g.window.is_some() {
            if right[i] {
                s.tp += 1;
            } else {
                s.fn_ += 1;
            }
        }
    }
    // The quiet stretches.
    let mids: Vec<f64> = decisions
        .iter()
        .filter(|d| d.window.is_some())
        .filter_map(|d| d.span_s.map(|[a, b]| 0.5 * (a + b)))
        .collect();
    let mut i = 0;
    while i < segs.len() {
        if segs[i].pointing() {
            i += 1;
            continue;
        }
        let a = segs[i].t0;
        while i < segs.len() && !segs[i].pointing() {
            i += 1;
        }
        let b = segs[i - 1].t1;
        let mut t = a;
        while t + QUIET_STRETCH_S <= b + 1e-9 {
            s.stretches += 1;
            if !mids.iter().any(|m| *m >= t && *m < t + QUIET_STRETCH_S) {
                s.quiet += 1;
            }
            t += QUIET_STRETCH_S;
        }
    }
    s
}

/// Every untrimmed stream of [`crate::protocol::untrimmed`] decided per
/// hold by `opts`, and the events' score over them; the decisions too.
pub fn untrimmed_score(
    streams: &[crate::protocol::Stream],
    opts: SelectOptions,
    params: deixis_core::hold::HoldParams,
) -> (EventScore, Vec<Vec<Decision>>) {
    let mut total = EventScore::default();
    let mut all = Vec::with_capacity(streams.len());
    for st in streams {
        let log = &st.log;
        let cal = log
            .header
            .calibration
            .clone()
            .unwrap_or_else(|| Calibration::general(&log.header.camera, None));
        let mut ds = Vec::new();
        deixis_core::hold::HoldEngine::new(opts, params).run(&log.header, &cal, &log.frames, |d| ds.push(d));
        total.add(&score_stream(st, &ds));
        all.push(ds);
    }
    (total, all)
}
