//! AUROC against target-window offset (the paper's Fig. 5).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::{Colors, LEFT, auroc_domain, frame_at, plot_width};
use crate::error::{ReportError, Result};
use crate::format::{coord, esc, fixed, fixed_label, int_label};
use crate::input::{CurveKind, CurvePoint};
use crate::svg::{
    DASHED, DOTTED, Frame, LegendItem, Scale, Svg, Swatch, Tick, extent, labelled, labelled_int,
    legend_height, polyline, ticks,
};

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
    let Some(x_dom) = extent(
        curves
            .iter()
            .flat_map(|c| c.points.iter().map(|p| f64::from(p.offset)))
            .chain(delta.map(f64::from)),
    ) else {
        return Ok(None);
    };
    let (y_lo, y_hi) = y_extent(&curves).unwrap_or((0.5, 1.0));
    let y_dom = auroc_domain(y_lo, y_hi);

    let legend = legend(&curves, colors);
    let legend_h = legend_height(&legend, plot_width());
    let frame = frame_at(14.0 + legend_h + 50.0, 330.0);
    let height = frame.bottom() + 56.0;
    let mut svg = Svg::new("auroc-offset", height, "AUROC against target-window offset");
    svg.legend(&legend, LEFT, 10.0, plot_width());

    let plot = Plot {
        frame,
        xs: frame.x_scale(x_dom),
        ys: frame.y_scale(y_dom),
    };
    plot.axes(&mut svg, x_dom, y_dom, rate_hz);
    plot.k_mark(&mut svg);
    plot.bands(&mut svg, &curves, colors);
    plot.curves(&mut svg, &curves, colors);
    if let Some(delta) = delta {
        plot.delta_mark(&mut svg, delta, rate_hz);
    }
    svg.frame(&frame);
    Ok(Some(svg.finish()))
}

/// The extent of the AUROC values, with the model curves' 95 % bands.
fn y_extent(curves: &[Curve<'_>]) -> Option<(f64, f64)> {
    extent(curves.iter().flat_map(|c| {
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
    }))
}

/// One legend entry per curve: a model solid, its repeat baseline dashed.
fn legend(curves: &[Curve<'_>], colors: &Colors<'_>) -> Vec<LegendItem> {
    curves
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
        .collect()
}

/// The plot area and its scales: offsets in samples across, AUROC up.
struct Plot {
    frame: Frame,
    xs: Scale,
    ys: Scale,
}

impl Plot {
    /// Samples on the bottom axis, seconds on the top one, AUROC on the left.
    fn axes(&self, svg: &mut Svg, (x_lo, x_hi): (f64, f64), y_dom: (f64, f64), rate_hz: f64) {
        let (xt, _) = ticks(x_lo, x_hi, 10);
        let x_ticks = labelled_int(&xt);
        let (yt, yd) = ticks(y_dom.0, y_dom.1, 8);
        svg.x_axis(
            &self.frame,
            &self.xs,
            &x_ticks,
            "offset from k (samples)",
            false,
            true,
        );
        svg.y_axis(
            &self.frame,
            &self.ys,
            &labelled(&yt, yd),
            "AUROC (mean over users)",
        );
        // Seconds on the top axis: ticks at nice seconds, placed at seconds × rate.
        let (st, sd) = ticks(x_lo / rate_hz, x_hi / rate_hz, 8);
        let s_ticks: Vec<_> = st
            .iter()
            .map(|&s| Tick {
                value: s * rate_hz,
                label: fixed_label(s, sd),
            })
            .collect();
        svg.x_axis(
            &self.frame,
            &self.xs,
            &s_ticks,
            &format!("offset from k (s, at {} Hz)", trim_rate(rate_hz)),
            true,
            false,
        );
    }

    /// The current time k, where it is inside the offsets.
    fn k_mark(&self, svg: &mut Svg) {
        if !self.xs.contains(0.0) {
            return;
        }
        let x = self.xs.map(0.0);
        svg.line(
            (x, self.frame.top),
            (x, self.frame.bottom()),
            " data-role=\"k\" stroke=\"#999\" stroke-width=\"1\"",
        );
        svg.text(
            x + 4.0,
            self.frame.bottom() - 8.0,
            "start",
            " fill=\"#777\" font-style=\"italic\"",
            "k",
        );
    }

    /// 95 % bands under the model curves (where at least two offsets have one).
    fn bands(&self, svg: &mut Svg, curves: &[Curve<'_>], colors: &Colors<'_>) {
        let (xs, ys) = (&self.xs, &self.ys);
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
    }

    /// Every curve as a line (a repeat baseline dashed); a curve of one offset also as a dot.
    fn curves(&self, svg: &mut Svg, curves: &[Curve<'_>], colors: &Colors<'_>) {
        let (xs, ys) = (&self.xs, &self.ys);
        for c in curves {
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
    }

    /// δ, dotted, labelled in samples and seconds on the side with room.
    fn delta_mark(&self, svg: &mut Svg, delta: i32, rate_hz: f64) {
        let frame = &self.frame;
        let x = self.xs.map(f64::from(delta));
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
}

fn trim_rate(rate_hz: f64) -> String {
    if (rate_hz - rate_hz.round()).abs() < 1e-9 {
        format!("{}", rate_hz.round() as i64)
    } else {
        fixed(rate_hz, 2)
    }
}

#[cfg(test)]
mod tests {
    use super::super::read::{frames, inside, path_points, tick_labels};
    use super::*;

    fn point(model: &str, kind: CurveKind, offset: i32, auroc: f64) -> CurvePoint {
        CurvePoint {
            model: model.into(),
            offset,
            auroc,
            kind,
            ci_low: None,
            ci_high: None,
        }
    }

    fn curve(model: &str, kind: CurveKind, peak: f64) -> Vec<CurvePoint> {
        (-20..=20)
            .map(|o| point(model, kind, o, peak - 0.004 * f64::from(o + 5).abs()))
            .collect()
    }

    fn models() -> Vec<String> {
        vec!["tcn".into(), "rf".into()]
    }

    fn draw(points: &[CurvePoint], delta: Option<i32>) -> Option<String> {
        let models = models();
        auroc_offset(points, 30.0, delta, &Colors { models: &models }).expect("valid input")
    }

    #[test]
    fn curves_land_inside_the_frame_in_offset_order() {
        let mut points = curve("tcn", CurveKind::Model, 0.97);
        points.extend(curve("rf", CurveKind::Repeat, 0.90));
        let svg = draw(&points, Some(-5)).expect("drawn");
        let frame = frames(&svg)[0];
        for marker in [
            "data-series=\"tcn\" data-kind=\"model\"",
            "data-series=\"rf\" data-kind=\"repeat\"",
        ] {
            let paths = path_points(&svg, marker);
            assert_eq!(paths.len(), 1, "{marker}");
            let pts = &paths[0];
            assert_eq!(pts.len(), 41, "{marker}: one vertex per offset");
            assert!(inside(pts, frame), "{marker}: {pts:?} outside {frame:?}");
            assert!(
                pts.windows(2).all(|w| w[0].0 < w[1].0),
                "x grows with the offset"
            );
        }
        // The peak (offset −5, the highest AUROC) is the highest point: y grows downwards.
        let tcn = &path_points(&svg, "data-series=\"tcn\" data-kind=\"model\"")[0];
        let top = tcn
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.1.total_cmp(&b.1.1))
            .map(|(i, _)| i);
        assert_eq!(top, Some(15));
        // δ is drawn inside the frame too.
        assert!(svg.contains("data-role=\"delta\" data-offset=\"-5\""));
    }

    #[test]
    fn axis_ticks_cover_the_data() {
        let points = curve("tcn", CurveKind::Model, 0.97);
        let svg = draw(&points, None).expect("drawn");
        let (lo, hi) = extent(points.iter().map(|p| p.auroc)).expect("values");
        let y = tick_labels(&svg, "y");
        assert!(y.len() >= 3, "{y:?}");
        let (y_lo, y_hi) = extent(y.iter().copied()).expect("ticks");
        // The ticks bracket the data to within one tick step.
        let step = (y_hi - y_lo) / (y.len() - 1) as f64;
        assert!(
            y_lo <= lo + 1e-9 || y_lo - lo < step,
            "{y:?} vs [{lo}, {hi}]"
        );
        assert!(y_hi >= hi - step, "{y:?} vs [{lo}, {hi}]");
        assert!(y_hi <= 1.0, "an AUROC axis stops at 1: {y:?}");
        let x = tick_labels(&svg, "x");
        assert_eq!(x.first().copied(), Some(-20.0), "{x:?}");
        assert_eq!(x.last().copied(), Some(20.0), "{x:?}");
        // The top axis is in seconds at 30 Hz: −20 samples is −0.67 s.
        let s = tick_labels(&svg, "x-top");
        assert!(
            s.iter().all(|v| (-20.0 / 30.0..=20.0 / 30.0).contains(v)),
            "{s:?}"
        );
    }

    #[test]
    fn empty_or_non_finite_input_draws_nothing() {
        assert_eq!(draw(&[], Some(3)), None);
        let nan: Vec<CurvePoint> = (0..5)
            .map(|o| point("tcn", CurveKind::Model, o, f64::NAN))
            .collect();
        assert_eq!(draw(&nan, None), None);
    }

    #[test]
    fn a_nan_point_is_left_out_of_its_curve() {
        let mut points = curve("tcn", CurveKind::Model, 0.97);
        points[10].auroc = f64::NAN;
        points[11].auroc = f64::INFINITY;
        let svg = draw(&points, None).expect("drawn");
        assert!(
            !svg.contains("NaN") && !svg.contains("inf"),
            "no non-finite text"
        );
        let pts = &path_points(&svg, "data-kind=\"model\"")[0];
        assert_eq!(pts.len(), 39);
        assert!(inside(pts, frames(&svg)[0]));
    }

    #[test]
    fn a_single_point_is_a_dot_and_a_bad_rate_is_refused() {
        let svg = draw(&[point("tcn", CurveKind::Model, 0, 0.9)], None).expect("drawn");
        assert!(svg.contains("data-kind=\"model-point\""));
        let models = models();
        let colors = Colors { models: &models };
        let points = curve("tcn", CurveKind::Model, 0.97);
        for rate in [0.0, -30.0, f64::NAN] {
            assert!(
                auroc_offset(&points, rate, None, &colors).is_err(),
                "{rate}"
            );
        }
    }
}
