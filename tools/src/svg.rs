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

const PALETTE: [&str; 6] = ["#4878a8", "#d07a2c", "#5a9a50", "#b04a5a", "#7a68a8", "#8a7a50"];

/// Round tick values covering `[lo, hi]`.
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(1e-9);
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

struct Frame {
    w: f64,
    h: f64,
    left: f64,
    top: f64,
    pw: f64,
    ph: f64,
    y_lo: f64,
    y_hi: f64,
}

impl Frame {
    fn y(&self, v: f64) -> f64 {
        self.top + self.ph - (v - self.y_lo) / (self.y_hi - self.y_lo) * self.ph
    }

    /// Canvas, title, y axis with grid lines and its label.
    fn open(&self, s: &mut String, title: &str, y_label: &str) {
        let (w, h) = (self.w, self.h);
        let _ = write!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
        );
        let _ = write!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
        let _ =
            write!(s, r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#, w / 2.0, escape(title));
        for t in ticks(self.y_lo, self.y_hi) {
            let yy = self.y(t);
            let stroke = if t == 0.0 { "#888" } else { "#e4e4e4" };
            let _ = write!(
                s,
                r#"<line x1="{}" y1="{yy:.1}" x2="{}" y2="{yy:.1}" stroke="{stroke}"/>"#,
                self.left,
                self.left + self.pw
            );
            let _ = write!(s, r#"<text x="{}" y="{:.1}" text-anchor="end">{t}</text>"#, self.left - 6.0, yy + 4.0);
        }
        let (cx, cy) = (16.0, self.top + self.ph / 2.0);
        let _ = write!(
            s,
            r#"<text x="{cx}" y="{cy}" text-anchor="middle" transform="rotate(-90 {cx} {cy})">{}</text>"#,
            escape(y_label)
        );
        let _ = write!(
            s,
            r#"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="black"/>"#,
            self.left, self.top, self.pw, self.ph
        );
    }

    fn legend(&self, s: &mut String, entries: &[(String, &str, bool)]) {
        for (k, (name, color, dashed)) in entries.iter().enumerate() {
            let (x, y) = (self.left + 10.0, self.top + 16.0 + 16.0 * k as f64);
            let dash = if *dashed { r#" stroke-dasharray="5 3""# } else { "" };
            let _ = write!(
                s,
                r#"<line x1="{x}" y1="{}" x2="{}" y2="{}" stroke="{color}" stroke-width="3"{dash}/>"#,
                y - 4.0,
                x + 22.0,
                y - 4.0
            );
            let _ = write!(s, r#"<text x="{}" y="{y}">{}</text>"#, x + 28.0, escape(name));
        }
    }
}

/// A y range holding every value (and zero), padded a little.
fn y_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    let pad = (hi - lo).max(1.0) * 0.06;
    (lo - pad, hi + pad)
}

/// One bar of a grouped bar chart: our value and, drawn as a black tick, a reference.
#[derive(Debug, Clone, Copy)]
pub struct Bar {
    pub value: Option<f64>,
    pub reference: Option<f64>,
}

/// Groups of bars (one colour per series) with reference ticks, e.g. our mean per attack
/// beside the paper's for each env and network.
pub fn grouped_bars(title: &str, y_label: &str, series: &[&str], groups: &[(String, Vec<Bar>)]) -> String {
    let per = series.len().max(1);
    let w = (120.0 + groups.len() as f64 * (per as f64 * 16.0 + 18.0)).max(640.0);
    let all = groups.iter().flat_map(|(_, b)| b.iter().flat_map(|b| [b.value, b.reference])).flatten();
    let (y_lo, y_hi) = y_range(all);
    let f = Frame { w, h: 460.0, left: 70.0, top: 40.0 + 16.0 * per as f64, pw: w - 90.0, ph: 280.0, y_lo, y_hi };
    let mut s = String::new();
    f.open(&mut s, title, y_label);
    let slot = f.pw / groups.len().max(1) as f64;
    let bar_w = (slot - 10.0) / per as f64;
    for (g, (label, bars)) in groups.iter().enumerate() {
        let x0 = f.left + g as f64 * slot + 5.0;
        for (k, bar) in bars.iter().enumerate() {
            let x = x0 + k as f64 * bar_w;
            if let Some(v) = bar.value {
                let (a, b) = (f.y(v.max(0.0)), f.y(v.min(0.0)));
                let _ = write!(
                    s,
                    r#"<rect x="{x:.1}" y="{a:.1}" width="{:.1}" height="{:.1}" fill="{}"/>"#,
                    (bar_w - 1.0).max(1.0),
                    (b - a).max(0.5),
                    PALETTE[k % PALETTE.len()]
                );
            }
            if let Some(r) = bar.reference {
                let yy = f.y(r);
                let _ = write!(
                    s,
                    r#"<line x1="{x:.1}" y1="{yy:.1}" x2="{:.1}" y2="{yy:.1}" stroke="black" stroke-width="2"/>"#,
                    x + bar_w - 1.0
                );
            }
        }
        let (cx, cy) = (x0 + slot / 2.0 - 5.0, f.top + f.ph + 10.0);
        let _ = write!(
            s,
            r#"<text x="{cx:.1}" y="{cy:.1}" text-anchor="end" transform="rotate(-45 {cx:.1} {cy:.1})">{}</text>"#,
            escape(label)
        );
    }
    let mut entries: Vec<(String, &str, bool)> =
        series.iter().enumerate().map(|(k, n)| (format!("{n} (ours)"), PALETTE[k % PALETTE.len()], false)).collect();
    entries.push(("the paper's mean".into(), "black", false));
    let legend = Frame { top: 30.0, ..f };
    legend.legend(&mut s, &entries);
    s.push_str("</svg>\n");
    s
}

/// One line of a line chart, with an optional ± band per point (drawn as error bars).
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub spread: Vec<f64>,
    pub dashed: bool,
}

pub fn lines(title: &str, x_label: &str, y_label: &str, series: &[Series]) -> String {
    let pts = || series.iter().flat_map(|s| s.points.iter().copied());
    let ext = series.iter().flat_map(|s| {
        s.points.iter().zip(s.spread.iter().chain(std::iter::repeat(&0.0))).flat_map(|(p, e)| [p.1 - e, p.1 + e])
    });
    let (y_lo, y_hi) = y_range(ext);
    let x_lo = pts().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let x_hi = pts().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let (x_lo, x_hi) = if x_lo.is_finite() && x_hi > x_lo { (x_lo, x_hi) } else { (0.0, 1.0) };
    let f = Frame { w: 800.0, h: 440.0, left: 80.0, top: 40.0, pw: 700.0, ph: 340.0, y_lo, y_hi };
    let x = |v: f64| f.left + (v - x_lo) / (x_hi - x_lo) * f.pw;
    let mut s = String::new();
    f.open(&mut s, title, y_label);
    for t in ticks(x_lo, x_hi) {
        let _ = write!(s, r#"<text x="{:.1}" y="{}" text-anchor="middle">{t}</text>"#, x(t), f.top + f.ph + 18.0);
    }
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        f.left + f.pw / 2.0,
        f.h - 12.0,
        escape(x_label)
    );
    for (k, line) in series.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let path: Vec<String> = line.points.iter().map(|&(a, b)| format!("{:.1},{:.1}", x(a), f.y(b))).collect();
        let dash = if line.dashed { r#" stroke-dasharray="6 4""# } else { "" };
        let _ =
            write!(s, r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="2"{dash}/>"#, path.join(" "));
        for (&(a, b), &e) in line.points.iter().zip(&line.spread) {
            let _ = write!(
                s,
                r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{color}"/>"#,
                x(a),
                f.y(b - e),
                x(a),
                f.y(b + e)
            );
            let _ = write!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{color}"/>"#, x(a), f.y(b));
        }
    }
    let entries: Vec<(String, &str, bool)> =
        series.iter().enumerate().map(|(k, l)| (l.name.clone(), PALETTE[k % PALETTE.len()], l.dashed)).collect();
    f.legend(&mut s, &entries);
    s.push_str("</svg>\n");
    s
}

/// Trajectories in the plane with equal x and y scales (a map, not a chart): each path
/// a polyline (name, points, colour) with a dot at its start and an arrowhead at its end,
/// plus labelled markers.
pub fn paths(title: &str, paths: &[(&str, &[[f64; 2]], &str)], markers: &[(&str, [f64; 2])]) -> String {
    let all = || paths.iter().flat_map(|(_, p, _)| p.iter()).chain(markers.iter().map(|(_, m)| m));
    let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in all() {
        x_lo = x_lo.min(p[0]);
        x_hi = x_hi.max(p[0]);
        y_lo = y_lo.min(p[1]);
        y_hi = y_hi.max(p[1]);
    }
    if !(x_lo.is_finite() && y_lo.is_finite()) {
        (x_lo, x_hi, y_lo, y_hi) = (0.0, 1.0, 0.0, 1.0);
    }
    let (w, h, left, top, pw, ph) = (800.0, 640.0, 80.0, 40.0, 560.0, 540.0);
    // One scale for both axes, the data centred in the plot.
    let span = (x_hi - x_lo).max(y_hi - y_lo).max(1.0) * 1.05;
    let scale = (pw / span).min(ph / span);
    let (xc, yc) = ((x_lo + x_hi) / 2.0, (y_lo + y_hi) / 2.0);
    let x = |v: f64| left + pw / 2.0 + (v - xc) * scale;
    let y = |v: f64| top + ph / 2.0 - (v - yc) * scale;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = write!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = write!(s, r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#, w / 2.0, escape(title));
    let _ = write!(s, r##"<rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="#888"/>"##);
    let (xv_lo, xv_hi) = (xc - pw / 2.0 / scale, xc + pw / 2.0 / scale);
    let (yv_lo, yv_hi) = (yc - ph / 2.0 / scale, yc + ph / 2.0 / scale);
    for t in ticks(xv_lo, xv_hi) {
        let _ = write!(s, r#"<text x="{:.1}" y="{}" text-anchor="middle">{t}</text>"#, x(t), top + ph + 18.0);
    }
    for t in ticks(yv_lo, yv_hi) {
        let _ = write!(s, r#"<text x="{}" y="{:.1}" text-anchor="end">{t}</text>"#, left - 6.0, y(t) + 4.0);
    }
    let _ = write!(s, r#"<text x="{}" y="{}" text-anchor="middle">x</text>"#, left + pw / 2.0, h - 20.0);
    let _ = write!(s, r#"<text x="20" y="{}" text-anchor="middle">y</text>"#, top + ph / 2.0);
    for (k, &(name, p, color)) in paths.iter().enumerate() {
        let pts: Vec<String> = p.iter().map(|q| format!("{:.1},{:.1}", x(q[0]), y(q[1]))).collect();
        let _ = write!(s, r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="2"/>"#, pts.join(" "));
        if let (Some(a), Some(b)) = (p.first(), p.last()) {
            let _ = write!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="4" fill="{color}"/>"#, x(a[0]), y(a[1]));
            // The arrowhead points along the last segment.
            let prev = p.iter().rev().find(|q| (q[0] - b[0]).hypot(q[1] - b[1]) * scale > 2.0).unwrap_or(a);
            let (dx, dy) = (x(b[0]) - x(prev[0]), y(b[1]) - y(prev[1]));
            let len = dx.hypot(dy).max(1e-9);
            let (ux, uy) = (dx / len, dy / len);
            let (tx, ty) = (x(b[0]), y(b[1]));
            let corner = |side: f64| (tx - 10.0 * ux - side * 5.0 * uy, ty - 10.0 * uy + side * 5.0 * ux);
            let ((ax, ay), (bx, by)) = (corner(1.0), corner(-1.0));
            let _ = write!(s, r#"<polygon points="{tx:.1},{ty:.1} {ax:.1},{ay:.1} {bx:.1},{by:.1}" fill="{color}"/>"#);
        }
        let ly = top + 16.0 + 18.0 * k as f64;
        let lx = left + pw + 12.0;
        let _ =
            write!(s, r#"<line x1="{lx}" y1="{ly}" x2="{}" y2="{ly}" stroke="{color}" stroke-width="3"/>"#, lx + 20.0);
        let _ = write!(s, r#"<text x="{}" y="{}">{}</text>"#, lx + 26.0, ly + 4.0, escape(name));
    }
    for (name, m) in markers {
        let (mx, my) = (x(m[0]), y(m[1]));
        let _ =
            write!(s, r##"<circle cx="{mx:.1}" cy="{my:.1}" r="9" fill="none" stroke="#c03030" stroke-width="2"/>"##);
        let _ = write!(s, r##"<text x="{:.1}" y="{:.1}" fill="#c03030">{}</text>"##, mx + 12.0, my - 8.0, escape(name));
    }
    s.push_str("</svg>\n");
    s
}

/// One column of a strip chart: a label and its values (one point each).
pub struct Strip {
    pub label: String,
    pub values: Vec<f64>,
}

/// Per-category points (every value, jittered sideways) with the mean as a bar and ± one
/// standard deviation as a whisker, plus labelled horizontal reference lines: a study of
/// configurations × seeds at a glance.
pub fn strips(title: &str, y_label: &str, strips: &[Strip], references: &[(String, f64)]) -> String {
    let all = strips.iter().flat_map(|c| c.values.iter().copied()).chain(references.iter().map(|r| r.1));
    let (y_lo, y_hi) = y_range(all);
    let w = (140.0 + strips.len() as f64 * 70.0).max(640.0);
    let f = Frame { w, h: 520.0, left: 80.0, top: 40.0, pw: w - 100.0, ph: 320.0, y_lo, y_hi };
    let mut s = String::new();
    f.open(&mut s, title, y_label);
    for (k, (name, v)) in references.iter().enumerate() {
        let yy = f.y(*v);
        let _ = write!(
            s,
            r##"<line x1="{}" y1="{yy:.1}" x2="{}" y2="{yy:.1}" stroke="#c03030" stroke-dasharray="6 4"/>"##,
            f.left,
            f.left + f.pw
        );
        let anchor = if k % 2 == 0 { ("end", f.left + f.pw - 4.0) } else { ("start", f.left + 4.0) };
        let _ = write!(
            s,
            r##"<text x="{:.1}" y="{:.1}" text-anchor="{}" fill="#c03030">{} ({v:.0})</text>"##,
            anchor.1,
            yy - 4.0,
            anchor.0,
            escape(name)
        );
    }
    let slot = f.pw / strips.len().max(1) as f64;
    for (k, strip) in strips.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let cx = f.left + (k as f64 + 0.5) * slot;
        let n = strip.values.len();
        for (j, v) in strip.values.iter().enumerate() {
            let dx = if n > 1 { (j as f64 / (n - 1) as f64 - 0.5) * slot * 0.4 } else { 0.0 };
            let _ = write!(
                s,
                r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{color}" fill-opacity="0.6"/>"#,
                cx + dx,
                f.y(*v)
            );
        }
        if n > 0 {
            let mean = strip.values.iter().sum::<f64>() / n as f64;
            let std = (strip.values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
            let half = slot * 0.3;
            let _ = write!(
                s,
                r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="black" stroke-width="3"/>"#,
                cx - half,
                f.y(mean),
                cx + half,
                f.y(mean)
            );
            let _ = write!(
                s,
                r#"<line x1="{cx:.1}" y1="{:.1}" x2="{cx:.1}" y2="{:.1}" stroke="black"/>"#,
                f.y(mean - std),
                f.y(mean + std)
            );
        }
        let (lx, ly) = (cx, f.top + f.ph + 12.0);
        let _ = write!(
            s,
            r#"<text x="{lx:.1}" y="{ly:.1}" text-anchor="end" transform="rotate(-40 {lx:.1} {ly:.1})">{}</text>"#,
            escape(&strip.label)
        );
    }
    s.push_str("</svg>\n");
    s
}
