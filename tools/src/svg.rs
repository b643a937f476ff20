//! Small self-contained SVG charts (no plotting dependency): enough for histograms and
//! line plots that open in any browser.

use std::fmt::Write;

/// A bar chart of `(upper bound, count)` buckets with a log-scaled count axis, as latency
/// histograms need (the tail is what matters and is orders of magnitude rarer).
pub fn histogram(title: &str, x_label: &str, buckets: &[(f64, u64)], markers: &[(&str, f64)]) -> String {
    let (w, h, left, right, top, bottom) = (800.0, 420.0, 70.0, 20.0, 40.0, 50.0);
    let (pw, ph) = (w - left - right, h - top - bottom);
    let x_max = buckets.last().map_or(1.0, |b| b.0).max(1e-9);
    let c_max = buckets.iter().map(|b| b.1).max().unwrap_or(1).max(1) as f64;
    let decades = c_max.log10().ceil().max(1.0);
    let y = |c: f64| top + ph - if c <= 0.0 { 0.0 } else { (c.log10() + 1.0) / (decades + 1.0) * ph };
    let x = |v: f64| left + v / x_max * pw;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = write!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = write!(s, r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#, w / 2.0, escape(title));
    let mut lo = 0.0;
    for &(hi, count) in buckets {
        if count > 0 {
            let (x0, x1, y0) = (x(lo), x(hi), y(count as f64));
            let _ = write!(
                s,
                r##"<rect x="{x0:.2}" y="{y0:.2}" width="{:.2}" height="{:.2}" fill="#4878a8"/>"##,
                (x1 - x0).max(0.5),
                top + ph - y0
            );
        }
        lo = hi;
    }
    let _ = write!(s, r#"<line x1="{left}" y1="{}" x2="{}" y2="{}" stroke="black"/>"#, top + ph, left + pw, top + ph);
    let _ = write!(s, r#"<line x1="{left}" y1="{top}" x2="{left}" y2="{}" stroke="black"/>"#, top + ph);
    for d in 0..=(decades as i32) {
        let yy = y(10f64.powi(d));
        let _ = write!(s, r#"<text x="{}" y="{:.1}" text-anchor="end">1e{d}</text>"#, left - 6.0, yy + 4.0);
    }
    for i in 0..=5 {
        let v = x_max * i as f64 / 5.0;
        let _ = write!(s, r#"<text x="{:.1}" y="{}" text-anchor="middle">{v:.1}</text>"#, x(v), top + ph + 18.0);
    }
    let _ =
        write!(s, r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#, left + pw / 2.0, h - 10.0, escape(x_label));
    let _ = write!(
        s,
        r#"<text x="16" y="{}" text-anchor="middle" transform="rotate(-90 16 {})">periods (log scale)</text>"#,
        top + ph / 2.0,
        top + ph / 2.0
    );
    for (k, (name, v)) in markers.iter().enumerate() {
        let xx = x(v.min(x_max));
        let _ = write!(
            s,
            r##"<line x1="{xx:.1}" y1="{top}" x2="{xx:.1}" y2="{}" stroke="#c03030" stroke-dasharray="4 3"/>"##,
            top + ph
        );
        let _ = write!(
            s,
            r##"<text x="{:.1}" y="{}" fill="#c03030">{} {v:.1}</text>"##,
            xx + 3.0,
            top + 14.0 + 14.0 * k as f64,
            escape(name)
        );
    }
    s.push_str("</svg>\n");
    s
}

fn escape(t: &str) -> String {
    t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}
