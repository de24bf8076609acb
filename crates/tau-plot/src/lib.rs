//! Small, deterministic SVG plots: stacked line-chart panels and grids of heat maps. The same data gives the
//! same bytes, so committed figures can be regenerated and compared by a test.
//!
//! Not here: any data processing, file I/O or knowledge of the device; callers pass numbers and labels.

use std::fmt::Write;

/// Colours for series, in order.
const PALETTE: [&str; 8] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

/// One line of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Points (x, y); non-finite points break the line.
    pub points: Vec<(f64, f64)>,
    /// Dashed line.
    pub dashed: bool,
}

impl Series {
    /// A solid series.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series { name: name.into(), points, dashed: false }
    }

    /// The same series, dashed.
    pub fn dashed(mut self) -> Series {
        self.dashed = true;
        self
    }
}

/// One panel of line charts sharing axes.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    /// Panel title.
    pub title: String,
    /// X axis label, with unit.
    pub x_label: String,
    /// Y axis label, with unit.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
}

/// Escapes text for SVG.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Formats a coordinate with two decimals (deterministic, compact).
fn c(v: f64) -> String {
    format!("{v:.2}")
}

/// "Nice" tick positions covering [lo, hi].
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(hi > lo) {
        return vec![lo];
    }
    let raw = (hi - lo) / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() * step;
    (0..=12).map(|i| first + step * i as f64).take_while(|t| *t <= hi + step * 1e-9).collect()
}

/// Tick label: compact, with an exponent when needed.
fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    }
}

struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
}

impl Axis {
    fn fit(values: impl Iterator<Item = f64>, log: bool) -> Axis {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
            let v = if log { v.log10() } else { v };
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        if hi - lo < 1e-12 * (1.0 + lo.abs()) {
            let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
            (lo, hi) = (lo - pad, hi + pad);
        } else if !log {
            let pad = (hi - lo) * 0.05;
            (lo, hi) = (lo - pad, hi + pad);
        }
        Axis { lo, hi, log }
    }

    /// Maps a data value to [0, 1].
    fn unit(&self, v: f64) -> f64 {
        let v = if self.log { v.log10() } else { v };
        (v - self.lo) / (self.hi - self.lo)
    }

    fn ticks(&self) -> Vec<(f64, String)> {
        if self.log {
            let (a, b) = (self.lo.floor() as i32, self.hi.ceil() as i32);
            (a..=b)
                .map(|e| ((e as f64 - self.lo) / (self.hi - self.lo), format!("1e{e}")))
                .filter(|(u, _)| (-1e-9..=1.0 + 1e-9).contains(u))
                .collect()
        } else {
            ticks(self.lo, self.hi).into_iter().map(|t| (self.unit(t), tick_label(t))).collect()
        }
    }
}

/// Stacked line-chart panels in one SVG document, `width` pixels wide, each panel `panel_height` high.
pub fn line_panels(title: &str, panels: &[Panel], width: f64, panel_height: f64) -> String {
    let (left, right, top, gap) = (80.0, 170.0, 40.0, 60.0);
    let height = top + panels.len() as f64 * (panel_height + gap);
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" viewBox="0 0 {} {}" font-family="sans-serif" font-size="12">"#,
        c(width),
        c(height),
        c(width),
        c(height)
    );
    let _ = write!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ =
        write!(s, r#"<text x="{}" y="22" font-size="15" text-anchor="middle">{}</text>"#, c(width / 2.0), esc(title));
    for (pi, p) in panels.iter().enumerate() {
        let y0 = top + pi as f64 * (panel_height + gap) + 20.0;
        let (x0, w, h) = (left, width - left - right, panel_height);
        let xs = Axis::fit(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0)), p.log_x);
        let ys = Axis::fit(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1)), p.log_y);
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" font-size="13" text-anchor="middle">{}</text>"#,
            c(x0 + w / 2.0),
            c(y0 - 6.0),
            esc(&p.title)
        );
        let _ = write!(
            s,
            r##"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="#444"/>"##,
            c(x0),
            c(y0),
            c(w),
            c(h)
        );
        for (u, label) in xs.ticks() {
            let x = x0 + u * w;
            let _ =
                write!(s, r##"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="#ddd"/>"##, c(x), c(y0), c(x), c(y0 + h));
            let _ =
                write!(s, r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#, c(x), c(y0 + h + 15.0), esc(&label));
        }
        for (u, label) in ys.ticks() {
            let y = y0 + h - u * h;
            let _ =
                write!(s, r##"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="#ddd"/>"##, c(x0), c(y), c(x0 + w), c(y));
            let _ =
                write!(s, r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#, c(x0 - 5.0), c(y + 4.0), esc(&label));
        }
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            c(x0 + w / 2.0),
            c(y0 + h + 32.0),
            esc(&p.x_label)
        );
        let _ = write!(
            s,
            r#"<text transform="translate({},{}) rotate(-90)" text-anchor="middle">{}</text>"#,
            c(x0 - 58.0),
            c(y0 + h / 2.0),
            esc(&p.y_label)
        );
        for (si, series) in p.series.iter().enumerate() {
            let color = PALETTE[si % PALETTE.len()];
            let mut d = String::new();
            let mut pen_up = true;
            for &(x, y) in &series.points {
                let ok = x.is_finite() && y.is_finite() && (!p.log_x || x > 0.0) && (!p.log_y || y > 0.0);
                if !ok {
                    pen_up = true;
                    continue;
                }
                let px = x0 + xs.unit(x).clamp(-0.02, 1.02) * w;
                let py = y0 + h - ys.unit(y).clamp(-0.02, 1.02) * h;
                let _ = write!(d, "{}{},{} ", if pen_up { "M" } else { "L" }, c(px), c(py));
                pen_up = false;
            }
            let dash = if series.dashed { r#" stroke-dasharray="6,4""# } else { "" };
            let _ = write!(s, r#"<path d="{}" fill="none" stroke="{color}" stroke-width="1.5"{dash}/>"#, d.trim_end());
            let ly = y0 + 12.0 + si as f64 * 16.0;
            let lx = x0 + w + 10.0;
            let _ = write!(
                s,
                r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="{color}" stroke-width="2"{dash}/>"#,
                c(lx),
                c(ly - 4.0),
                c(lx + 20.0),
                c(ly - 4.0)
            );
            let _ = write!(s, r#"<text x="{}" y="{}">{}</text>"#, c(lx + 25.0), c(ly), esc(&series.name));
        }
    }
    s.push_str("</svg>\n");
    s
}

/// One heat map: `values[row][col]` on a regular grid, rows along y (first row at `y_range.0`), `None` drawn as
/// a hatched "no value" cell.
#[derive(Clone, Debug)]
pub struct HeatMap {
    /// Panel title.
    pub title: String,
    /// Range of x covered by the columns' centres.
    pub x_range: (f64, f64),
    /// Range of y covered by the rows' centres.
    pub y_range: (f64, f64),
    /// Cell values.
    pub values: Vec<Vec<Option<f64>>>,
    /// Rectangle to outline (x0, y0, x1, y1), e.g. the workspace cube's section.
    pub outline: Option<(f64, f64, f64, f64)>,
}

/// A blue → yellow colour for u in [0, 1].
fn color(u: f64) -> String {
    let u = u.clamp(0.0, 1.0);
    let stops = [
        (0.0, (48.0, 18.0, 59.0)),
        (0.33, (40.0, 130.0, 200.0)),
        (0.66, (120.0, 220.0, 100.0)),
        (1.0, (250.0, 230.0, 40.0)),
    ];
    let mut rgb = stops[0].1;
    for w in stops.windows(2) {
        let ((a, ca), (b, cb)) = (w[0], w[1]);
        if u >= a && u <= b {
            let t = (u - a) / (b - a);
            rgb = (ca.0 + t * (cb.0 - ca.0), ca.1 + t * (cb.1 - ca.1), ca.2 + t * (cb.2 - ca.2));
        }
    }
    format!("#{:02x}{:02x}{:02x}", rgb.0 as u8, rgb.1 as u8, rgb.2 as u8)
}

/// Heat maps side by side with one shared colour scale [`lo`, `hi`] labelled `scale_label`.
pub fn heat_maps(
    title: &str,
    maps: &[HeatMap],
    axis_labels: (&str, &str),
    scale: (f64, f64),
    scale_label: &str,
) -> String {
    let (panel, gap, left, top) = (260.0, 70.0, 60.0, 50.0);
    let width = left + maps.len() as f64 * (panel + gap) + 90.0;
    let height = top + panel + 80.0;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" viewBox="0 0 {} {}" font-family="sans-serif" font-size="12">"#,
        c(width),
        c(height),
        c(width),
        c(height)
    );
    s.push_str(r##"<defs><pattern id="none" width="6" height="6" patternUnits="userSpaceOnUse"><rect width="6" height="6" fill="#eee"/><path d="M0,6 L6,0" stroke="#999"/></pattern></defs>"##);
    s.push_str(r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ =
        write!(s, r#"<text x="{}" y="22" font-size="15" text-anchor="middle">{}</text>"#, c(width / 2.0), esc(title));
    for (mi, m) in maps.iter().enumerate() {
        let x0 = left + mi as f64 * (panel + gap);
        let rows = m.values.len().max(1);
        let cols = m.values.first().map_or(1, |r| r.len().max(1));
        let (cw, ch) = (panel / cols as f64, panel / rows as f64);
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            c(x0 + panel / 2.0),
            c(top - 8.0),
            esc(&m.title)
        );
        for (ri, row) in m.values.iter().enumerate() {
            for (ci, v) in row.iter().enumerate() {
                let fill = match v {
                    Some(v) if v.is_finite() => color((v - scale.0) / (scale.1 - scale.0)),
                    _ => "url(#none)".into(),
                };
                let y = top + panel - (ri + 1) as f64 * ch;
                let _ = write!(
                    s,
                    r#"<rect x="{}" y="{}" width="{}" height="{}" fill="{fill}"/>"#,
                    c(x0 + ci as f64 * cw),
                    c(y),
                    c(cw + 0.3),
                    c(ch + 0.3)
                );
            }
        }
        let (xa, xb) = m.x_range;
        let (ya, yb) = m.y_range;
        let to_px = |x: f64, y: f64| {
            let u = if xb > xa { (x - xa) / (xb - xa) } else { 0.5 };
            let v = if yb > ya { (y - ya) / (yb - ya) } else { 0.5 };
            (x0 + cw / 2.0 + u * (panel - cw), top + panel - ch / 2.0 - v * (panel - ch))
        };
        if let Some((ax, ay, bx, by)) = m.outline {
            let (p0, p1) = (to_px(ax, ay), to_px(bx, by));
            let _ = write!(
                s,
                r#"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="white" stroke-width="2" stroke-dasharray="5,3"/>"#,
                c(p0.0.min(p1.0)),
                c(p0.1.min(p1.1)),
                c((p1.0 - p0.0).abs()),
                c((p1.1 - p0.1).abs())
            );
        }
        for t in ticks(xa, xb) {
            let (px, _) = to_px(t, ya);
            let _ = write!(
                s,
                r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
                c(px),
                c(top + panel + 15.0),
                tick_label(t)
            );
        }
        for t in ticks(ya, yb) {
            let (_, py) = to_px(xa, t);
            let _ = write!(
                s,
                r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
                c(x0 - 4.0),
                c(py + 4.0),
                tick_label(t)
            );
        }
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            c(x0 + panel / 2.0),
            c(top + panel + 32.0),
            esc(axis_labels.0)
        );
        let _ = write!(
            s,
            r#"<text transform="translate({},{}) rotate(-90)" text-anchor="middle">{}</text>"#,
            c(x0 - 40.0),
            c(top + panel / 2.0),
            esc(axis_labels.1)
        );
    }
    // Colour bar.
    let bx = width - 70.0;
    for i in 0..50 {
        let u = i as f64 / 49.0;
        let _ = write!(
            s,
            r#"<rect x="{}" y="{}" width="14" height="{}" fill="{}"/>"#,
            c(bx),
            c(top + panel - (i + 1) as f64 * panel / 50.0),
            c(panel / 50.0 + 0.3),
            color(u)
        );
    }
    let _ = write!(s, r#"<text x="{}" y="{}">{}</text>"#, c(bx + 18.0), c(top + 10.0), tick_label(scale.1));
    let _ = write!(s, r#"<text x="{}" y="{}">{}</text>"#, c(bx + 18.0), c(top + panel), tick_label(scale.0));
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        c(bx + 7.0),
        c(top + panel + 32.0),
        esc(scale_label)
    );
    let _ = write!(
        s,
        r##"<rect x="{}" y="{}" width="14" height="10" fill="url(#none)"/><text x="{}" y="{}">none</text>"##,
        c(bx),
        c(top + panel + 45.0),
        c(bx + 18.0),
        c(top + panel + 54.0)
    );
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice_and_cover_the_range() {
        assert_eq!(ticks(0.0, 1.0), vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]);
        let t = ticks(-0.013, 0.027);
        assert!(t.first().is_some_and(|f| *f >= -0.013) && t.len() >= 3);
    }

    #[test]
    fn plots_are_deterministic_and_well_formed() {
        let p = Panel {
            title: "t".into(),
            x_label: "time (s)".into(),
            y_label: "x (m)".into(),
            series: vec![Series::new("a<b", vec![(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0)])],
            ..Panel::default()
        };
        let a = line_panels("T", std::slice::from_ref(&p), 600.0, 200.0);
        assert_eq!(a, line_panels("T", &[p], 600.0, 200.0));
        assert!(a.starts_with("<svg") && a.trim_end().ends_with("</svg>") && a.contains("a&lt;b"));
        let m = HeatMap {
            title: "z".into(),
            x_range: (0.0, 1.0),
            y_range: (0.0, 1.0),
            values: vec![vec![Some(1.0), None]],
            outline: None,
        };
        let h = heat_maps("H", &[m], ("x", "y"), (0.0, 2.0), "k");
        assert!(h.contains("url(#none)") && h.ends_with("</svg>\n"));
    }
}
