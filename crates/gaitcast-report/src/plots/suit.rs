//! The suit pipeline per held-out user: step accuracy and switch latency.

use super::{Colors, LEFT, auroc_domain, frame_at, plot_width};
use crate::format::{coord, esc, fixed_label};
use crate::input::SuitUserRow;
use crate::svg::{
    DASHED, Frame, LegendItem, Scale, Svg, Swatch, Tick, extent, labelled, legend_height,
    nice_domain, text_width, ticks,
};

/// One panel of the suit plot: which value of a row it shows, where and how.
#[derive(Clone, Copy)]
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
    let (users, models) = users_and_models(rows, colors);
    let (a_lo, a_hi) = extent(rows.iter().filter_map(|r| finite(r.accuracy))).or_else(|| {
        extent(rows.iter().filter_map(|r| finite(r.latency_median_s))).map(|_| (0.5, 1.0))
    })?;
    let l_ext = extent(rows.iter().filter_map(|r| finite(r.latency_median_s)));

    let legend = legend(&models, colors);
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

    let plot = UserDots {
        rows,
        colors,
        xs: top.x_scale((-0.5, users.len() as f64 - 0.5)),
        x_ticks: user_ticks(&users),
        users,
        models,
    };
    for panel in panels(top, bottom, (a_lo, a_hi), l_ext) {
        plot.panel(&mut svg, &panel);
    }
    Some(svg.finish())
}

/// A value the plot can draw: finite.
fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|v| v.is_finite())
}

/// The users in row order, and the models in the page's model order.
fn users_and_models<'r>(
    rows: &'r [SuitUserRow],
    colors: &Colors<'_>,
) -> (Vec<&'r str>, Vec<&'r str>) {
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
    (users, models)
}

/// One dot per model, then the dashed mean over users.
fn legend(models: &[&str], colors: &Colors<'_>) -> Vec<LegendItem> {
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
    legend
}

/// Every user labelled that fits; the labels thinned out when they would overlap.
fn user_ticks(users: &[&str]) -> Vec<Tick> {
    let slot = plot_width() / users.len().max(1) as f64;
    let widest = users
        .iter()
        .map(|u| text_width(u, crate::svg::FONT))
        .fold(0.0, f64::max);
    let every = ((widest + 8.0) / slot).ceil().max(1.0) as usize;
    users
        .iter()
        .enumerate()
        .filter(|(i, _)| i % every == 0)
        .map(|(i, u)| Tick {
            value: i as f64,
            label: (*u).to_owned(),
        })
        .collect()
}

/// The accuracy panel in `top` over the accuracies' extent, the latency panel in `bottom` over
/// the latencies' (with 0 always inside).
fn panels(
    top: Frame,
    bottom: Frame,
    (a_lo, a_hi): (f64, f64),
    l_ext: Option<(f64, f64)>,
) -> [SuitPanel; 2] {
    [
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
    ]
}

/// What every panel shares: the rows, users across (one slot each), models side by side.
struct UserDots<'a> {
    rows: &'a [SuitUserRow],
    colors: &'a Colors<'a>,
    users: Vec<&'a str>,
    models: Vec<&'a str>,
    xs: Scale,
    x_ticks: Vec<Tick>,
}

impl UserDots<'_> {
    /// Model `k`'s offset from its user's slot centre.
    fn jitter(&self, k: usize) -> f64 {
        let spread = 0.22_f64.min(0.6 / self.models.len() as f64);
        (k as f64 - (self.models.len() as f64 - 1.0) / 2.0) * spread
    }

    /// The slot of user `u`.
    fn user_x(&self, u: &str) -> f64 {
        self.users.iter().position(|x| *x == u).unwrap_or(0) as f64
    }

    /// One panel: axes, bands between users, the zero line of latency, each model's dots.
    fn panel(&self, svg: &mut Svg, panel: &SuitPanel) {
        let SuitPanel {
            name,
            frame,
            y_dom,
            title,
            ..
        } = *panel;
        let xs = &self.xs;
        svg.raw(&format!("<g data-panel=\"{name}\">"));
        let ys = frame.y_scale(y_dom);
        let (yt, yd) = ticks(y_dom.0, y_dom.1, 6);
        svg.x_axis(
            &frame,
            xs,
            &self.x_ticks,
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
        for i in (1..self.users.len()).step_by(2) {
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
        for (k, m) in self.models.iter().enumerate() {
            self.model_dots(svg, panel, &ys, k, m);
        }
        svg.frame(&frame);
        svg.raw("</g>");
    }

    /// Model `k`'s mean over users (dashed across the panel) and one dot per user it scored.
    fn model_dots(&self, svg: &mut Svg, panel: &SuitPanel, ys: &Scale, k: usize, m: &str) {
        let SuitPanel {
            name,
            frame,
            get,
            unit,
            decimals,
            ..
        } = *panel;
        let c = self.colors.of(m);
        let em = esc(m);
        let values: Vec<(&SuitUserRow, f64)> = self
            .rows
            .iter()
            .filter(|r| r.model == *m)
            .filter_map(|r| Some((r, finite(get(r))?)))
            .collect();
        if values.is_empty() {
            return;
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
                coord(self.xs.map(self.user_x(&r.user) + self.jitter(k))),
                coord(ys.map(v)),
                esc(&r.user),
                fixed_label(v, decimals),
            ));
        }
    }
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
            ..Default::default()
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
