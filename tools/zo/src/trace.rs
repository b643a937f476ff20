//! Measured lateness records, read into the traces the measured-jitter threat draws from
//! (`--attack measured-jitter:FILE`, `zo study jitter --measured FILE…`). Four kinds of
//! file, told apart by their content:
//!
//! - a `zo timing --hdr-log` interval log (`.hlog`; lateness in ns): its intervals in
//!   order, one trace per tag (wait strategy), each value at its HdrHistogram bucket's
//!   median (the log keeps 3 significant digits);
//! - cyclictest's `-h` histogram (µs; summed over its threads): one histogram, no order;
//! - a recording (`.mcap`): each step's measured actuation error, in step order;
//! - a plain trace: a first line `lateness_ns`, `lateness_us` or `lateness_ms` (or
//!   `offset_…` for signed values: early actuations), then one number per line.

use std::path::Path;

use adversary::measured::{Block, LatencyTrace};
use hdrhistogram::Histogram;

/// Every trace `path` holds: one per tag of an interval log, else one.
pub fn read_traces(path: &Path) -> Result<Vec<LatencyTrace>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
    let name = path.display().to_string();
    parse(&bytes, &name)
}

/// The one trace `path` holds, or its tag `tag` (required where an interval log holds
/// several).
pub fn read_trace(path: &Path, tag: Option<&str>) -> Result<LatencyTrace, String> {
    let traces = read_traces(path)?;
    let tags = || traces.iter().map(|t| format!("'{}'", tag_of(t))).collect::<Vec<_>>().join(", ");
    match tag {
        Some(tag) => {
            let all = tags();
            traces.into_iter().find(|t| tag_of(t) == tag).ok_or_else(|| format!("no tag '{tag}' (the log holds {all})"))
        }
        None if traces.len() == 1 => Ok(traces.into_iter().next().expect("one trace")),
        None => Err(format!("the log holds {} strategies ({}): pick one with --measured-tag", traces.len(), tags())),
    }
}

/// The tag a trace was read from (its source after `#`), empty for untagged files.
pub fn tag_of(trace: &LatencyTrace) -> &str {
    trace.source.rsplit_once('#').map_or("", |(_, t)| t)
}

/// [`read_traces`] on bytes already read; `name` labels the traces.
pub fn parse(bytes: &[u8], name: &str) -> Result<Vec<LatencyTrace>, String> {
    if bytes.starts_with(mcap_magic()) {
        let errors = zo_recording::trace::actuation_errors_in(bytes).map_err(|e| e.to_string())?;
        let blocks = errors
            .iter()
            .map(|us| {
                let ns = us * 1e3;
                if !ns.is_finite() {
                    return Err(format!("a non-finite actuation error ({us} µs)"));
                }
                Ok(Block { values: vec![(ns.round() as i64, 1)] })
            })
            .collect::<Result<Vec<_>, _>>()?;
        return nonempty(LatencyTrace { source: name.into(), blocks, ordered: true });
    }
    let text = std::str::from_utf8(bytes).map_err(|_| {
        "not a lateness record: expected a zo timing interval log, a cyclictest histogram, \
         a recording (.mcap) or a plain trace"
            .to_string()
    })?;
    let first = text.lines().map(str::trim).find(|l| !l.is_empty()).unwrap_or("");
    if text.lines().any(|l| l.starts_with("#[StartTime") || l.starts_with("#[BaseTime") || l.starts_with("Tag=")) {
        return interval_log_traces(bytes, text, name);
    }
    if text.lines().any(|l| l.starts_with("# Histogram") || l.starts_with("# Max Latencies")) {
        let rows = cyclictest_rows(text)?;
        let values: Vec<(i64, u64)> = rows.into_iter().map(|(us, n)| (us as i64 * 1000, n)).collect();
        return nonempty(LatencyTrace { source: name.into(), blocks: vec![Block { values }], ordered: false });
    }
    if let Some(unit) = plain_unit(first) {
        return plain_trace(text, unit, name);
    }
    if first.is_empty() {
        return Err("the file is empty".into());
    }
    Err(format!(
        "not a lateness record (it starts '{}'): expected a zo timing interval log, a cyclictest \
         -h histogram, a recording (.mcap) or a plain trace whose first line is lateness_us \
         (or lateness_ns, lateness_ms, offset_…)",
        first.chars().take(40).collect::<String>()
    ))
}

fn mcap_magic() -> &'static [u8] {
    b"\x89MCAP0\r\n"
}

fn nonempty(trace: LatencyTrace) -> Result<Vec<LatencyTrace>, String> {
    if trace.blocks.iter().all(Block::is_empty) {
        return Err("the record holds no samples".into());
    }
    Ok(vec![trace])
}

/// The plain trace's header: (ns per unit, signed).
fn plain_unit(header: &str) -> Option<(f64, bool)> {
    let (kind, unit) = header.split_once('_')?;
    let signed = match kind {
        "lateness" => false,
        "offset" => true,
        _ => return None,
    };
    let scale = match unit {
        "ns" => 1.0,
        "us" => 1e3,
        "ms" => 1e6,
        _ => return None,
    };
    Some((scale, signed))
}

fn plain_trace(text: &str, (scale, signed): (f64, bool), name: &str) -> Result<Vec<LatencyTrace>, String> {
    let mut blocks = vec![];
    for (k, line) in text.lines().enumerate().skip_while(|(_, l)| l.trim().is_empty()).skip(1) {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v: f64 = line.parse().map_err(|_| format!("line {}: '{line}' is not a number", k + 1))?;
        if !v.is_finite() {
            return Err(format!("line {}: {line} is not finite", k + 1));
        }
        if v < 0.0 && !signed {
            return Err(format!(
                "line {}: a negative lateness ({line}): a wake-up is never early; name the column offset_… for signed offsets",
                k + 1
            ));
        }
        blocks.push(Block { values: vec![((v * scale).round() as i64, 1)] });
    }
    nonempty(LatencyTrace { source: name.into(), blocks, ordered: true })
}

/// cyclictest's `-h` rows summed over its threads as (µs, count), the overflows counted at
/// its reported maximum (an upper bound of where they were).
pub fn cyclictest_rows(text: &str) -> Result<Vec<(u64, u64)>, String> {
    let (mut rows, mut max_us, mut overflows) = (vec![], None, 0u64);
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if let Some(rest) = line.strip_prefix("# Max Latencies:") {
            max_us = rest.split_whitespace().filter_map(|t| t.parse::<u64>().ok()).max();
        } else if let Some(rest) = line.strip_prefix("# Histogram Overflows:") {
            overflows = rest.split_whitespace().filter_map(|t| t.parse::<u64>().ok()).sum();
        } else if !line.is_empty() && !line.starts_with('#') {
            let mut cols = line.split_whitespace();
            let Some(us) = cols.next() else { continue };
            if us.starts_with('-') {
                return Err(format!("line {}: a negative latency ({us} µs)", k + 1));
            }
            let us: u64 = us.parse().map_err(|_| format!("line {}: '{line}' is not a histogram row", k + 1))?;
            let mut count = 0u64;
            for c in cols {
                count = count
                    .saturating_add(c.parse::<u64>().map_err(|_| format!("line {}: '{c}' is not a count", k + 1))?);
            }
            if count > 0 {
                rows.push((us, count));
            }
        }
    }
    if overflows > 0 {
        let max = max_us.ok_or("overflows reported without a max latency")?;
        rows.push((max, overflows));
    }
    if rows.is_empty() {
        return Err("the histogram holds no samples".into());
    }
    Ok(rows)
}

/// An interval log's histograms in order, by tag (tags in the order they first appear).
pub fn interval_log(bytes: &[u8]) -> Result<Vec<(String, Vec<Histogram<u64>>)>, String> {
    use base64::Engine;
    use hdrhistogram::serialization::Deserializer;
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
    let mut tags: Vec<(String, Vec<Histogram<u64>>)> = vec![];
    let mut deserializer = Deserializer::new();
    for (k, entry) in IntervalLogIterator::new(bytes).enumerate() {
        let entry = entry.map_err(|e| format!("entry {}: {e:?} (a truncated or damaged log?)", k + 1))?;
        let LogEntry::Interval(interval) = entry else { continue };
        let tag = interval.tag().map_or("untagged".to_string(), |t| t.as_str().to_string());
        let raw = base64::engine::general_purpose::STANDARD
            .decode(interval.encoded_histogram())
            .map_err(|_| format!("interval {}: not base64 (a truncated log?)", k + 1))?;
        let h: Histogram<u64> = deserializer
            .deserialize(&mut std::io::Cursor::new(raw))
            .map_err(|e| format!("interval {}: does not decode ({e:?}; a truncated log?)", k + 1))?;
        match tags.iter_mut().find(|(t, _)| *t == tag) {
            Some((_, list)) => list.push(h),
            None => tags.push((tag, vec![h])),
        }
    }
    if tags.is_empty() {
        return Err("no intervals in the log".into());
    }
    Ok(tags)
}

fn interval_log_traces(bytes: &[u8], text: &str, name: &str) -> Result<Vec<LatencyTrace>, String> {
    // zo timing says its unit in its first comment; a log from another tool may hold
    // another unit, and a wrong guess would scale every offset by 1000.
    let unit = text.lines().filter(|l| l.starts_with('#')).find_map(|l| l.split("lateness in ").nth(1));
    match unit.and_then(|u| u.split([',', ' ']).next()) {
        Some("ns") => {}
        Some(other) => return Err(format!("the log's lateness is in {other}, not ns")),
        None => {
            return Err("the interval log does not say its unit (zo timing writes '# … lateness in ns …' first): \
                 convert it to a plain trace (lateness_ns)"
                .into());
        }
    }
    let tags = interval_log(bytes)?;
    let mut traces = vec![];
    for (tag, histograms) in tags {
        let blocks = histograms
            .iter()
            .map(|h| Block {
                values: h
                    .iter_recorded()
                    .map(|v| (h.median_equivalent(v.value_iterated_to()) as i64, v.count_at_value()))
                    .collect(),
            })
            .collect();
        let trace = LatencyTrace { source: format!("{name}#{tag}"), blocks, ordered: true };
        traces.extend(nonempty(trace).map_err(|e| format!("tag '{tag}': {e}"))?);
    }
    Ok(traces)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plain_trace_reads_in_order_with_its_unit() {
        let t = parse(b"lateness_us\n10\n20.5\n\n0\n", "t").unwrap();
        assert_eq!(t[0].blocks.iter().map(|b| b.values[0].0).collect::<Vec<_>>(), vec![10_000, 20_500, 0]);
        assert!(t[0].ordered);
        assert!(parse(b"lateness_us\n-1\n", "t").unwrap_err().contains("negative"));
        assert_eq!(parse(b"offset_ms\n-1\n", "t").unwrap()[0].blocks[0].values[0].0, -1_000_000);
        assert!(parse(b"lateness_us\n", "t").unwrap_err().contains("no samples"));
        assert!(parse(b"lateness_us\nx\n", "t").unwrap_err().contains("line 2"));
        assert!(parse(b"lateness_us\nnan\n", "t").is_err());
        assert!(parse(b"", "t").unwrap_err().contains("empty"));
        assert!(parse(b"hello\n1\n", "t").unwrap_err().contains("not a lateness record"));
        assert!(parse(b"lateness_s\n1\n", "t").is_err());
    }

    /// A zo-timing-like interval log of two tags, written by HdrHistogram's own writer.
    fn interval_log_bytes() -> Vec<u8> {
        use hdrhistogram::serialization::V2DeflateSerializer;
        use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
        let mut out = vec![];
        let mut serializer = V2DeflateSerializer::new();
        let mut builder = IntervalLogWriterBuilder::new();
        builder.add_comment("zo timing test: lateness in ns, period 1000 us, blocks of 3 periods, interleaved");
        let mut log = builder.begin_log_with(&mut out, &mut serializer).unwrap();
        for (k, tag) in ["sleep", "busy", "sleep"].into_iter().enumerate() {
            let mut h = adversary::pacing::latency_histogram();
            for v in [1_000u64, 2_000, 1_500 + k as u64] {
                h.record(v).unwrap();
            }
            let at = std::time::Duration::from_millis(3 * k as u64);
            log.write_histogram(&h, at, std::time::Duration::from_millis(3), Tag::new(tag)).unwrap();
        }
        drop(log);
        out
    }

    #[test]
    fn an_interval_log_reads_per_tag_in_order() {
        let t = parse(&interval_log_bytes(), "log").unwrap();
        assert_eq!(t.iter().map(tag_of).collect::<Vec<_>>(), ["sleep", "busy"]);
        assert_eq!(t[0].blocks.len(), 2);
        assert_eq!(t[0].blocks[0].values, vec![(1_000, 1), (1_500, 1), (2_000, 1)]);
        assert_eq!(t[0].blocks[1].values, vec![(1_000, 1), (1_502, 1), (2_000, 1)]);
        assert!(t[0].ordered);
    }

    /// The reader's fuzz target: mutated logs, histograms and traces (bytes flipped, cut,
    /// repeated, digits and signs inserted) are read or refused, never a panic.
    #[test]
    fn mutated_records_are_read_or_refused_never_a_panic() {
        let seeds: Vec<Vec<u8>> = vec![
            interval_log_bytes(),
            b"# Histogram\n000000 000001\n000012 000007 000003\n# Max Latencies: 00012\n# Histogram Overflows: 00002\n"
                .to_vec(),
            b"lateness_us\n12\n0.5\n4000\n".to_vec(),
            b"offset_ns\n-5\n7\n".to_vec(),
        ];
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let cases = std::env::var("ZO_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(4000);
        for case in 0..cases {
            let mut bytes = seeds[case % seeds.len()].clone();
            for _ in 0..1 + next() % 4 {
                let at = (next() as usize) % bytes.len().max(1);
                match next() % 6 {
                    0 if !bytes.is_empty() => bytes[at] ^= 1 << (next() % 8),
                    1 => bytes.truncate(at),
                    2 => {
                        let tail = bytes[at..].to_vec();
                        bytes.extend_from_slice(&tail[..tail.len().min(64)]);
                    }
                    3 => bytes.insert(at.min(bytes.len()), b"-9\n0123456789,.e "[(next() % 17) as usize]),
                    4 if !bytes.is_empty() => bytes[at] = (next() % 256) as u8,
                    _ => bytes.insert(at.min(bytes.len()), b'\n'),
                }
            }
            let result = std::panic::catch_unwind(|| parse(&bytes, "fuzz"));
            assert!(result.is_ok(), "case {case}: the reader panicked on {:?}", String::from_utf8_lossy(&bytes));
        }
    }

    #[test]
    fn cyclictest_histograms_sum_their_threads_and_count_overflows() {
        let out = "# Histogram\n000000 000000 000000\n000003 000010 000002\n000007 000001 000000\n\
                   # Total: 000000011 000000002\n# Max Latencies: 00012 00003\n# Histogram Overflows: 00002 00000\n";
        let t = parse(out.as_bytes(), "c").unwrap();
        assert!(!t[0].ordered);
        assert_eq!(t[0].blocks[0].values, vec![(3000, 12), (7000, 1), (12000, 2)]);
        assert!(parse(b"# Histogram\n-00001 000003\n", "c").unwrap_err().contains("negative"));
        assert!(parse(b"# Histogram\n", "c").unwrap_err().contains("no samples"));
        assert!(parse(b"# Histogram Overflows: 00001\n", "c").is_err());
    }
}

/// The threat `measured-jitter:PATH` with `flags`' order, slow-down and tag; every error
/// names the flag or file it came from.
pub fn measured_jitter(
    path: &Path,
    flags: &crate::cli::MeasuredFlags,
) -> crate::failure::CmdResult<adversary::measured::MeasuredJitter> {
    let at = format!("measured-jitter:{}", path.display());
    let trace = read_trace(path, flags.measured_tag.as_deref())
        .map_err(|e| crate::failure::Failure::bad(format!("{at}: {e}")))?;
    let scale = flags.measured_scale.unwrap_or(1.0);
    if !(scale.is_finite() && scale >= 0.0) {
        return crate::failure::bad_input(format!("--measured-scale {scale}: a slow-down is a finite number ≥ 0"));
    }
    threat(trace, flags.measured_order, scale).map_err(|e| crate::failure::Failure::bad(format!("{at}: {e}")))
}

/// The threat from a trace: `order` as asked, else recorded where the trace keeps one.
pub fn threat(
    trace: LatencyTrace,
    order: Option<crate::cli::MeasuredOrder>,
    scale: f64,
) -> Result<adversary::measured::MeasuredJitter, String> {
    use adversary::measured::{MeasuredJitter, Order};
    let order = match order {
        Some(crate::cli::MeasuredOrder::Iid) => Order::Iid,
        Some(crate::cli::MeasuredOrder::Recorded) => Order::Recorded,
        None if trace.ordered => Order::Recorded,
        None => Order::Iid,
    };
    MeasuredJitter::new(trace, order, scale).map_err(|e| match e {
        adversary::measured::TraceError::Unordered => format!("{e} (--measured-order iid)"),
        e => e.to_string(),
    })
}

/// One line on a trace: its samples, quantiles and how it is drawn.
pub fn describe(m: &adversary::measured::MeasuredJitter) -> String {
    format!(
        "{}: {} samples, lateness p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs; {} order, slow-down ×{}",
        m.trace().source,
        m.samples(),
        m.quantile_s(0.5) * 1e6,
        m.quantile_s(0.99) * 1e6,
        m.max_abs_s() * 1e6,
        m.order().name(),
        m.scale()
    )
}
