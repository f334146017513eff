//! The self-labelling days (the paper's Fig. 7).

use super::{LEFT, auroc_domain, frame_at, plot_width};
use crate::format::{coord, esc, fixed};
use crate::svg::{
    LegendItem, Svg, Swatch, color, extent, labelled, labelled_int, legend_height, polyline, ticks,
    ticks_with_step,
};
use crate::view::DayPoint;

/// Colour of an arm of the self-labelling protocol (the paper: ground truth orange, self-label
fn arm_color(arm: &str, index: usize) -> &'static str {
    match arm {
        "ground-truth" => "#ff7f0e",
        "self-label" => "#1f77b4",
        "thresholded" => "#2ca02c",
        "self-label-walking" => "#9467bd",
        "unlabelled" => "#7f7f7f",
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
    let frame = frame_at(12.0 + legend_h + 14.0, 300.0);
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
    let x_ticks = labelled_int(&xt);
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

#[cfg(test)]
mod tests {
    use super::super::read::{circles, frames, inside};
    use super::*;

    fn point(arm: &str, day: i64, mean: f64, ci: Option<(f64, f64)>) -> DayPoint {
        DayPoint {
            series: arm.into(),
            arm: arm.into(),
            day,
            mean,
            ci,
            n_users: 3,
            runs: vec![mean - 0.01, mean + 0.01],
        }
    }

    #[test]
    fn means_and_runs_land_inside_the_frame() {
        let points = [
            point("ground-truth", 0, 0.90, Some((0.85, 0.95))),
            point("ground-truth", 1, 0.92, Some((0.88, 0.96))),
            point("self-label", 0, 0.90, Some((0.84, 0.96))),
            point("self-label", 1, 0.93, Some((0.90, 0.97))),
        ];
        let svg = days(&points).expect("drawn");
        let frame = frames(&svg)[0];
        let runs = circles(&svg, "data-role=\"run\"");
        assert_eq!(runs.len(), 8, "every run a dot");
        assert!(inside(&runs, frame), "{runs:?} outside {frame:?}");
        assert!(svg.contains("data-series=\"self-label\" data-kind=\"arm\""));
        assert!(!svg.contains("data-clipped"));
    }

    #[test]
    fn an_interval_beyond_one_is_clipped_and_marked() {
        let points = [
            point("self-label", 0, 0.97, Some((0.90, 1.04))),
            point("self-label", 1, 0.98, Some((-0.1, 1.2))),
        ];
        let svg = days(&points).expect("drawn");
        assert!(svg.contains("data-clipped=\"high\""));
        assert!(svg.contains("data-clipped=\"both\""));
        assert!(!svg.contains("NaN"));
    }

    #[test]
    fn nothing_finite_draws_nothing() {
        assert_eq!(days(&[]), None);
        assert_eq!(days(&[point("self-label", 0, f64::NAN, None)]), None);
    }
}
