//! Plain-text tables of the paper's metrics.

use deixis_core::metrics::Confusion;

/// A metric as text, "N/A" where undefined.
pub fn fmt(x: Option<f64>) -> String {
    match x {
        Some(v) => format!("{v:.3}"),
        None => "N/A".into(),
    }
}

/// A share as a percentage, "N/A" where undefined.
pub fn pct(x: Option<f64>) -> String {
    match x {
        Some(v) => format!("{:.1}%", 100.0 * v),
        None => "N/A".into(),
    }
}

/// The metrics of a confusion as JSON.
pub fn metrics_json(c: &Confusion) -> serde_json::Value {
    serde_json::json!({
        "trials": c.total(),
        "tp": c.tp, "tn": c.tn, "fp": c.fp, "fn": c.fn_,
        "tp_share": c.share(c.tp), "tn_share": c.share(c.tn), "fp_share": c.share(c.fp), "fn_share": c.share(c.fn_),
        "accuracy": c.accuracy(), "precision": c.precision(), "recall": c.recall(), "f1": c.f1(), "mcc": c.mcc(),
    })
}

/// Left-aligned columns separated by two spaces.
pub fn table(rows: &[Vec<String>]) -> String {
    let n = rows.iter().map(Vec::len).max().unwrap_or(0);
    let mut w = vec![0usize; n];
    for r in rows {
        for (i, c) in r.iter().enumerate() {
            w[i] = w[i].max(c.chars().count());
        }
    }
    let mut s = String::new();
    for r in rows {
        let line: Vec<String> = r
            .iter()
            .enumerate()
            .map(|(i, c)| format!("{c:<width$}", width = w[i]))
            .collect();
        s.push_str(line.join("  ").trim_end());
        s.push('\n');
    }
    s
}
