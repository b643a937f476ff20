//! Measured actuation latency for robust search (`zo optimize --robust-latency`): the
//! `actuation_error_us` percentiles of a run summary, as a quantile function.

use adversary::robust::Latency;
use serde_json::Value;
use std::path::Path;

/// The latency distribution in the summary at `path`: the one `actuation_error_us` object
/// (p50, p99, p999, max, in µs) anywhere in it. Below the median a summary gives no shape,
/// so the lower half is the median.
pub fn from_summary(path: &Path) -> Result<Latency, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read: {e}"))?;
    let value: Value = serde_json::from_str(&text).map_err(|e| format!("not a JSON run summary: {e}"))?;
    let mut found = Vec::new();
    collect(&value, &mut found);
    let p = match found.as_slice() {
        [] => {
            return Err(
                "no actuation_error_us in it (give a `zo replay --json` or `zo live --json` summary of a faithful run)"
                    .into(),
            );
        }
        [one] => *one,
        many => return Err(format!("{} actuation_error_us records in it; give the summary of one run", many.len())),
    };
    let field = |key: &str| -> Result<f64, String> {
        p.get(key).and_then(Value::as_f64).ok_or_else(|| format!("actuation_error_us has no number {key}"))
    };
    let (p50, p99, p999, max) = (field("p50")?, field("p99")?, field("p999")?, field("max")?);
    let points = [(0.0, p50), (0.5, p50), (0.99, p99), (0.999, p999), (1.0, max)].map(|(q, us)| (q, us * 1e-6));
    Latency::from_quantiles(&points).map_err(|e| format!("actuation_error_us: {e}"))
}

fn collect<'v>(v: &'v Value, found: &mut Vec<&'v Value>) {
    match v {
        Value::Object(map) => {
            for (k, child) in map {
                if k == "actuation_error_us" && child.is_object() {
                    found.push(child);
                } else {
                    collect(child, found);
                }
            }
        }
        Value::Array(items) => items.iter().for_each(|c| collect(c, found)),
        _ => {}
    }
}
