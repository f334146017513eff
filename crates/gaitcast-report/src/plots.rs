//! The page's plots as inline SVG.
//!
//! Each function returns `None` when it has nothing to draw, so that its section is omitted.
//! Every `<svg>` carries `data-plot`, every data series `data-series` (the model, arm or signal)
//! and `data-kind`, and marks such as δ or the input window `data-role`, so that the structure
//! can be checked without a browser.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::error::{ReportError, Result};
use crate::format::{coord, esc, fixed, fixed_label, int_label};
use crate::input::{CurveKind, CurvePoint, SuitUserRow, Timeline, TrainPoint};
use crate::svg::{
    DASHED, DOTTED, Frame, LegendItem, Svg, Swatch, WIDTH, color, decimate, extent, labelled,
    legend_height, nice_domain, polyline, text_width, ticks, ticks_with_step,
};
use crate::view::DayPoint;

/// Maps each model to its colour, by its position in the page's model order.
pub(crate) struct Colors<'a> {
    pub(crate) models: &'a [String],
}

impl Colors<'_> {
    pub(crate) fn of(&self, model: &str) -> &'static str {
        color(self.models.iter().position(|m| m == model).unwrap_or(0))
    }
}

const LEFT: f64 = 78.0;
const RIGHT: f64 = 24.0;

fn plot_width() -> f64 {
    WIDTH - LEFT - RIGHT
}

/// The model curves and repeat baselines of one model, points sorted by offset.
struct Curve<'a> {
    model: &'a str,
    kind: CurveKind,
    points: Vec<&'a CurvePoint>,
}

fn curves<'a>(points: &'a [CurvePoint], models: &[String]) -> Vec<Curve<'a>> {
    let mut grouped: BTreeMap<(usize, CurveKind), Curve<'a>> = BTreeMap::new();
    for p in points.iter().filter(|p| p.auroc.is_finite()) {
        let rank = models
            .iter()
            .position(|m| *m == p.model)
            .unwrap_or(usize::MAX);
        grouped
            .entry((rank, p.kind))
            .or_insert_with(|| Curve {
                model: &p.model,
                kind: p.kind,
                points: Vec::new(),
            })
            .points
            .push(p);
    }
    let mut out: Vec<Curve<'a>> = grouped.into_values().collect();
    for c in &mut out {
        c.points.sort_by_key(|p| p.offset);
    }
    // Model curves first (drawn under the baselines' dashes), then the baselines.
    out.sort_by_key(|c| c.kind);
    out
}

/// AUROC against target-window offset (the paper's Fig. 5): model curves solid, "repeat the
/// estimate at k" baselines dashed, δ dotted; offsets in samples below, seconds above.
pub(crate) fn auroc_offset(
    points: &[CurvePoint],
    rate_hz: f64,
    delta: Option<i32>,
    colors: &Colors<'_>,
) -> Result<Option<String>> {
    let curves = curves(points, colors.models);
    if curves.is_empty() {
        return Ok(None);
    }
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(ReportError::invalid(
            "rate_hz",
            format!("must be positive to convert offsets to seconds, got {rate_hz}"),
        ));
    }
    let Some((x_lo, x_hi)) = extent(
        curves
            .iter()
            .flat_map(|c| c.points.iter().map(|p| f64::from(p.offset)))
            .chain(delta.map(f64::from)),
    ) else {
        return Ok(None);
    };
    let y_values = curves.iter().flat_map(|c| {
        c.points.iter().flat_map(|p| {
            let band = c.kind == CurveKind::Model;
            [
                Some(p.auroc),
                p.ci_low.filter(|_| band),
                p.ci_high.filter(|_| band),
            ]
            .into_iter()
            .flatten()
        })
    });
    let (y_lo, y_hi) = extent(y_values).unwrap_or((0.5, 1.0));
    let y_dom = auroc_domain(y_lo, y_hi);

    let legend: Vec<LegendItem> = curves
        .iter()
        .map(|c| LegendItem {
            label: match c.kind {
                CurveKind::Model => c.model.to_owned(),
                CurveKind::Repeat => format!("{} (repeat estimate at k)", c.model),
            },
            swatch: Swatch::Line {
                color: colors.of(c.model).to_owned(),
                dash: (c.kind == CurveKind::Repeat).then_some(DASHED),
                width: 2.2,
                marker: false,
            },
        })
        .collect();
    let legend_h = legend_height(&legend, plot_width());
    let frame = Frame {
        left: LEFT,
        top: 14.0 + legend_h + 50.0,
        width: plot_width(),
        height: 330.0,
    };
    let height = frame.bottom() + 56.0;
    let mut svg = Svg::new("auroc-offset", height, "AUROC against target-window offset");
    svg.legend(&legend, LEFT, 10.0, plot_width());

    let x_dom = (x_lo, x_hi);
    let xs = frame.x_scale(x_dom);
    let ys = frame.y_scale(y_dom);
    let (xt, _) = ticks(x_lo, x_hi, 10);
    let x_ticks: Vec<_> = xt
        .iter()
        .map(|&v| crate::svg::Tick {
            value: v,
            label: int_label(v.round() as i64),
        })
        .collect();
    let (yt, yd) = ticks(y_dom.0, y_dom.1, 8);
    svg.x_axis(
        &frame,
        &xs,
        &x_ticks,
        "offset from k (samples)",
        false,
        true,
    );
    svg.y_axis(&frame, &ys, &labelled(&yt, yd), "AUROC (mean over users)");
    // Seconds on the top axis: ticks at nice seconds, placed at seconds × rate.
    let (st, sd) = ticks(x_lo / rate_hz, x_hi / rate_hz, 8);
    let s_ticks: Vec<_> = st
        .iter()
        .map(|&s| crate::svg::Tick {
            value: s * rate_hz,
            label: fixed_label(s, sd),
        })
        .collect();
    svg.x_axis(
        &frame,
        &xs,
        &s_ticks,
        &format!("offset from k (s, at {} Hz)", trim_rate(rate_hz)),
        true,
        false,
    );

    // The current time k.
    if xs.contains(0.0) {
        let x = xs.map(0.0);
        svg.line(
            (x, frame.top),
            (x, frame.bottom()),
            " data-role=\"k\" stroke=\"#999\" stroke-width=\"1\"",
        );
        svg.text(
            x + 4.0,
            frame.bottom() - 8.0,
            "start",
            " fill=\"#777\" font-style=\"italic\"",
            "k",
        );
    }

    // 95 % bands under the model curves.
    for c in curves.iter().filter(|c| c.kind == CurveKind::Model) {
        let band: Vec<_> = c
            .points
            .iter()
            .filter_map(|p| match (p.ci_low, p.ci_high) {
                (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() => {
                    Some((xs.map(f64::from(p.offset)), ys.map(lo), ys.map(hi)))
                }
                _ => None,
            })
            .collect();
        if band.len() >= 2 {
            let upper = band.iter().map(|&(x, _, hi)| Some((x, hi)));
            let mut d = polyline(upper);
            for &(x, lo, _) in band.iter().rev() {
                let _ = write!(d, "L{},{}", coord(x), coord(lo));
            }
            d.push('Z');
            svg.raw(&format!(
                "<path data-role=\"ci-band\" data-series=\"{}\" d=\"{d}\" fill=\"{}\" \
                 fill-opacity=\"0.13\" stroke=\"none\"/>",
                esc(c.model),
                colors.of(c.model)
            ));
        }
    }

    for c in &curves {
        let d = polyline(
            c.points
                .iter()
                .map(|p| Some((xs.map(f64::from(p.offset)), ys.map(p.auroc)))),
        );
        let dash = match c.kind {
            CurveKind::Model => String::new(),
            CurveKind::Repeat => format!(" stroke-dasharray=\"{DASHED}\""),
        };
        svg.raw(&format!(
            "<path data-series=\"{}\" data-kind=\"{}\" d=\"{d}\" fill=\"none\" stroke=\"{}\" \
             stroke-width=\"2.2\" stroke-linejoin=\"round\"{dash}/>",
            esc(c.model),
            c.kind.as_str(),
            colors.of(c.model)
        ));
        if c.points.len() == 1 {
            let p = c.points[0];
            svg.raw(&format!(
                "<circle data-series=\"{}\" data-kind=\"{}-point\" cx=\"{}\" cy=\"{}\" r=\"3.5\" fill=\"{}\"/>",
                esc(c.model),
                c.kind.as_str(),
                coord(xs.map(f64::from(p.offset))),
                coord(ys.map(p.auroc)),
                colors.of(c.model)
            ));
        }
    }

    if let Some(delta) = delta {
        let x = xs.map(f64::from(delta));
        svg.line(
            (x, frame.top),
            (x, frame.bottom()),
            &format!(
                " data-role=\"delta\" data-offset=\"{delta}\" stroke=\"#000\" stroke-width=\"1.6\" \
                 stroke-dasharray=\"{DOTTED}\""
            ),
        );
        let label = format!(
            "\u{3b4} = {} ({} s)",
            int_label(i64::from(delta)),
            fixed_label(f64::from(delta) / rate_hz, 2)
        );
        let anchor_right = x > frame.left + frame.width * 0.7;
        svg.text(
            if anchor_right { x - 6.0 } else { x + 6.0 },
            frame.top + 18.0,
            if anchor_right { "end" } else { "start" },
            " font-weight=\"600\"",
            &label,
        );
    }
    svg.frame(&frame);
    Ok(Some(svg.finish()))
}

/// A y domain for AUROC values: padded by 4 % of their span so that no mark sits on the frame,
/// widened to nice ticks, and not beyond 1 unless a value is.
fn auroc_domain(lo: f64, hi: f64) -> (f64, f64) {
    let pad = (hi - lo).max(0.01) * 0.04;
    let (d0, d1) = nice_domain(lo - pad, hi + pad, 6);
    (d0, if hi <= 1.0 { d1.min(1.0) } else { d1 })
}

fn trim_rate(rate_hz: f64) -> String {
    if (rate_hz - rate_hz.round()).abs() < 1e-9 {
        format!("{}", rate_hz.round() as i64)
    } else {
        fixed(rate_hz, 2)
    }
}

/// Colour of the ground truth in the timeline (orange, as in the paper).
const TRUTH: &str = "#ff7f0e";
/// Colour of the estimate and of the probabilities (blue, as in the paper).
const ESTIMATE: &str = "#0b2559";
const HEAT: &str = "#1f77b4";
/// Colours of the input signals.
const SIGNALS: [&str; 6] = [
    "#333333", "#8c8c8c", "#5b3a8c", "#2a7f62", "#a0522d", "#b03060",
];

fn check_len(what: &str, len: usize, expected: usize) -> Result<()> {
    if len == expected {
        Ok(())
    } else {
        Err(ReportError::invalid(
            format!("timeline.{what}"),
            format!("has {len} values, expected one per sample ({expected})"),
        ))
    }
}

/// One sequence's inference (the paper's Fig. 6): the input signals with the input window
/// shaded, and below, on one row per class, the target-window probabilities as a blue heat map
/// (darker is more probable), the ground truth and the estimate at k.
pub(crate) fn timeline(tl: &Timeline, classes: &[String]) -> Result<Option<String>> {
    let n = tl.t.len();
    if n == 0 {
        return Ok(None);
    }
    for s in &tl.signals {
        check_len(&format!("signals[{}].values", s.name), s.values.len(), n)?;
    }
    if !tl.labels.is_empty() {
        check_len("labels", tl.labels.len(), n)?;
    }
    if !tl.estimates.is_empty() {
        check_len("estimates", tl.estimates.len(), n)?;
    }
    if !tl.step_probs.is_empty() {
        check_len("step_probs", tl.step_probs.len(), n)?;
    }
    if tl.k >= n {
        return Err(ReportError::invalid(
            "timeline.k",
            format!("{} is not a sample index (the sequence has {n})", tl.k),
        ));
    }
    if let Some(w) = &tl.window_probs {
        check_len("window_probs.probs", w.probs.len(), w.offsets.len())?;
    }
    let n_classes = classes.len().max(1);
    let class_out_of_range = tl
        .labels
        .iter()
        .chain(&tl.estimates)
        .flatten()
        .find(|&&c| c >= n_classes);
    if let Some(c) = class_out_of_range {
        return Err(ReportError::invalid(
            "timeline",
            format!("class index {c} names no class ({n_classes} classes)"),
        ));
    }
    if tl.t.iter().any(|t| !t.is_finite()) {
        return Err(ReportError::invalid("timeline.t", "times must be finite"));
    }

    // Sample spacing: the median step (robust to a dropped sample).
    let mut steps: Vec<f64> = tl.t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let dt = steps.get(steps.len() / 2).copied().unwrap_or(0.01).abs();
    let dt = if dt > 0.0 { dt } else { 0.01 };
    let t_lo = tl.t.iter().copied().fold(f64::INFINITY, f64::min) - dt / 2.0;
    let t_hi = tl.t.iter().copied().fold(f64::NEG_INFINITY, f64::max) + dt / 2.0;

    let mut legend: Vec<LegendItem> = tl
        .signals
        .iter()
        .enumerate()
        .map(|(i, s)| LegendItem {
            label: s.name.clone(),
            swatch: Swatch::Line {
                color: SIGNALS[i % SIGNALS.len()].to_owned(),
                dash: None,
                width: 1.6,
                marker: false,
            },
        })
        .collect();
    legend.push(LegendItem {
        label: format!("input window (M+1 = {} samples)", tl.input_window),
        swatch: Swatch::Box {
            color: "#000".to_owned(),
            opacity: 0.1,
        },
    });
    if tl.labels.iter().any(Option::is_some) {
        legend.push(LegendItem {
            label: "ground truth".to_owned(),
            swatch: Swatch::Line {
                color: TRUTH.to_owned(),
                dash: None,
                width: 3.0,
                marker: false,
            },
        });
    }
    if tl.estimates.iter().any(Option::is_some) {
        legend.push(LegendItem {
            label: "estimate at k".to_owned(),
            swatch: Swatch::Line {
                color: ESTIMATE.to_owned(),
                dash: None,
                width: 2.0,
                marker: false,
            },
        });
    }
    let has_heat = tl.window_probs.is_some() || !tl.step_probs.is_empty();
    if has_heat {
        legend.push(LegendItem {
            label: if tl.window_probs.is_some() {
                "target-window probability at k (darker = higher)".to_owned()
            } else {
                "class probability (darker = higher)".to_owned()
            },
            swatch: Swatch::Box {
                color: HEAT.to_owned(),
                opacity: 0.7,
            },
        });
    }
    let legend_h = legend_height(&legend, plot_width());
    let top = Frame {
        left: LEFT,
        top: 12.0 + legend_h + 14.0,
        width: plot_width(),
        height: 200.0,
    };
    let bottom = Frame {
        left: LEFT,
        top: top.bottom() + 22.0,
        width: plot_width(),
        height: 46.0 * n_classes as f64,
    };
    let height = bottom.bottom() + 56.0;
    let mut svg = Svg::new("timeline", height, "Inference over one sequence");
    svg.legend(&legend, LEFT, 8.0, plot_width());

    let xs_top = top.x_scale((t_lo, t_hi));
    let (xt, xd) = ticks(t_lo, t_hi, 10);
    let x_ticks = labelled(&xt, xd);

    // Top panel: the signals.
    svg.raw("<g data-panel=\"signals\">");
    let y_ext =
        extent(tl.signals.iter().flat_map(|s| s.values.iter().copied())).unwrap_or((-1.0, 1.0));
    let y_dom = nice_domain(y_ext.0, y_ext.1, 6);
    let ys_top = top.y_scale(y_dom);
    let (yt, yd) = ticks(y_dom.0, y_dom.1, 6);
    let units: Vec<&str> = tl
        .signals
        .iter()
        .filter_map(|s| s.unit.as_deref())
        .collect();
    let unit = match units.first() {
        Some(u) if units.len() == tl.signals.len() && units.iter().all(|v| v == u) => {
            format!("signal ({u})")
        }
        _ => "signal".to_owned(),
    };
    // The x axis of the top panel shares its ticks with the bottom one but has no labels.
    let unlabelled: Vec<_> = x_ticks
        .iter()
        .map(|t| crate::svg::Tick {
            value: t.value,
            label: String::new(),
        })
        .collect();
    svg.x_axis(&top, &xs_top, &unlabelled, "", false, true);
    svg.y_axis(&top, &ys_top, &labelled(&yt, yd), &unit);
    let k_lo = tl.k.saturating_sub(tl.input_window.saturating_sub(1));
    let (w0, w1) = (tl.t[k_lo] - dt / 2.0, tl.t[tl.k] + dt / 2.0);
    svg.rect(
        xs_top.map(w0),
        top.top,
        xs_top.map(w1) - xs_top.map(w0),
        top.height,
        &format!(
            " data-role=\"input-window\" data-start=\"{k_lo}\" data-end=\"{}\" fill=\"#000\" fill-opacity=\"0.1\"",
            tl.k
        ),
    );
    let buckets = (plot_width() as usize).max(1);
    for (i, s) in tl.signals.iter().enumerate() {
        let pts: Vec<_> = decimate(&tl.t, &s.values, buckets)
            .into_iter()
            .map(|p| p.map(|(x, y)| (xs_top.map(x), ys_top.map(y))))
            .collect();
        svg.raw(&format!(
            "<path data-series=\"{}\" data-kind=\"signal\" d=\"{}\" fill=\"none\" stroke=\"{}\" \
             stroke-width=\"1.6\" stroke-linejoin=\"round\"/>",
            esc(&s.name),
            polyline(pts),
            SIGNALS[i % SIGNALS.len()]
        ));
    }
    let xk = xs_top.map(tl.t[tl.k]);
    svg.line(
        (xk, top.top),
        (xk, bottom.bottom()),
        " data-role=\"k\" stroke=\"#000\" stroke-width=\"1\" stroke-dasharray=\"4 3\"",
    );
    svg.text(
        xk + 4.0,
        top.top + 14.0,
        "start",
        " font-style=\"italic\"",
        "k",
    );
    svg.frame(&top);
    svg.raw("</g>");

    // Bottom panel: classes as rows, SA on top.
    svg.raw("<g data-panel=\"classes\">");
    let xs = bottom.x_scale((t_lo, t_hi));
    let row_h = bottom.height / n_classes as f64;
    let row_y = |c: usize| bottom.top + row_h * (c as f64 + 0.5);
    svg.x_axis(&bottom, &xs, &x_ticks, "time (s)", false, true);
    svg.raw("<g data-axis=\"classes\">");
    for (c, name) in classes.iter().enumerate() {
        svg.text(bottom.left - 8.0, row_y(c) + 4.5, "end", "", name);
        if c > 0 {
            let y = bottom.top + row_h * c as f64;
            svg.line((bottom.left, y), (bottom.right(), y), " stroke=\"#e3e3e3\"");
        }
    }
    svg.raw("</g>");

    // Heat map: per-step rows first (whole sequence), then the window at k on top.
    if !tl.step_probs.is_empty() {
        svg.raw("<g data-role=\"heat\" data-heat=\"steps\">");
        for c in 0..n_classes {
            heat_row(
                &mut svg,
                (0..n).map(|i| (i, tl.step_probs[i].get(c).copied())),
                &tl.t,
                dt,
                &xs,
                (bottom.top + row_h * c as f64, row_h),
            );
        }
        svg.raw("</g>");
    }
    if let Some(w) = &tl.window_probs {
        svg.raw("<g data-role=\"heat\" data-heat=\"window\">");
        let index = |o: i32| {
            let i = tl.k as i64 + i64::from(o);
            (0..n as i64).contains(&i).then_some(i as usize)
        };
        let mut rows: Vec<(usize, &Vec<f64>)> = w
            .offsets
            .iter()
            .zip(&w.probs)
            .filter_map(|(&o, p)| index(o).map(|i| (i, p)))
            .collect();
        rows.sort_by_key(|(i, _)| *i);
        for c in 0..n_classes {
            heat_row(
                &mut svg,
                rows.iter().map(|(i, p)| (*i, p.get(c).copied())),
                &tl.t,
                dt,
                &xs,
                (bottom.top + row_h * c as f64, row_h),
            );
        }
        svg.raw("</g>");
        if let (Some(lo), Some(hi)) = (
            w.offsets.iter().filter_map(|&o| index(o)).min(),
            w.offsets.iter().filter_map(|&o| index(o)).max(),
        ) {
            let (x0, x1) = (xs.map(tl.t[lo] - dt / 2.0), xs.map(tl.t[hi] + dt / 2.0));
            svg.rect(
                x0,
                bottom.top,
                x1 - x0,
                bottom.height,
                " data-role=\"target-window\" fill=\"none\" stroke=\"#1f77b4\" stroke-width=\"1.2\" stroke-dasharray=\"4 3\"",
            );
        }
    }
    // The truth a little below each row's centre and the estimate a little above, so that both
    // stay visible where they agree; a white halo keeps them readable over the heat map.
    let halo = "fill=\"none\" stroke=\"#fff\" stroke-width=\"5.5\" stroke-linejoin=\"round\" stroke-opacity=\"0.9\"";
    if tl.labels.iter().any(Option::is_some) {
        let d = step_path(&tl.labels, &tl.t, dt, &xs, &|c| row_y(c) + 4.0);
        svg.raw(&format!("<path data-role=\"halo\" d=\"{d}\" {halo}/>"));
        svg.raw(&format!(
            "<path data-series=\"truth\" data-kind=\"truth\" d=\"{d}\" fill=\"none\" stroke=\"{TRUTH}\" \
             stroke-width=\"3\" stroke-linejoin=\"round\"/>"
        ));
    }
    if tl.estimates.iter().any(Option::is_some) {
        let d = step_path(&tl.estimates, &tl.t, dt, &xs, &|c| row_y(c) - 4.0);
        svg.raw(&format!("<path data-role=\"halo\" d=\"{d}\" {halo}/>"));
        svg.raw(&format!(
            "<path data-series=\"estimate\" data-kind=\"estimate\" d=\"{d}\" fill=\"none\" \
             stroke=\"{ESTIMATE}\" stroke-width=\"2.2\" stroke-linejoin=\"round\"/>"
        ));
    }
    svg.frame(&bottom);
    svg.raw("</g>");
    Ok(Some(svg.finish()))
}

/// One class row of a heat map: runs of samples whose probability rounds to the same shade are
/// merged into one rectangle.
fn heat_row(
    svg: &mut Svg,
    cells: impl Iterator<Item = (usize, Option<f64>)>,
    t: &[f64],
    dt: f64,
    xs: &crate::svg::Scale,
    (y, h): (f64, f64),
) {
    const LEVELS: f64 = 20.0;
    let mut run: Option<(usize, usize, u32)> = None;
    let flush = |svg: &mut Svg, run: Option<(usize, usize, u32)>| {
        if let Some((a, b, level)) = run.filter(|r| r.2 > 0) {
            let (x0, x1) = (xs.map(t[a] - dt / 2.0), xs.map(t[b] + dt / 2.0));
            svg.rect(
                x0,
                y,
                x1 - x0,
                h,
                &format!(
                    " fill=\"{HEAT}\" fill-opacity=\"{:.2}\"",
                    f64::from(level) / LEVELS * 0.9
                ),
            );
        }
    };
    for (i, p) in cells {
        let level = p
            .filter(|p| p.is_finite())
            .map(|p| (p.clamp(0.0, 1.0) * LEVELS).round() as u32);
        match (run, level) {
            (Some((a, b, l)), Some(level)) if l == level && b + 1 == i => {
                run = Some((a, i, l));
            }
            (_, Some(level)) => {
                flush(svg, run);
                run = Some((i, i, level));
            }
            (_, None) => {
                flush(svg, run);
                run = None;
            }
        }
    }
    flush(svg, run);
}

/// A step line through a class sequence (one row per class), broken where there is no class.
fn step_path(
    classes: &[Option<usize>],
    t: &[f64],
    dt: f64,
    xs: &crate::svg::Scale,
    row_y: &dyn Fn(usize) -> f64,
) -> String {
    let mut d = String::new();
    let mut prev: Option<usize> = None;
    for (i, c) in classes.iter().enumerate() {
        match (prev, *c) {
            (None, Some(c)) => {
                let _ = write!(
                    d,
                    "M{},{}H{}",
                    coord(xs.map(t[i] - dt / 2.0)),
                    coord(row_y(c)),
                    coord(xs.map(t[i] + dt / 2.0))
                );
            }
            (Some(p), Some(c)) => {
                if p != c {
                    let _ = write!(d, "V{}", coord(row_y(c)));
                }
                let _ = write!(d, "H{}", coord(xs.map(t[i] + dt / 2.0)));
            }
            (_, None) => {}
        }
        prev = *c;
    }
    d
}

/// Colour of an arm of the self-labelling protocol (the paper: ground truth orange, self-label
/// blue).
fn arm_color(arm: &str, index: usize) -> &'static str {
    match arm {
        "ground-truth" => "#ff7f0e",
        "self-label" => "#1f77b4",
        "thresholded" => "#2ca02c",
        _ => color(index + 3),
    }
}

/// The self-labelling days (the paper's Fig. 7): per series (arm, or model and arm), the mean
/// over new users per day with its 95 % error bar, and every run as a faint dot behind it;
/// series side by side within a day.
///
/// An AUROC lies in [0, 1], but a t-interval over few users need not: such a bar is drawn clipped
/// at the bound, without the cap on the clipped side and with `data-clipped` saying which, and the
/// table beside the plot lists the interval as computed.
pub(crate) fn days(points: &[DayPoint]) -> Option<String> {
    let mut series: Vec<(&str, &str)> = Vec::new();
    for p in points.iter().filter(|p| p.mean.is_finite()) {
        if !series.iter().any(|(s, _)| *s == p.series) {
            series.push((&p.series, &p.arm));
        }
    }
    if series.is_empty() {
        return None;
    }
    let clamp = |v: f64| v.clamp(0.0, 1.0);
    let (d_lo, d_hi) = extent(points.iter().map(|p| p.day as f64))?;
    let (y_lo, y_hi) = extent(
        points
            .iter()
            .filter(|p| p.mean.is_finite())
            .flat_map(|p| {
                let ci = p.ci.map(|(lo, hi)| [clamp(lo), clamp(hi)]);
                std::iter::once(p.mean)
                    .chain(ci.into_iter().flatten())
                    .chain(p.runs.iter().copied())
            })
            .filter(|v| v.is_finite()),
    )?;
    let y_dom = auroc_domain(y_lo, y_hi);
    let legend: Vec<LegendItem> = series
        .iter()
        .enumerate()
        .map(|(i, (name, arm))| LegendItem {
            label: (*name).to_owned(),
            swatch: Swatch::Line {
                color: arm_color(arm, i).to_owned(),
                dash: None,
                width: 2.2,
                marker: true,
            },
        })
        .collect();
    let legend_h = legend_height(&legend, plot_width());
    let frame = Frame {
        left: LEFT,
        top: 12.0 + legend_h + 14.0,
        width: plot_width(),
        height: 300.0,
    };
    let mut svg = Svg::new(
        "days",
        frame.bottom() + 56.0,
        "AUROC per self-labelling day",
    );
    svg.legend(&legend, LEFT, 8.0, plot_width());
    let xs = frame.x_scale((d_lo - 0.5, d_hi + 0.5));
    let ys = frame.y_scale(y_dom);
    let step = crate::svg::nice_step(d_hi - d_lo + 1.0, 8).max(1.0);
    let (xt, _) = ticks_with_step(d_lo, d_hi, step);
    let x_ticks: Vec<_> = xt
        .iter()
        .map(|&v| crate::svg::Tick {
            value: v,
            label: int_label(v.round() as i64),
        })
        .collect();
    let (yt, yd) = ticks(y_dom.0, y_dom.1, 8);
    svg.x_axis(&frame, &xs, &x_ticks, "day", false, false);
    svg.y_axis(
        &frame,
        &ys,
        &labelled(&yt, yd),
        "AUROC (mean over users, 95 % CI)",
    );
    // Side-by-side offsets within a day, in day units.
    let spread = 0.22_f64.min(0.6 / series.len() as f64);
    for (i, (name, arm)) in series.iter().enumerate() {
        let jitter = (i as f64 - (series.len() as f64 - 1.0) / 2.0) * spread;
        let c = arm_color(arm, i);
        let mut pts: Vec<&DayPoint> = points
            .iter()
            .filter(|p| p.series == *name && p.mean.is_finite())
            .collect();
        pts.sort_by_key(|p| p.day);
        let x = |p: &DayPoint| xs.map(p.day as f64 + jitter);
        svg.raw(&format!("<g data-arm=\"{}\">", esc(name)));
        // The single runs first, so that the mean and its bar are drawn over them.
        for p in &pts {
            for v in p.runs.iter().filter(|v| v.is_finite()) {
                svg.raw(&format!(
                    "<circle data-role=\"run\" data-series=\"{}\" data-day=\"{}\" cx=\"{}\" cy=\"{}\" r=\"2.2\" \
                     fill=\"{c}\" fill-opacity=\"0.35\"/>",
                    esc(name),
                    p.day,
                    coord(x(p) + 9.0),
                    coord(ys.map(*v)),
                ));
            }
        }
        let d = polyline(pts.iter().map(|p| Some((x(p), ys.map(p.mean)))));
        svg.raw(&format!(
            "<path data-series=\"{}\" data-kind=\"arm\" d=\"{d}\" fill=\"none\" stroke=\"{c}\" \
             stroke-width=\"2.2\"/>",
            esc(name)
        ));
        for p in &pts {
            let px = x(p);
            if let Some((lo, hi)) = p.ci
                && lo.is_finite()
                && hi.is_finite()
            {
                let (y0, y1) = (ys.map(clamp(lo)), ys.map(clamp(hi)));
                let (a, b) = (coord(px - 6.0), coord(px + 6.0));
                // A cap marks an end of the interval; a clipped end has none.
                let cap = |y: f64, clipped: bool| {
                    if clipped {
                        String::new()
                    } else {
                        format!("M{a},{}H{b}", coord(y))
                    }
                };
                let clipped = match (lo < 0.0, hi > 1.0) {
                    (true, true) => " data-clipped=\"both\"",
                    (true, false) => " data-clipped=\"low\"",
                    (false, true) => " data-clipped=\"high\"",
                    (false, false) => "",
                };
                svg.raw(&format!(
                    "<path data-role=\"ci\" data-series=\"{}\" data-day=\"{}\"{clipped} d=\"M{x},{y0}V{y1}{c0}{c1}\" \
                     stroke=\"{c}\" stroke-width=\"1.6\" fill=\"none\"/>",
                    esc(name),
                    p.day,
                    x = coord(px),
                    y0 = coord(y0),
                    y1 = coord(y1),
                    c0 = cap(y0, lo < 0.0),
                    c1 = cap(y1, hi > 1.0),
                ));
            }
            svg.raw(&format!(
                "<circle data-series=\"{}\" data-day=\"{}\" cx=\"{}\" cy=\"{}\" r=\"4.5\" fill=\"{c}\">\
                 <title>{}, day {}: {} (mean over {} user(s), {} run(s))</title></circle>",
                esc(name),
                p.day,
                coord(px),
                coord(ys.map(p.mean)),
                esc(name),
                p.day,
                fixed(p.mean, 3),
                p.n_users,
                p.runs.len()
            ));
        }
        svg.raw("</g>");
    }
    svg.frame(&frame);
    Some(svg.finish())
}

/// Training curves: per model, the mean training loss per epoch (solid) and validation loss
/// (dashed) over its runs, with each run faintly behind.
pub(crate) fn train_curves(points: &[TrainPoint], colors: &Colors<'_>) -> Option<String> {
    // model -> run -> points
    let mut by_model: Vec<(&str, BTreeMap<&str, Vec<&TrainPoint>>)> = Vec::new();
    for p in points.iter().filter(|p| p.train_loss.is_finite()) {
        let slot = match by_model.iter().position(|(m, _)| *m == p.model) {
            Some(i) => i,
            None => {
                by_model.push((&p.model, BTreeMap::new()));
                by_model.len() - 1
            }
        };
        by_model[slot].1.entry(&p.run_id).or_default().push(p);
    }
    if by_model.is_empty() {
        return None;
    }
    by_model.sort_by_key(|(m, _)| {
        colors
            .models
            .iter()
            .position(|x| x == m)
            .unwrap_or(usize::MAX)
    });
    for (_, runs) in &mut by_model {
        for pts in runs.values_mut() {
            pts.sort_by_key(|p| p.epoch);
        }
    }
    let has_val = points
        .iter()
        .any(|p| p.val_loss.is_some_and(f64::is_finite));
    let (e_lo, e_hi) = extent(points.iter().map(|p| f64::from(p.epoch)))?;
    let (_, l_hi) = extent(
        points
            .iter()
            .flat_map(|p| [Some(p.train_loss), p.val_loss])
            .flatten(),
    )?;
    let y_dom = nice_domain(0.0, l_hi.max(1e-6), 6);
    let mut legend = Vec::new();
    for (model, _) in &by_model {
        legend.push(LegendItem {
            label: format!("{model} train"),
            swatch: Swatch::Line {
                color: colors.of(model).to_owned(),
                dash: None,
                width: 2.2,
                marker: false,
            },
        });
        if has_val {
            legend.push(LegendItem {
                label: format!("{model} validation"),
                swatch: Swatch::Line {
                    color: colors.of(model).to_owned(),
                    dash: Some(DASHED),
                    width: 2.2,
                    marker: false,
                },
            });
        }
    }
    let legend_h = legend_height(&legend, plot_width());
    let frame = Frame {
        left: LEFT,
        top: 12.0 + legend_h + 14.0,
        width: plot_width(),
        height: 280.0,
    };
    let mut svg = Svg::new("train-curves", frame.bottom() + 56.0, "Loss per epoch");
    svg.legend(&legend, LEFT, 8.0, plot_width());
    let xs = frame.x_scale((e_lo, e_hi.max(e_lo + 1.0)));
    let ys = frame.y_scale(y_dom);
    let step = crate::svg::nice_step(e_hi - e_lo, 10).max(1.0);
    let (xt, _) = ticks_with_step(e_lo, e_hi, step);
    let (yt, yd) = ticks(y_dom.0, y_dom.1, 6);
    svg.x_axis(&frame, &xs, &labelled(&xt, 0), "epoch", false, true);
    svg.y_axis(&frame, &ys, &labelled(&yt, yd), "loss (cross-entropy)");
    for (model, runs) in &by_model {
        let c = colors.of(model);
        let m = esc(model);
        svg.raw(&format!("<g data-model=\"{m}\">"));
        if runs.len() > 1 {
            for (run, pts) in runs {
                let train = polyline(
                    pts.iter()
                        .map(|p| Some((xs.map(f64::from(p.epoch)), ys.map(p.train_loss)))),
                );
                svg.raw(&format!(
                    "<path data-series=\"{m}\" data-kind=\"train-run\" data-run=\"{}\" d=\"{train}\" \
                     fill=\"none\" stroke=\"{c}\" stroke-opacity=\"0.22\" stroke-width=\"1\"/>",
                    esc(run)
                ));
                let val = polyline(
                    pts.iter()
                        .map(|p| p.val_loss.map(|v| (xs.map(f64::from(p.epoch)), ys.map(v)))),
                );
                if !val.is_empty() {
                    svg.raw(&format!(
                        "<path data-series=\"{m}\" data-kind=\"val-run\" data-run=\"{}\" d=\"{val}\" \
                         fill=\"none\" stroke=\"{c}\" stroke-opacity=\"0.22\" stroke-width=\"1\" \
                         stroke-dasharray=\"{DASHED}\"/>",
                        esc(run)
                    ));
                }
            }
        }
        let mean = |val: bool| -> Vec<Option<(f64, f64)>> {
            let mut sums: BTreeMap<u32, (f64, usize)> = BTreeMap::new();
            for pts in runs.values() {
                for p in pts {
                    let v = if val { p.val_loss } else { Some(p.train_loss) };
                    if let Some(v) = v.filter(|v| v.is_finite()) {
                        let e = sums.entry(p.epoch).or_insert((0.0, 0));
                        e.0 += v;
                        e.1 += 1;
                    }
                }
            }
            sums.into_iter()
                .map(|(e, (s, k))| Some((xs.map(f64::from(e)), ys.map(s / k as f64))))
                .collect()
        };
        svg.raw(&format!(
            "<path data-series=\"{m}\" data-kind=\"train\" d=\"{}\" fill=\"none\" stroke=\"{c}\" \
             stroke-width=\"2.4\"/>",
            polyline(mean(false))
        ));
        let val = polyline(mean(true));
        if !val.is_empty() {
            svg.raw(&format!(
                "<path data-series=\"{m}\" data-kind=\"val\" d=\"{val}\" fill=\"none\" stroke=\"{c}\" \
                 stroke-width=\"2.4\" stroke-dasharray=\"{DASHED}\"/>"
            ));
        }
        svg.raw("</g>");
    }
    svg.frame(&frame);
    Some(svg.finish())
}

/// One panel of the suit plot: which value of a row it shows, where and how.
struct SuitPanel {
    name: &'static str,
    frame: Frame,
    y_dom: (f64, f64),
    title: &'static str,
    get: fn(&SuitUserRow) -> Option<f64>,
    unit: &'static str,
    decimals: usize,
}

/// The suit pipeline per held-out user: step accuracy (top) and median switch latency (bottom),
/// one dot per model and user, models side by side within a user, each model's mean over users
/// dashed; latency 0 (the step's T2 at the first sample of the new mode) drawn solid.
pub(crate) fn suit(rows: &[SuitUserRow], colors: &Colors<'_>) -> Option<String> {
    let finite = |v: Option<f64>| v.filter(|v| v.is_finite());
    let mut users: Vec<&str> = Vec::new();
    let mut models: Vec<&str> = Vec::new();
    for r in rows {
        if !users.contains(&r.user.as_str()) {
            users.push(&r.user);
        }
        if !models.contains(&r.model.as_str()) {
            models.push(&r.model);
        }
    }
    models.sort_by_key(|m| {
        colors
            .models
            .iter()
            .position(|x| x == m)
            .unwrap_or(usize::MAX)
    });
    let (a_lo, a_hi) = extent(rows.iter().filter_map(|r| finite(r.accuracy))).or_else(|| {
        extent(rows.iter().filter_map(|r| finite(r.latency_median_s))).map(|_| (0.5, 1.0))
    })?;
    let l_ext = extent(rows.iter().filter_map(|r| finite(r.latency_median_s)));

    let mut legend: Vec<LegendItem> = models
        .iter()
        .map(|m| LegendItem {
            label: (*m).to_owned(),
            swatch: Swatch::Line {
                color: colors.of(m).to_owned(),
                dash: None,
                width: 0.0,
                marker: true,
            },
        })
        .collect();
    legend.push(LegendItem {
        label: "mean over users".to_owned(),
        swatch: Swatch::Line {
            color: "#555".to_owned(),
            dash: Some(DASHED),
            width: 1.6,
            marker: false,
        },
    });
    let legend_h = legend_height(&legend, plot_width());
    let top = Frame {
        left: LEFT,
        top: 12.0 + legend_h + 14.0,
        width: plot_width(),
        height: 210.0,
    };
    let bottom = Frame {
        left: LEFT,
        top: top.bottom() + 44.0,
        width: plot_width(),
        height: 210.0,
    };
    let height = bottom.bottom() + 56.0;
    let mut svg = Svg::new(
        "suit",
        height,
        "Suit pipeline per user: step accuracy and median switch latency",
    );
    svg.legend(&legend, LEFT, 8.0, plot_width());

    let n = users.len();
    let xs = top.x_scale((-0.5, n as f64 - 0.5));
    // Label every user that fits; thin the labels out when they would overlap.
    let slot = plot_width() / n.max(1) as f64;
    let widest = users
        .iter()
        .map(|u| text_width(u, crate::svg::FONT))
        .fold(0.0, f64::max);
    let every = ((widest + 8.0) / slot).ceil().max(1.0) as usize;
    let x_ticks: Vec<crate::svg::Tick> = users
        .iter()
        .enumerate()
        .filter(|(i, _)| i % every == 0)
        .map(|(i, u)| crate::svg::Tick {
            value: i as f64,
            label: (*u).to_owned(),
        })
        .collect();
    let spread = 0.22_f64.min(0.6 / models.len() as f64);
    let jitter = |k: usize| (k as f64 - (models.len() as f64 - 1.0) / 2.0) * spread;
    let user_x = |u: &str| users.iter().position(|x| *x == u).unwrap_or(0) as f64;

    let panels = [
        SuitPanel {
            name: "accuracy",
            frame: top,
            y_dom: auroc_domain(a_lo, a_hi),
            title: "step accuracy",
            get: |r| r.accuracy,
            unit: "",
            decimals: 3,
        },
        SuitPanel {
            name: "latency",
            frame: bottom,
            y_dom: {
                let (lo, hi) = l_ext.unwrap_or((0.0, 1.0));
                let (lo, hi) = (lo.min(0.0), hi.max(0.0));
                let pad = (hi - lo).max(0.1) * 0.05;
                nice_domain(lo - pad, hi + pad, 6)
            },
            title: "median switch latency (s)",
            get: |r| r.latency_median_s,
            unit: " s",
            decimals: 2,
        },
    ];
    for SuitPanel {
        name,
        frame,
        y_dom,
        title,
        get,
        unit,
        decimals,
    } in panels
    {
        svg.raw(&format!("<g data-panel=\"{name}\">"));
        let ys = frame.y_scale(y_dom);
        let (yt, yd) = ticks(y_dom.0, y_dom.1, 6);
        svg.x_axis(
            &frame,
            &xs,
            &x_ticks,
            if name == "latency" {
                "held-out user"
            } else {
                ""
            },
            false,
            false,
        );
        svg.y_axis(&frame, &ys, &labelled(&yt, yd), title);
        // Light bands separate the users.
        for i in (1..n).step_by(2) {
            let (x0, x1) = (xs.map(i as f64 - 0.5), xs.map(i as f64 + 0.5));
            svg.rect(
                x0,
                frame.top,
                x1 - x0,
                frame.height,
                " fill=\"#000\" fill-opacity=\"0.03\"",
            );
        }
        if name == "latency" && ys.contains(0.0) {
            let y = ys.map(0.0);
            svg.line(
                (frame.left, y),
                (frame.right(), y),
                " data-role=\"zero\" stroke=\"#999\" stroke-width=\"1.2\"",
            );
        }
        for (k, m) in models.iter().enumerate() {
            let c = colors.of(m);
            let em = esc(m);
            let values: Vec<(&SuitUserRow, f64)> = rows
                .iter()
                .filter(|r| r.model == *m)
                .filter_map(|r| Some((r, finite(get(r))?)))
                .collect();
            if values.is_empty() {
                continue;
            }
            let mean = values.iter().map(|(_, v)| v).sum::<f64>() / values.len() as f64;
            let y = ys.map(mean);
            svg.raw(&format!(
                "<path data-series=\"{em}\" data-kind=\"{name}-mean\" d=\"M{},{}H{}\" fill=\"none\" \
                 stroke=\"{c}\" stroke-width=\"1.6\" stroke-dasharray=\"{DASHED}\" stroke-opacity=\"0.8\"/>",
                coord(frame.left),
                coord(y),
                coord(frame.right())
            ));
            for (r, v) in values {
                svg.raw(&format!(
                    "<circle data-series=\"{em}\" data-kind=\"{name}\" data-user=\"{}\" data-value=\"{v}\" \
                     cx=\"{}\" cy=\"{}\" r=\"4.5\" fill=\"{c}\"><title>{em}, user {}: {name} {}{unit}</title></circle>",
                    esc(&r.user),
                    coord(xs.map(user_x(&r.user) + jitter(k))),
                    coord(ys.map(v)),
                    esc(&r.user),
                    fixed_label(v, decimals),
                ));
            }
        }
        svg.frame(&frame);
        svg.raw("</g>");
    }
    Some(svg.finish())
}
