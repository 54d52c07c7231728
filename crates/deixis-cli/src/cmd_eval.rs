//! `deixis eval`: the paper's metrics of decisions against ground truth.

use crate::io::read;
use crate::report::{fmt, metrics_json, pct, table};
use anyhow::{bail, Context, Result};
use deixis_core::log::{read_decisions, read_truth};
use deixis_core::metrics::{judge, Confusion};
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

/// Score decisions against ground truth with the paper's metrics.
#[derive(clap::Args)]
#[command(after_help = "Per trial: TP (right window), FP (a window, but not the pointed one),
FN (none, but a window was pointed at), TN (none, and none was pointed at).

Examples:
  deixis select --log run.jsonl > decisions.jsonl
  deixis eval --decisions decisions.jsonl --truth truth.jsonl
  deixis eval --decisions decisions.jsonl --truth truth.jsonl --by row --json")]
pub struct Args {
    /// Decisions, as `deixis select` prints them (JSON Lines).
    #[arg(long, value_name = "FILE")]
    decisions: PathBuf,
    /// Ground truth (JSON Lines: trial, window, row, experiment).
    #[arg(long, value_name = "FILE")]
    truth: PathBuf,
    /// Group the metrics by `row`, `experiment` or `arm` (besides the
    /// total). `arm` splits the trials whose pointing wrist the body hid in
    /// most frames (`"arm_hidden": true` in the truth, as `simulate
    /// --pixels` writes it) from the rest, "in sight".
    #[arg(long, value_name = "row|experiment|arm")]
    by: Option<String>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> Result<()> {
    if let Some(b) = &a.by {
        if !["row", "experiment", "arm"].contains(&b.as_str()) {
            bail!("--by must be `row`, `experiment` or `arm`, found `{b}`");
        }
    }
    let truth = read_truth(&read(&a.truth)?).with_context(|| format!("{}", a.truth.display()))?;
    let decisions = read_decisions(&read(&a.decisions)?).with_context(|| format!("{}", a.decisions.display()))?;
    let judged = judge(
        &truth,
        decisions.iter().map(|d| (d.trial.as_str(), d.window.as_deref())),
    )
    .with_context(|| format!("{} against {}", a.decisions.display(), a.truth.display()))?;
    let mut groups: BTreeMap<String, Confusion> = BTreeMap::new();
    let mut total = Confusion::default();
    for (t, &o) in truth.iter().zip(&judged.outcomes) {
        total.add(o);
        let key = match a.by.as_deref() {
            Some("row") => Some(t.row.map_or("(none)".to_string(), |r| format!("row {r}"))),
            Some("experiment") => Some(t.experiment.clone().unwrap_or_else(|| "(none)".into())),
            Some("arm") => Some(
                if t.arm_hidden == Some(true) {
                    "arm hidden"
                } else {
                    "arm in sight"
                }
                .into(),
            ),
            _ => None,
        };
        if let Some(k) = key {
            groups.entry(k).or_default().add(o);
        }
    }
    let extra = judged.extra;
    let calibration = calibration(&truth, &decisions);
    if a.json {
        let g: serde_json::Map<String, serde_json::Value> =
            groups.iter().map(|(k, c)| (k.clone(), metrics_json(c))).collect();
        crate::io::out(&format!(
            "{}\n",
            serde_json::json!({"all": metrics_json(&total), "groups": g, "calibration": calibration.as_ref().map(|c| c.json())})
        ))?;
    } else {
        let mut rows = vec![[
            "group",
            "trials",
            "TP",
            "TN",
            "FP",
            "FN",
            "accuracy",
            "precision",
            "recall",
            "F1",
            "MCC",
        ]
        .map(String::from)
        .to_vec()];
        let mut row = |name: &str, c: &Confusion| {
            rows.push(vec![
                name.to_string(),
                c.total().to_string(),
                pct(c.share(c.tp)),
                pct(c.share(c.tn)),
                pct(c.share(c.fp)),
                pct(c.share(c.fn_)),
                fmt(c.accuracy()),
                fmt(c.precision()),
                fmt(c.recall()),
                fmt(c.f1()),
                fmt(c.mcc()),
            ]);
        };
        for (k, c) in &groups {
            row(k, c);
        }
        row("all", &total);
        crate::io::out(&table(&rows))?;
        if let Some(c) = &calibration {
            crate::io::out(&c.text())?;
        }
        if extra > 0 {
            eprintln!("deixis: note: {extra} decided trials are not in the truth file and were not scored");
        }
    }
    Ok(())
}

/// How well the decisions' confidences matched their outcomes.
struct Calibration {
    trials: usize,
    ece: f64,
    curve: Vec<deixis_core::confidence::Bin>,
}

impl Calibration {
    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "trials": self.trials,
            "ece": self.ece,
            "bins": self.curve.iter().filter(|b| b.count > 0).collect::<Vec<_>>(),
        })
    }

    fn text(&self) -> String {
        let mut rows = vec![["confidence", "decisions", "mean confidence", "right"]
            .map(String::from)
            .to_vec()];
        for b in self.curve.iter().filter(|b| b.count > 0) {
            rows.push(vec![
                format!("{:.1}-{:.1}", b.lo, b.hi),
                b.count.to_string(),
                format!("{:.3}", b.confidence),
                format!("{:.3}", b.accuracy),
            ]);
        }
        format!(
            "\nconfidence of {} scored decisions: expected calibration error {:.4}\n{}",
            self.trials,
            self.ece,
            table(&rows)
        )
    }
}

/// The reliability curve of the scored decisions when every one of them
/// carries a `confidence` (`None` otherwise: older decision files).
fn calibration(truth: &[deixis_core::log::Truth], decisions: &[deixis_core::log::DecisionLine]) -> Option<Calibration> {
    let by: HashMap<&str, &deixis_core::log::DecisionLine> = decisions.iter().map(|d| (d.trial.as_str(), d)).collect();
    let mut pairs = Vec::with_capacity(truth.len());
    for t in truth {
        let d = by.get(t.trial.as_str())?;
        pairs.push((d.confidence?, d.window == t.window));
    }
    let curve = deixis_core::confidence::reliability(&pairs, deixis_core::confidence::BINS);
    Some(Calibration {
        trials: pairs.len(),
        ece: deixis_core::confidence::ece(&curve)?,
        curve,
    })
}
