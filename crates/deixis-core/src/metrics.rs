//! The paper's metrics ("Experiments and results"): per trial TP if the truth
//! is a window and the decision names it; FP if the decision is a window and
//! not the truth (also when the truth is none); FN if the truth is a window
//! and the decision none; TN if both are none. A metric whose denominator is
//! zero is not applicable (`None`), never 0 or NaN.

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
