//! Training curves: loss per epoch per model.

use std::collections::BTreeMap;

use super::{Colors, LEFT, frame_at, plot_width};
use crate::format::esc;
use crate::input::TrainPoint;
use crate::svg::{
    DASHED, LegendItem, Svg, Swatch, extent, labelled, legend_height, nice_domain, polyline, ticks,
    ticks_with_step,
};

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
    let frame = frame_at(12.0 + legend_h + 14.0, 280.0);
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

#[cfg(test)]
mod tests {
    use super::super::read::{frames, inside, path_points};
    use super::*;

    fn log(model: &str, run: &str, losses: &[f64]) -> Vec<TrainPoint> {
        losses
            .iter()
            .enumerate()
            .map(|(i, &loss)| TrainPoint {
                model: model.into(),
                run_id: run.into(),
                epoch: i as u32 + 1,
                train_loss: loss,
                val_loss: Some(loss * 1.2),
            })
            .collect()
    }

    #[test]
    fn mean_and_run_curves_land_inside_the_frame() {
        let mut points = log("tcn", "a", &[1.0, 0.6, 0.4, 0.3]);
        points.extend(log("tcn", "b", &[1.2, 0.7, 0.5, 0.35]));
        let models = vec!["tcn".to_owned()];
        let svg = train_curves(&points, &Colors { models: &models }).expect("drawn");
        let frame = frames(&svg)[0];
        for kind in ["train", "val", "train-run", "val-run"] {
            let paths = path_points(&svg, &format!("data-kind=\"{kind}\""));
            assert!(!paths.is_empty(), "{kind}");
            for p in &paths {
                assert_eq!(p.len(), 4, "{kind}: one vertex per epoch");
                assert!(inside(p, frame), "{kind}: {p:?} outside {frame:?}");
            }
        }
        assert_eq!(path_points(&svg, "data-kind=\"train-run\"").len(), 2);
    }

    #[test]
    fn empty_or_non_finite_logs_draw_nothing() {
        let models = vec!["tcn".to_owned()];
        let colors = Colors { models: &models };
        assert_eq!(train_curves(&[], &colors), None);
        assert_eq!(
            train_curves(&log("tcn", "a", &[f64::NAN, f64::INFINITY]), &colors),
            None
        );
        // One non-finite epoch is left out of an otherwise finite log.
        let svg = train_curves(&log("tcn", "a", &[1.0, f64::NAN, 0.5]), &colors).expect("drawn");
        assert!(!svg.contains("NaN"));
        assert!(inside(
            &path_points(&svg, "data-kind=\"train\"")[0],
            frames(&svg)[0]
        ));
    }
}
