//! Cells of the Markdown tables: the paper's numbers, which it does not always give.

/// `v` with two decimals and `unit`, or `—` where there is no number.
pub(super) fn opt(v: Option<f64>, unit: &str) -> String {
    v.map(|v| format!("{v:.2}{unit}"))
        .unwrap_or_else(|| "—".into())
}

/// A share (0..1) as a whole percentage, or `—` where there is none.
pub(super) fn share(v: Option<f64>) -> String {
    v.map(|v| format!("{:.0} %", 100.0 * v))
        .unwrap_or_else(|| "—".into())
}
