//! A small SVG toolkit: linear scales, nice ticks, axes, legends and line paths.
//!
//! Everything is written as text with explicit presentation attributes (no external style
//! sheet), so that a plot copied out of the page still looks the same. User strings are escaped
//! with [`esc`]; numbers are written with one decimal ([`coord`]).

use std::fmt::Write as _;

use crate::format::{coord, esc, fixed_label, int_label};

/// Width of every plot's view box, in user units (≈ CSS pixels at 100 %).
pub(crate) const WIDTH: f64 = 880.0;
/// Font size of tick labels and legends.
pub(crate) const FONT: f64 = 13.0;
/// Font size of axis titles.
pub(crate) const TITLE_FONT: f64 = 14.0;

/// Line colours for models (Matplotlib's tab10: blue, red and grey first, as in the paper).
pub(crate) const PALETTE: [&str; 10] = [
    "#1f77b4", "#d62728", "#7f7f7f", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
    "#bcbd22", "#ff7f0e",
];

/// The colour of series `index` of the palette.
pub(crate) fn color(index: usize) -> &'static str {
    PALETTE[index % PALETTE.len()]
}

/// The dash pattern of dashed series.
pub(crate) const DASHED: &str = "8 5";
/// The dash pattern of dotted marks.
pub(crate) const DOTTED: &str = "2 4";

/// A rough width of `text` at `font` size (sans-serif averages ≈ 0.58 em per character).
pub(crate) fn text_width(text: &str, font: f64) -> f64 {
    text.chars().count() as f64 * font * 0.58
}

/// A linear map from a data domain onto a pixel range.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Scale {
    pub(crate) d0: f64,
    pub(crate) d1: f64,
    pub(crate) r0: f64,
    pub(crate) r1: f64,
}

impl Scale {
    pub(crate) fn new(domain: (f64, f64), range: (f64, f64)) -> Self {
        let (mut d0, mut d1) = domain;
        if (d1 - d0).abs() < f64::EPSILON * d0.abs().max(1.0) {
            // A degenerate domain: centre the value.
            d0 -= 0.5;
            d1 += 0.5;
        }
        Self {
            d0,
            d1,
            r0: range.0,
            r1: range.1,
        }
    }

    pub(crate) fn map(&self, v: f64) -> f64 {
        self.r0 + (v - self.d0) / (self.d1 - self.d0) * (self.r1 - self.r0)
    }

    /// Whether `v` lies inside the domain (with a little slack for rounding).
    pub(crate) fn contains(&self, v: f64) -> bool {
        let (lo, hi) = if self.d0 <= self.d1 {
            (self.d0, self.d1)
        } else {
            (self.d1, self.d0)
        };
        let slack = (hi - lo) * 1e-9;
        v >= lo - slack && v <= hi + slack
    }
}

/// A "nice" step (1, 2 or 5 × 10^k) that splits `span` into about `target` intervals.
pub(crate) fn nice_step(span: f64, target: usize) -> f64 {
    let span = if span.is_finite() && span > 0.0 {
        span
    } else {
        1.0
    };
    let raw = span / target.max(1) as f64;
    let magnitude = 10f64.powi(raw.log10().floor() as i32);
    let norm = raw / magnitude;
    let nice = if norm < 1.5 {
        1.0
    } else if norm < 3.0 {
        2.0
    } else if norm < 7.0 {
        5.0
    } else {
        10.0
    };
    nice * magnitude
}

/// Decimals needed to print multiples of `step` exactly.
pub(crate) fn step_decimals(step: f64) -> usize {
    if step >= 1.0 || step <= 0.0 || !step.is_finite() {
        0
    } else {
        (-step.log10().floor()) as usize
    }
}

/// Ticks: the multiples of a nice step inside `[lo, hi]`, and the decimals to print them with.
pub(crate) fn ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, usize) {
    let step = nice_step(hi - lo, target);
    ticks_with_step(lo, hi, step)
}

/// The multiples of `step` inside `[lo, hi]`.
pub(crate) fn ticks_with_step(lo: f64, hi: f64, step: f64) -> (Vec<f64>, usize) {
    let mut out = Vec::new();
    if !(lo.is_finite() && hi.is_finite() && step > 0.0) {
        return (out, 0);
    }
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    for i in first..=last {
        // i·step rather than repeated addition, to keep ticks exact multiples.
        let v = i as f64 * step;
        out.push(if v.abs() < step * 1e-9 { 0.0 } else { v });
        if out.len() > 200 {
            break;
        }
    }
    (out, step_decimals(step))
}

/// A domain widened outwards to multiples of a nice step, so that the frame ends on ticks.
pub(crate) fn nice_domain(lo: f64, hi: f64, target: usize) -> (f64, f64) {
    let (lo, hi) = if lo.is_finite() && hi.is_finite() {
        (lo.min(hi), lo.max(hi))
    } else {
        (0.0, 1.0)
    };
    let (lo, hi) = if hi - lo < 1e-12 {
        let pad = if lo.abs() > 1e-12 {
            lo.abs() * 0.05
        } else {
            0.5
        };
        (lo - pad, hi + pad)
    } else {
        (lo, hi)
    };
    let step = nice_step(hi - lo, target);
    (
        (lo / step + 1e-9).floor() * step,
        (hi / step - 1e-9).ceil() * step,
    )
}

/// The finite minimum and maximum of `values`, if any.
pub(crate) fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// The rectangle a plot's data is drawn in.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Frame {
    pub(crate) left: f64,
    pub(crate) top: f64,
    pub(crate) width: f64,
    pub(crate) height: f64,
}

impl Frame {
    pub(crate) fn right(&self) -> f64 {
        self.left + self.width
    }
    pub(crate) fn bottom(&self) -> f64 {
        self.top + self.height
    }
    pub(crate) fn x_scale(&self, domain: (f64, f64)) -> Scale {
        Scale::new(domain, (self.left, self.right()))
    }
    pub(crate) fn y_scale(&self, domain: (f64, f64)) -> Scale {
        Scale::new(domain, (self.bottom(), self.top))
    }
}

/// A tick with its label.
#[derive(Clone, Debug)]
pub(crate) struct Tick {
    pub(crate) value: f64,
    pub(crate) label: String,
}

/// Ticks labelled with `decimals` decimals.
pub(crate) fn labelled(values: &[f64], decimals: usize) -> Vec<Tick> {
    values
        .iter()
        .map(|&value| Tick {
            value,
            label: fixed_label(value, decimals),
        })
        .collect()
}

/// Ticks at whole numbers (samples, days), labelled as integers with a typographic minus.
pub(crate) fn labelled_int(values: &[f64]) -> Vec<Tick> {
    values
        .iter()
        .map(|&value| Tick {
            value,
            label: int_label(value.round() as i64),
        })
        .collect()
}

/// How a legend entry's sample is drawn.
#[derive(Clone, Debug)]
pub(crate) enum Swatch {
    /// A line, optionally dashed, optionally with a circle marker.
    Line {
        color: String,
        dash: Option<&'static str>,
        width: f64,
        marker: bool,
    },
    /// A filled box.
    Box { color: String, opacity: f64 },
}

/// One legend entry.
#[derive(Clone, Debug)]
pub(crate) struct LegendItem {
    pub(crate) label: String,
    pub(crate) swatch: Swatch,
}

const SWATCH_W: f64 = 30.0;
const LEGEND_ROW: f64 = 20.0;

/// Lays the legend out in rows within `width`, returning each entry's position and the height.
fn legend_layout(items: &[LegendItem], width: f64) -> (Vec<(f64, f64)>, f64) {
    let mut positions = Vec::with_capacity(items.len());
    let (mut x, mut y) = (0.0, 0.0);
    for item in items {
        let w = SWATCH_W + 6.0 + text_width(&item.label, FONT) + 22.0;
        if x > 0.0 && x + w > width {
            x = 0.0;
            y += LEGEND_ROW;
        }
        positions.push((x, y));
        x += w;
    }
    let height = if items.is_empty() {
        0.0
    } else {
        y + LEGEND_ROW
    };
    (positions, height)
}

/// The height a legend of `items` takes in `width`.
pub(crate) fn legend_height(items: &[LegendItem], width: f64) -> f64 {
    legend_layout(items, width).1
}

/// An SVG document under construction.
pub(crate) struct Svg {
    out: String,
}

impl Svg {
    /// Opens `<svg data-plot="{plot}">` of the standard width and `height`, with an accessible
    /// title.
    pub(crate) fn new(plot: &str, height: f64, title: &str) -> Self {
        let mut out = String::with_capacity(16 * 1024);
        let _ = write!(
            out,
            "<svg data-plot=\"{plot}\" viewBox=\"0 0 {w} {h}\" \
             width=\"{w}\" height=\"{h}\" role=\"img\" aria-label=\"{title}\" \
             font-family=\"system-ui, -apple-system, 'Segoe UI', Roboto, 'Helvetica Neue', Arial, sans-serif\" \
             font-size=\"{FONT}\"><title>{title}</title>",
            plot = esc(plot),
            w = coord(WIDTH),
            h = coord(height),
            title = esc(title),
        );
        Self { out }
    }

    /// Appends raw markup (already escaped).
    pub(crate) fn raw(&mut self, markup: &str) {
        self.out.push_str(markup);
    }

    /// Closes the document.
    pub(crate) fn finish(mut self) -> String {
        self.out.push_str("</svg>");
        self.out
    }

    /// A text element; `anchor` is `start`, `middle` or `end`.
    pub(crate) fn text(&mut self, x: f64, y: f64, anchor: &str, attrs: &str, text: &str) {
        let _ = write!(
            self.out,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"{anchor}\"{attrs}>{}</text>",
            coord(x),
            coord(y),
            esc(text)
        );
    }

    /// A straight line.
    pub(crate) fn line(&mut self, (x1, y1): (f64, f64), (x2, y2): (f64, f64), attrs: &str) {
        let _ = write!(
            self.out,
            "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\"{attrs}/>",
            coord(x1),
            coord(y1),
            coord(x2),
            coord(y2)
        );
    }

    /// A rectangle.
    pub(crate) fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, attrs: &str) {
        let _ = write!(
            self.out,
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"{attrs}/>",
            coord(x),
            coord(y),
            coord(w.max(0.0)),
            coord(h.max(0.0))
        );
    }

    /// The frame's border.
    pub(crate) fn frame(&mut self, frame: &Frame) {
        self.rect(
            frame.left,
            frame.top,
            frame.width,
            frame.height,
            " fill=\"none\" stroke=\"#444\" stroke-width=\"1\"",
        );
    }

    /// A bottom (or top, with `top`) x axis: ticks, labels and light vertical grid lines.
    pub(crate) fn x_axis(
        &mut self,
        frame: &Frame,
        scale: &Scale,
        ticks: &[Tick],
        title: &str,
        top: bool,
        grid: bool,
    ) {
        let _ = write!(
            self.out,
            "<g data-axis=\"{}\">",
            if top { "x-top" } else { "x" }
        );
        for tick in ticks.iter().filter(|t| scale.contains(t.value)) {
            let x = scale.map(tick.value);
            if grid {
                self.line(
                    (x, frame.top),
                    (x, frame.bottom()),
                    " stroke=\"#e3e3e3\" stroke-width=\"1\"",
                );
            }
            if top {
                self.line((x, frame.top), (x, frame.top - 5.0), " stroke=\"#444\"");
                self.text(x, frame.top - 9.0, "middle", " fill=\"#555\"", &tick.label);
            } else {
                self.line(
                    (x, frame.bottom()),
                    (x, frame.bottom() + 5.0),
                    " stroke=\"#444\"",
                );
                self.text(x, frame.bottom() + 19.0, "middle", "", &tick.label);
            }
        }
        if !title.is_empty() {
            let cx = frame.left + frame.width / 2.0;
            if top {
                self.text(
                    cx,
                    frame.top - 27.0,
                    "middle",
                    &format!(" fill=\"#555\" font-size=\"{TITLE_FONT}\""),
                    title,
                );
            } else {
                self.text(
                    cx,
                    frame.bottom() + 40.0,
                    "middle",
                    &format!(" font-size=\"{TITLE_FONT}\""),
                    title,
                );
            }
        }
        self.out.push_str("</g>");
    }

    /// A left y axis: ticks, labels, horizontal grid lines and a rotated title.
    pub(crate) fn y_axis(&mut self, frame: &Frame, scale: &Scale, ticks: &[Tick], title: &str) {
        self.out.push_str("<g data-axis=\"y\">");
        for tick in ticks.iter().filter(|t| scale.contains(t.value)) {
            let y = scale.map(tick.value);
            self.line(
                (frame.left, y),
                (frame.right(), y),
                " stroke=\"#e3e3e3\" stroke-width=\"1\"",
            );
            self.line((frame.left - 5.0, y), (frame.left, y), " stroke=\"#444\"");
            self.text(frame.left - 8.0, y + 4.5, "end", "", &tick.label);
        }
        if !title.is_empty() {
            let x = frame.left - 58.0;
            let y = frame.top + frame.height / 2.0;
            let _ = write!(
                self.out,
                "<text x=\"{x}\" y=\"{y}\" text-anchor=\"middle\" font-size=\"{TITLE_FONT}\" \
                 transform=\"rotate(-90 {x} {y})\">{}</text>",
                esc(title),
                x = coord(x),
                y = coord(y),
            );
        }
        self.out.push_str("</g>");
    }

    /// A legend laid out in rows from (`x`, `y`) within `width`.
    pub(crate) fn legend(&mut self, items: &[LegendItem], x: f64, y: f64, width: f64) {
        if items.is_empty() {
            return;
        }
        let (positions, _) = legend_layout(items, width);
        self.out.push_str("<g data-role=\"legend\">");
        for (item, (dx, dy)) in items.iter().zip(positions) {
            let (sx, sy) = (x + dx, y + dy + LEGEND_ROW / 2.0);
            let _ = write!(self.out, "<g data-legend=\"{}\">", esc(&item.label));
            match &item.swatch {
                Swatch::Line {
                    color,
                    dash,
                    width,
                    marker,
                } => {
                    let dash = dash
                        .map(|d| format!(" stroke-dasharray=\"{d}\""))
                        .unwrap_or_default();
                    self.line(
                        (sx, sy),
                        (sx + SWATCH_W, sy),
                        &format!(
                            " stroke=\"{}\" stroke-width=\"{}\"{dash}",
                            esc(color),
                            coord(*width)
                        ),
                    );
                    if *marker {
                        let _ = write!(
                            self.out,
                            "<circle cx=\"{}\" cy=\"{}\" r=\"4\" fill=\"{}\"/>",
                            coord(sx + SWATCH_W / 2.0),
                            coord(sy),
                            esc(color)
                        );
                    }
                }
                Swatch::Box { color, opacity } => {
                    self.rect(
                        sx,
                        sy - 6.0,
                        SWATCH_W,
                        12.0,
                        &format!(
                            " fill=\"{}\" fill-opacity=\"{opacity:.2}\" stroke=\"#888\" stroke-width=\"0.5\"",
                            esc(color)
                        ),
                    );
                }
            }
            self.text(sx + SWATCH_W + 6.0, sy + 4.5, "start", "", &item.label);
            self.out.push_str("</g>");
        }
        self.out.push_str("</g>");
    }
}

/// Path data through `points`, broken where a point is `None` (a gap).
pub(crate) fn polyline(points: impl IntoIterator<Item = Option<(f64, f64)>>) -> String {
    let mut d = String::new();
    let mut pen_down = false;
    for point in points {
        match point {
            Some((x, y)) if x.is_finite() && y.is_finite() => {
                let _ = write!(
                    d,
                    "{}{},{}",
                    if pen_down { "L" } else { "M" },
                    coord(x),
                    coord(y)
                );
                pen_down = true;
            }
            _ => pen_down = false,
        }
    }
    d
}

/// Reduces a long series to at most about `2 · buckets` points, keeping each bucket's minimum
/// and maximum (so that peaks survive), and gaps (non-finite values) as gaps.
pub(crate) fn decimate(xs: &[f64], ys: &[f64], buckets: usize) -> Vec<Option<(f64, f64)>> {
    let n = xs.len().min(ys.len());
    if n <= buckets.saturating_mul(4) || buckets == 0 {
        return (0..n)
            .map(|i| (ys[i].is_finite() && xs[i].is_finite()).then_some((xs[i], ys[i])))
            .collect();
    }
    let mut out = Vec::with_capacity(buckets * 2 + 2);
    let per = n.div_ceil(buckets);
    let mut start = 0;
    while start < n {
        let end = (start + per).min(n);
        let mut lo: Option<usize> = None;
        let mut hi: Option<usize> = None;
        let mut gap = false;
        for i in start..end {
            if !(ys[i].is_finite() && xs[i].is_finite()) {
                gap = true;
                continue;
            }
            if lo.is_none_or(|j| ys[i] < ys[j]) {
                lo = Some(i);
            }
            if hi.is_none_or(|j| ys[i] > ys[j]) {
                hi = Some(i);
            }
        }
        if let (Some(a), Some(b)) = (lo, hi) {
            let (first, second) = if a <= b { (a, b) } else { (b, a) };
            out.push(Some((xs[first], ys[first])));
            if second != first {
                out.push(Some((xs[second], ys[second])));
            }
        }
        if gap {
            out.push(None);
        }
        start = end;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_numbers() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(nice_step(1.0, 5), 0.2));
        assert!(close(nice_step(120.0, 10), 10.0));
        assert!(close(nice_step(0.1, 5), 0.02));
        let (t, d) = ticks(-60.0, 60.0, 8);
        assert_eq!(t.first().copied(), Some(-60.0));
        assert_eq!(t.last().copied(), Some(60.0));
        assert!(t.contains(&0.0));
        assert_eq!(d, 0);
        let (t, d) = ticks(0.88, 0.98, 5);
        assert_eq!(d, 2);
        assert_eq!(t.len(), 6);
        let (lo, hi) = nice_domain(0.883, 0.975, 5);
        assert!(
            (lo - 0.88).abs() < 1e-12 && (hi - 0.98).abs() < 1e-12,
            "{lo} {hi}"
        );
    }

    #[test]
    fn scale_maps() {
        let s = Scale::new((0.0, 10.0), (100.0, 200.0));
        assert_eq!(s.map(5.0), 150.0);
        let s = Scale::new((1.0, 1.0), (0.0, 10.0));
        assert_eq!(s.map(1.0), 5.0);
    }

    #[test]
    fn polyline_breaks_at_gaps() {
        let d = polyline([Some((0.0, 1.0)), Some((1.0, 2.0)), None, Some((3.0, 4.0))]);
        assert_eq!(d, "M0,1L1,2M3,4");
    }

    #[test]
    fn decimation_keeps_extremes() {
        let xs: Vec<f64> = (0..10_000).map(f64::from).collect();
        let mut ys = vec![0.0; 10_000];
        ys[5_000] = 9.0;
        let pts = decimate(&xs, &ys, 100);
        assert!(pts.len() <= 202);
        assert!(pts.iter().flatten().any(|&(_, y)| y == 9.0));
    }
}
