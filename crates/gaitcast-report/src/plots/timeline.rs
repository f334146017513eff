//! One sequence's inference (the paper's Fig. 6): input signals, probabilities as a heat map,
//! ground truth and estimate.

use std::fmt::Write as _;

use super::{LEFT, frame_at, plot_width};
use crate::error::{ReportError, Result};
use crate::format::{coord, esc};
use crate::input::Timeline;
use crate::svg::{
    Frame, LegendItem, Scale, Svg, Swatch, Tick, decimate, extent, labelled, legend_height,
    nice_domain, polyline, ticks,
};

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
    if tl.t.is_empty() {
        return Ok(None);
    }
    validate(tl, classes)?;
    let span = Span::of(&tl.t);
    let n_classes = classes.len().max(1);

    let legend = legend(tl);
    let legend_h = legend_height(&legend, plot_width());
    let top = frame_at(12.0 + legend_h + 14.0, 200.0);
    let bottom = frame_at(top.bottom() + 22.0, 46.0 * n_classes as f64);
    let height = bottom.bottom() + 56.0;
    let mut svg = Svg::new("timeline", height, "Inference over one sequence");
    svg.legend(&legend, LEFT, 8.0, plot_width());

    let (xt, xd) = ticks(span.lo, span.hi, 10);
    let x_ticks = labelled(&xt, xd);
    signals_panel(&mut svg, tl, span, &top, bottom.bottom(), &x_ticks);
    classes_panel(
        &mut svg,
        tl,
        classes,
        span,
        Rows {
            frame: bottom,
            n: n_classes,
        },
        &x_ticks,
    );
    Ok(Some(svg.finish()))
}

/// Refuses a timeline whose series do not have one value per sample, whose k is not a sample,
/// whose classes name no class or whose times are not finite.
fn validate(tl: &Timeline, classes: &[String]) -> Result<()> {
    let n = tl.t.len();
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
    Ok(())
}

/// The time axis of a sequence: the sample spacing and the span the samples' cells cover.
#[derive(Clone, Copy)]
struct Span {
    dt: f64,
    lo: f64,
    hi: f64,
}

impl Span {
    /// The sample spacing is the median step (robust to a dropped sample); each sample's cell
    /// reaches half a step either side.
    fn of(t: &[f64]) -> Self {
        let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
        steps.sort_by(f64::total_cmp);
        let dt = steps.get(steps.len() / 2).copied().unwrap_or(0.01).abs();
        let dt = if dt > 0.0 { dt } else { 0.01 };
        let lo = t.iter().copied().fold(f64::INFINITY, f64::min) - dt / 2.0;
        let hi = t.iter().copied().fold(f64::NEG_INFINITY, f64::max) + dt / 2.0;
        Self { dt, lo, hi }
    }
}

/// The class panel's geometry: one row per class, SA on top.
#[derive(Clone, Copy)]
struct Rows {
    frame: Frame,
    n: usize,
}

impl Rows {
    fn height(&self) -> f64 {
        self.frame.height / self.n as f64
    }
    /// The top edge of class `c`'s row.
    fn top(&self, c: usize) -> f64 {
        self.frame.top + self.height() * c as f64
    }
    /// The centre line of class `c`'s row.
    fn centre(&self, c: usize) -> f64 {
        self.frame.top + self.height() * (c as f64 + 0.5)
    }
}

/// A line swatch of `color`, solid, without a marker.
fn line_swatch(color: &str, width: f64) -> Swatch {
    Swatch::Line {
        color: color.to_owned(),
        dash: None,
        width,
        marker: false,
    }
}

/// The legend: each signal, the input window, and what of truth, estimate and heat map is drawn.
fn legend(tl: &Timeline) -> Vec<LegendItem> {
    let mut legend: Vec<LegendItem> = tl
        .signals
        .iter()
        .enumerate()
        .map(|(i, s)| LegendItem {
            label: s.name.clone(),
            swatch: line_swatch(SIGNALS[i % SIGNALS.len()], 1.6),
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
            swatch: line_swatch(TRUTH, 3.0),
        });
    }
    if tl.estimates.iter().any(Option::is_some) {
        legend.push(LegendItem {
            label: "estimate at k".to_owned(),
            swatch: line_swatch(ESTIMATE, 2.0),
        });
    }
    if tl.window_probs.is_some() || !tl.step_probs.is_empty() {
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
    legend
}

/// The top panel: the signals over time, the input window shaded, and k marked down through
/// the class panel to `k_bottom`.
fn signals_panel(
    svg: &mut Svg,
    tl: &Timeline,
    span: Span,
    top: &Frame,
    k_bottom: f64,
    x_ticks: &[Tick],
) {
    svg.raw("<g data-panel=\"signals\">");
    let xs = top.x_scale((span.lo, span.hi));
    let y_ext =
        extent(tl.signals.iter().flat_map(|s| s.values.iter().copied())).unwrap_or((-1.0, 1.0));
    let y_dom = nice_domain(y_ext.0, y_ext.1, 6);
    let ys = top.y_scale(y_dom);
    let (yt, yd) = ticks(y_dom.0, y_dom.1, 6);
    // The x axis of the top panel shares its ticks with the bottom one but has no labels.
    let unlabelled: Vec<_> = x_ticks
        .iter()
        .map(|t| Tick {
            value: t.value,
            label: String::new(),
        })
        .collect();
    svg.x_axis(top, &xs, &unlabelled, "", false, true);
    svg.y_axis(top, &ys, &labelled(&yt, yd), &signal_title(tl));
    let k_lo = tl.k.saturating_sub(tl.input_window.saturating_sub(1));
    let (w0, w1) = (tl.t[k_lo] - span.dt / 2.0, tl.t[tl.k] + span.dt / 2.0);
    svg.rect(
        xs.map(w0),
        top.top,
        xs.map(w1) - xs.map(w0),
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
            .map(|p| p.map(|(x, y)| (xs.map(x), ys.map(y))))
            .collect();
        svg.raw(&format!(
            "<path data-series=\"{}\" data-kind=\"signal\" d=\"{}\" fill=\"none\" stroke=\"{}\" \
             stroke-width=\"1.6\" stroke-linejoin=\"round\"/>",
            esc(&s.name),
            polyline(pts),
            SIGNALS[i % SIGNALS.len()]
        ));
    }
    let xk = xs.map(tl.t[tl.k]);
    svg.line(
        (xk, top.top),
        (xk, k_bottom),
        " data-role=\"k\" stroke=\"#000\" stroke-width=\"1\" stroke-dasharray=\"4 3\"",
    );
    svg.text(
        xk + 4.0,
        top.top + 14.0,
        "start",
        " font-style=\"italic\"",
        "k",
    );
    svg.frame(top);
    svg.raw("</g>");
}

/// The signal axis' title: with the unit where every signal has the same one.
fn signal_title(tl: &Timeline) -> String {
    let units: Vec<&str> = tl
        .signals
        .iter()
        .filter_map(|s| s.unit.as_deref())
        .collect();
    match units.first() {
        Some(u) if units.len() == tl.signals.len() && units.iter().all(|v| v == u) => {
            format!("signal ({u})")
        }
        _ => "signal".to_owned(),
    }
}

/// The bottom panel: classes as rows, the heat maps, then the truth and the estimate.
fn classes_panel(
    svg: &mut Svg,
    tl: &Timeline,
    classes: &[String],
    span: Span,
    rows: Rows,
    x_ticks: &[Tick],
) {
    let bottom = rows.frame;
    svg.raw("<g data-panel=\"classes\">");
    let xs = bottom.x_scale((span.lo, span.hi));
    svg.x_axis(&bottom, &xs, x_ticks, "time (s)", false, true);
    svg.raw("<g data-axis=\"classes\">");
    for (c, name) in classes.iter().enumerate() {
        svg.text(bottom.left - 8.0, rows.centre(c) + 4.5, "end", "", name);
        if c > 0 {
            let y = rows.top(c);
            svg.line((bottom.left, y), (bottom.right(), y), " stroke=\"#e3e3e3\"");
        }
    }
    svg.raw("</g>");
    // Heat map: per-step rows first (whole sequence), then the window at k on top.
    step_heat(svg, tl, span, &xs, rows);
    window_heat(svg, tl, span, &xs, rows);
    class_lines(svg, tl, span, &xs, rows);
    svg.frame(&bottom);
    svg.raw("</g>");
}

/// The per-step probabilities over the whole sequence, one heat row per class.
fn step_heat(svg: &mut Svg, tl: &Timeline, span: Span, xs: &Scale, rows: Rows) {
    if tl.step_probs.is_empty() {
        return;
    }
    svg.raw("<g data-role=\"heat\" data-heat=\"steps\">");
    for c in 0..rows.n {
        heat_row(
            svg,
            (0..tl.t.len()).map(|i| (i, tl.step_probs[i].get(c).copied())),
            &tl.t,
            span.dt,
            xs,
            (rows.top(c), rows.height()),
        );
    }
    svg.raw("</g>");
}

/// The target-window probabilities at k, one heat row per class, with the window outlined.
fn window_heat(svg: &mut Svg, tl: &Timeline, span: Span, xs: &Scale, rows: Rows) {
    let Some(w) = &tl.window_probs else {
        return;
    };
    let n = tl.t.len();
    let dt = span.dt;
    svg.raw("<g data-role=\"heat\" data-heat=\"window\">");
    let index = |o: i32| {
        let i = tl.k as i64 + i64::from(o);
        (0..n as i64).contains(&i).then_some(i as usize)
    };
    let mut cells: Vec<(usize, &Vec<f64>)> = w
        .offsets
        .iter()
        .zip(&w.probs)
        .filter_map(|(&o, p)| index(o).map(|i| (i, p)))
        .collect();
    cells.sort_by_key(|(i, _)| *i);
    for c in 0..rows.n {
        heat_row(
            svg,
            cells.iter().map(|(i, p)| (*i, p.get(c).copied())),
            &tl.t,
            dt,
            xs,
            (rows.top(c), rows.height()),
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
            rows.frame.top,
            x1 - x0,
            rows.frame.height,
            " data-role=\"target-window\" fill=\"none\" stroke=\"#1f77b4\" stroke-width=\"1.2\" stroke-dasharray=\"4 3\"",
        );
    }
}

/// The truth a little below each row's centre and the estimate a little above, so that both
/// stay visible where they agree; a white halo keeps them readable over the heat map.
fn class_lines(svg: &mut Svg, tl: &Timeline, span: Span, xs: &Scale, rows: Rows) {
    let halo = "fill=\"none\" stroke=\"#fff\" stroke-width=\"5.5\" stroke-linejoin=\"round\" stroke-opacity=\"0.9\"";
    if tl.labels.iter().any(Option::is_some) {
        let d = step_path(&tl.labels, &tl.t, span.dt, xs, &|c| rows.centre(c) + 4.0);
        svg.raw(&format!("<path data-role=\"halo\" d=\"{d}\" {halo}/>"));
        svg.raw(&format!(
            "<path data-series=\"truth\" data-kind=\"truth\" d=\"{d}\" fill=\"none\" stroke=\"{TRUTH}\" \
             stroke-width=\"3\" stroke-linejoin=\"round\"/>"
        ));
    }
    if tl.estimates.iter().any(Option::is_some) {
        let d = step_path(&tl.estimates, &tl.t, span.dt, xs, &|c| rows.centre(c) - 4.0);
        svg.raw(&format!("<path data-role=\"halo\" d=\"{d}\" {halo}/>"));
        svg.raw(&format!(
            "<path data-series=\"estimate\" data-kind=\"estimate\" d=\"{d}\" fill=\"none\" \
             stroke=\"{ESTIMATE}\" stroke-width=\"2.2\" stroke-linejoin=\"round\"/>"
        ));
    }
}

/// One class row of a heat map: runs of samples whose probability rounds to the same shade are
/// merged into one rectangle.
fn heat_row(
    svg: &mut Svg,
    cells: impl Iterator<Item = (usize, Option<f64>)>,
    t: &[f64],
    dt: f64,
    xs: &Scale,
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
    xs: &Scale,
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

#[cfg(test)]
mod tests {
    use super::super::read::{frames, inside, path_points};
    use super::*;
    use crate::input::Signal;

    fn classes() -> Vec<String> {
        ["SA", "LG", "SD"].map(String::from).to_vec()
    }

    fn sequence(n: usize) -> Timeline {
        let class = |i: usize| Some(i * 3 / n);
        Timeline {
            model: "tcn".into(),
            t: (0..n).map(|i| i as f64 / 20.0).collect(),
            signals: vec![Signal {
                name: "left_thigh_angle".into(),
                unit: Some("deg".into()),
                values: (0..n).map(|i| 30.0 * (i as f64 / 7.0).sin()).collect(),
            }],
            k: n / 2,
            input_window: 20,
            labels: (0..n).map(class).collect(),
            estimates: (0..n).map(|i| class((i + 3).min(n - 1))).collect(),
            ..Default::default()
        }
    }

    #[test]
    fn signals_and_classes_land_inside_their_panels() {
        let svg = timeline(&sequence(120), &classes())
            .expect("valid")
            .expect("drawn");
        let frames = frames(&svg);
        assert_eq!(frames.len(), 2, "a signal panel and a class panel");
        let signal = path_points(&svg, "data-kind=\"signal\"");
        assert_eq!(signal.len(), 1);
        assert!(inside(&signal[0], frames[0]), "{:?}", frames[0]);
        for kind in ["truth", "estimate"] {
            let paths = path_points(&svg, &format!("data-kind=\"{kind}\""));
            assert_eq!(paths.len(), 1, "{kind}");
            assert!(inside(&paths[0], frames[1]), "{kind}: {:?}", paths[0]);
        }
        // The input window ends at k.
        assert!(svg.contains("data-role=\"input-window\""));
        assert!(svg.contains("data-role=\"k\""));
    }

    #[test]
    fn an_empty_sequence_draws_nothing_and_bad_lengths_are_refused() {
        assert_eq!(timeline(&Timeline::default(), &classes()).ok(), Some(None));
        let mut short = sequence(50);
        short.signals[0].values.pop();
        let err = timeline(&short, &classes()).expect_err("short signal");
        assert!(err.to_string().contains("left_thigh_angle"), "{err}");
        let mut labels = sequence(50);
        labels.labels.truncate(10);
        assert!(timeline(&labels, &classes()).is_err());
    }

    #[test]
    fn nan_samples_are_gaps_not_text() {
        let mut tl = sequence(80);
        for v in &mut tl.signals[0].values[30..35] {
            *v = f64::NAN;
        }
        let svg = timeline(&tl, &classes()).expect("valid").expect("drawn");
        assert!(!svg.contains("NaN"));
        // The gap splits the signal's path: a second `M`.
        let at = svg.find("data-kind=\"signal\"").expect("signal");
        let d = &svg[at..];
        let d = &d[d.find(" d=\"").expect("d") + 4..];
        let d = &d[..d.find('"').expect("end")];
        assert_eq!(d.matches('M').count(), 2, "{d}");
        assert!(inside(
            &path_points(&svg, "data-kind=\"signal\"")[0],
            frames(&svg)[0]
        ));
    }
}
