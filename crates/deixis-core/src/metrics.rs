//! The paper's metrics ("Experiments and results"): per trial TP if the truth
//! is a window and the decision names it; FP if the decision is a window and
//! not the truth (also when the truth is none); FN if the truth is a window
//! and the decision none; TN if both are none. A metric whose denominator is
//! zero is not applicable (`None`), never 0 or NaN.
//!
//! [`judge`] pairs truth with decisions for every scorer (`deixis eval`, the
//! simulator's tables): each truth trial needs exactly one decision; a missing
//! one is an error, never a silent none.

use crate::log::Truth;
use std::collections::HashMap;

/// Counts of one group of trials.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Confusion {
    /// True positives.
    pub tp: usize,
    /// False positives.
    pub fp: usize,
    /// False negatives.
    pub fn_: usize,
    /// True negatives.
    pub tn: usize,
}

/// The outcome of one trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Right window.
    Tp,
    /// A window, but not the pointed one (or none was pointed at).
    Fp,
    /// None, but a window was pointed at.
    Fn,
    /// None, and none was pointed at.
    Tn,
}

/// Classifies one trial.
pub fn outcome(truth: Option<&str>, decision: Option<&str>) -> Outcome {
    match (truth, decision) {
        (Some(g), Some(p)) if g == p => Outcome::Tp,
        (_, Some(_)) => Outcome::Fp,
        (Some(_), None) => Outcome::Fn,
        (None, None) => Outcome::Tn,
    }
}

fn ratio(n: f64, d: f64) -> Option<f64> {
    (d > 0.0).then(|| n / d)
}

impl Confusion {
    /// Adds one trial.
    pub fn add(&mut self, o: Outcome) {
        match o {
            Outcome::Tp => self.tp += 1,
            Outcome::Fp => self.fp += 1,
            Outcome::Fn => self.fn_ += 1,
            Outcome::Tn => self.tn += 1,
        }
    }
    /// Adds another group's counts.
    pub fn merge(&mut self, o: &Confusion) {
        self.tp += o.tp;
        self.fp += o.fp;
        self.fn_ += o.fn_;
        self.tn += o.tn;
    }
    /// Trials counted.
    pub fn total(&self) -> usize {
        self.tp + self.fp + self.fn_ + self.tn
    }
    /// A count as a share of the trials.
    pub fn share(&self, n: usize) -> Option<f64> {
        ratio(n as f64, self.total() as f64)
    }
    /// (TP + TN) / all.
    pub fn accuracy(&self) -> Option<f64> {
        ratio((self.tp + self.tn) as f64, self.total() as f64)
    }
    /// TP / (TP + FP).
    pub fn precision(&self) -> Option<f64> {
        ratio(self.tp as f64, (self.tp + self.fp) as f64)
    }
    /// TP / (TP + FN).
    pub fn recall(&self) -> Option<f64> {
        ratio(self.tp as f64, (self.tp + self.fn_) as f64)
    }
    /// 2·TP / (2·TP + FP + FN), the harmonic mean of precision and recall.
    pub fn f1(&self) -> Option<f64> {
        ratio(2.0 * self.tp as f64, (2 * self.tp + self.fp + self.fn_) as f64)
    }
    /// Matthews correlation coefficient; not applicable when any marginal is 0.
    pub fn mcc(&self) -> Option<f64> {
        let (tp, fp, fn_, tn) = (self.tp as f64, self.fp as f64, self.fn_ as f64, self.tn as f64);
        let d = (tp + fp) * (tp + fn_) * (tn + fp) * (tn + fn_);
        ratio(tp * tn - fp * fn_, d.sqrt())
    }
}

/// Why a set of decisions cannot be scored against its truth.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ScoreError {
    /// Two decisions name the same trial.
    DecidedTwice(String),
    /// The truth lists a trial twice (1-based entries).
    TruthTwice {
        /// The trial.
        trial: String,
        /// Its first entry.
        first: usize,
        /// Its second entry.
        second: usize,
    },
    /// Truth trials without a decision.
    Undecided {
        /// How many.
        count: usize,
        /// Of how many truth trials.
        of: usize,
        /// The first of them.
        first: String,
    },
}

impl std::fmt::Display for ScoreError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ScoreError::DecidedTwice(t) => write!(f, "trial `{t}` is decided twice"),
            ScoreError::TruthTwice { trial, first, second } => write!(
                f,
                "trial `{trial}` is in the truth twice (entries {first} and {second}); it would be scored twice"
            ),
            ScoreError::Undecided { count, of, first } => write!(
                f,
                "{count} of {of} truth trials have no decision (first: `{first}`); were the decisions made on the same logs?"
            ),
        }
    }
}

impl std::error::Error for ScoreError {}

/// Truth and decisions paired: each truth trial's outcome, in the truth's
/// order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Judgement {
    /// The outcome of `truth[i]`.
    pub outcomes: Vec<Outcome>,
    /// Decisions of trials the truth does not list (not scored).
    pub extra: usize,
}

impl Judgement {
    /// The counts over the truth trials `keep` accepts (`truth` as judged).
    pub fn confusion(&self, truth: &[Truth], keep: impl Fn(&Truth) -> bool) -> Confusion {
        let mut c = Confusion::default();
        for (t, o) in truth.iter().zip(&self.outcomes) {
            if keep(t) {
                c.add(*o);
            }
        }
        c
    }
}

/// Scores `decisions` ((trial, window or none) pairs) against `truth`. Errors
/// when a trial is decided twice, listed twice in the truth, or not decided.
pub fn judge<'d>(
    truth: &[Truth],
    decisions: impl IntoIterator<Item = (&'d str, Option<&'d str>)>,
) -> Result<Judgement, ScoreError> {
    let mut by_trial: HashMap<&str, Option<&str>> = HashMap::new();
    for (trial, window) in decisions {
        if by_trial.insert(trial, window).is_some() {
            return Err(ScoreError::DecidedTwice(trial.to_string()));
        }
    }
    let mut seen: HashMap<&str, usize> = HashMap::new();
    for (i, t) in truth.iter().enumerate() {
        if let Some(first) = seen.insert(t.trial.as_str(), i + 1) {
            return Err(ScoreError::TruthTwice {
                trial: t.trial.clone(),
                first,
                second: i + 1,
            });
        }
    }
    let mut undecided = truth.iter().filter(|t| !by_trial.contains_key(t.trial.as_str()));
    if let Some(first) = undecided.next() {
        return Err(ScoreError::Undecided {
            count: 1 + undecided.count(),
            of: truth.len(),
            first: first.trial.clone(),
        });
    }
    let outcomes = truth
        .iter()
        .map(|t| outcome(t.window.as_deref(), by_trial.get(t.trial.as_str()).copied().flatten()))
        .collect();
    Ok(Judgement {
        outcomes,
        extra: by_trial.len().saturating_sub(truth.len()),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn truth(trial: &str, window: Option<&str>, row: i64) -> Truth {
        Truth {
            trial: trial.into(),
            window: window.map(String::from),
            row: Some(row),
            experiment: None,
            arm_hidden: None,
        }
    }

    #[test]
    fn judge_pairs_every_truth_trial_with_its_decision() {
        let t = [
            truth("a", Some("w1"), 1),
            truth("b", Some("w2"), 1),
            truth("c", None, 2),
            truth("d", None, 2),
        ];
        let d = [
            ("d", Some("w1")),
            ("c", None),
            ("b", None),
            ("a", Some("w1")),
            ("x", None),
        ];
        let j = judge(&t, d).unwrap();
        assert_eq!(j.outcomes, vec![Outcome::Tp, Outcome::Fn, Outcome::Tn, Outcome::Fp]);
        assert_eq!(j.extra, 1);
        let row2 = j.confusion(&t, |t| t.row == Some(2));
        assert_eq!((row2.tp, row2.fp, row2.fn_, row2.tn), (0, 1, 0, 1));
    }

    #[test]
    fn a_missing_or_repeated_decision_is_an_error_not_a_none() {
        let t = [truth("a", Some("w1"), 1), truth("b", None, 1), truth("c", None, 1)];
        let e = judge(&t, [("a", Some("w1"))]).unwrap_err();
        assert_eq!(
            e,
            ScoreError::Undecided {
                count: 2,
                of: 3,
                first: "b".into()
            }
        );
        assert!(e
            .to_string()
            .contains("2 of 3 truth trials have no decision (first: `b`)"));
        let e = judge(&t, [("a", None), ("b", None), ("a", None)]).unwrap_err();
        assert_eq!(e, ScoreError::DecidedTwice("a".into()));
        let twice = [truth("a", None, 1), truth("a", None, 1)];
        let e = judge(&twice, [("a", None)]).unwrap_err();
        assert!(e
            .to_string()
            .contains("trial `a` is in the truth twice (entries 1 and 2)"));
    }
}
