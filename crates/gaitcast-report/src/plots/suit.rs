//! The suit pipeline per held-out user: step accuracy and switch latency.

use super::{Colors, LEFT, auroc_domain, frame_at, plot_width};
use crate::format::{coord, esc, fixed_label};
use crate::input::SuitUserRow;
use crate::svg::{
    DASHED, Frame, LegendItem, Svg, Swatch, extent, labelled, legend_height, nice_domain,
    text_width, ticks,
};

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
    let top = frame_at(12.0 + legend_h + 14.0, 210.0);
    let bottom = frame_at(top.bottom() + 44.0, 210.0);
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

#[cfg(test)]
mod tests {
    use super::super::read::{circles, frames, inside};
    use super::*;

    fn row(model: &str, user: &str, accuracy: Option<f64>, latency: Option<f64>) -> SuitUserRow {
        SuitUserRow {
            model: model.into(),
            user: user.into(),
            steps: 100,
            scored: 90,
            accuracy,
            switches: 4,
            missed: 1,
            latency_median_s: latency,
            latency_mean_s: latency,
            n_models: 1,
            eval_id: None,
        }
    }

    #[test]
    fn one_dot_per_model_and_user_inside_its_panel() {
        let rows = [
            row("tcn", "u1", Some(0.95), Some(0.4)),
            row("tcn", "u2", Some(0.90), Some(-0.2)),
            row("rf", "u1", Some(0.85), Some(1.1)),
            row("rf", "u2", None, None),
        ];
        let models = vec!["tcn".to_owned(), "rf".to_owned()];
        let svg = suit(&rows, &Colors { models: &models }).expect("drawn");
        let frames = frames(&svg);
        assert_eq!(frames.len(), 2, "accuracy and latency panels");
        let accuracy = circles(&svg, "data-kind=\"accuracy\"");
        assert_eq!(accuracy.len(), 3, "no dot for a missing accuracy");
        assert!(
            inside(&accuracy, frames[0]),
            "{accuracy:?} outside {:?}",
            frames[0]
        );
        let latency = circles(&svg, "data-kind=\"latency\"");
        assert_eq!(latency.len(), 3);
        assert!(
            inside(&latency, frames[1]),
            "{latency:?} outside {:?}",
            frames[1]
        );
        assert!(svg.contains("data-role=\"zero\""));
    }

    #[test]
    fn no_rows_or_no_values_draw_nothing() {
        let models = vec!["tcn".to_owned()];
        let colors = Colors { models: &models };
        assert_eq!(suit(&[], &colors), None);
        let nan = [row("tcn", "u1", Some(f64::NAN), Some(f64::NAN))];
        assert_eq!(suit(&nan, &colors), None);
    }
}
