//! The sweep page's plots: mean AUROC against each swept parameter, and the parallel
//! coordinates of every variant (one axis per swept parameter plus AUROC, one polyline per
//! variant, coloured by its AUROC).
//!
//! A parameter whose values are all numbers gets a linear numeric axis; any other parameter
//! (a list of channels, a name) gets a categorical axis with its distinct values evenly spaced
//! in text order.

use std::fmt::Write as _;

use super::{LEFT, auroc_domain, frame_at, plot_width};
use crate::format::{coord, esc, fixed, fixed_label};
use crate::svg::{Frame, Scale, Svg, Tick, extent, labelled, nice_domain, ticks};

/// One variant as the sweep plots see it.
pub(crate) struct VariantPoint<'a> {
    pub(crate) label: &'a str,
    /// The variant's value of each key (in the plot's key order); `None` when the variant's
    /// model lacks the key.
    pub(crate) values: Vec<Option<&'a serde_json::Value>>,
    /// Mean AUROC over users (each user's seeds first); not finite: unscored.
    pub(crate) auroc: f64,
    /// Its 95 % interval over users, when there are two users or more.
    pub(crate) ci: Option<(f64, f64)>,
}

/// The text a value shows as (strings without quotes).
pub(crate) fn value_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// How a parameter's values are placed along an axis.
enum Axis {
    Numeric(Scale, Vec<Tick>),
    Categorical(Scale, Vec<String>),
}

impl Axis {
    /// An axis over `values` mapped onto the pixel range `range`.
    fn new<'a>(
        values: impl Iterator<Item = &'a serde_json::Value> + Clone,
        range: (f64, f64),
    ) -> Self {
        let numbers: Vec<f64> = values
            .clone()
            .filter_map(serde_json::Value::as_f64)
            .collect();
        let all_numbers = values.clone().all(|v| v.as_f64().is_some());
        if all_numbers && let Some((lo, hi)) = extent(numbers.iter().copied()) {
            let (d0, d1) = nice_domain(lo, hi, 5);
            let (t, decimals) = ticks(d0, d1, 5);
            return Axis::Numeric(Scale::new((d0, d1), range), labelled(&t, decimals));
        }
        let mut cats: Vec<String> = values.map(value_text).collect();
        cats.sort();
        cats.dedup();
        // Categories sit at 0..n−1, half a step in from either end.
        let n = cats.len().max(1) as f64;
        Axis::Categorical(Scale::new((-0.5, n - 0.5), range), cats)
    }

    fn map(&self, v: &serde_json::Value) -> Option<f64> {
        match self {
            Axis::Numeric(s, _) => v.as_f64().map(|x| s.map(x)),
            Axis::Categorical(s, cats) => {
                let text = value_text(v);
                cats.iter()
                    .position(|c| *c == text)
                    .map(|i| s.map(i as f64))
            }
        }
    }

    /// The ticks as (pixel position, label).
    fn ticks(&self) -> Vec<(f64, String)> {
        match self {
            Axis::Numeric(s, t) => t
                .iter()
                .filter(|t| s.contains(t.value))
                .map(|t| (s.map(t.value), t.label.clone()))
                .collect(),
            Axis::Categorical(s, cats) => cats
                .iter()
                .enumerate()
                .map(|(i, c)| (s.map(i as f64), c.clone()))
                .collect(),
        }
    }
}

/// Viridis at five stops: a colour ramp that reads in grey and for colour-blind readers.
const RAMP: [(u8, u8, u8); 5] = [
    (0x44, 0x01, 0x54),
    (0x3b, 0x52, 0x8b),
    (0x21, 0x91, 0x8c),
    (0x5e, 0xc9, 0x62),
    (0xfd, 0xe7, 0x25),
];

/// The ramp's colour at `t` in [0, 1] (clamped), as `#rrggbb`.
pub(crate) fn ramp(t: f64) -> String {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (RAMP.len() - 1) as f64;
    let i = (x.floor() as usize).min(RAMP.len() - 2);
    let f = x - i as f64;
    let (a, b) = (RAMP[i], RAMP[i + 1]);
    let mix = |p: u8, q: u8| (f64::from(p) + (f64::from(q) - f64::from(p)) * f).round() as u8;
    format!(
        "#{:02x}{:02x}{:02x}",
        mix(a.0, b.0),
        mix(a.1, b.1),
        mix(a.2, b.2)
    )
}

/// Mean AUROC against one swept parameter: one dot per variant with its 95 % interval over
/// users as a bar. `None` when no variant of the key has a finite AUROC.
pub(crate) fn param_plot(key: &str, index: usize, points: &[VariantPoint<'_>]) -> Option<String> {
    let drawn: Vec<(&VariantPoint<'_>, &serde_json::Value)> = points
        .iter()
        .filter(|p| p.auroc.is_finite())
        .filter_map(|p| Some((p, p.values.get(index).copied().flatten()?)))
        .collect();
    if drawn.is_empty() {
        return None;
    }
    let y_ext = extent(drawn.iter().flat_map(|(p, _)| {
        [Some(p.auroc), p.ci.map(|c| c.0), p.ci.map(|c| c.1)]
            .into_iter()
            .flatten()
    }))?;
    let y_dom = auroc_domain(y_ext.0, y_ext.1);
    let frame = frame_at(20.0, 240.0);
    let height = frame.bottom() + 56.0;
    let mut svg = Svg::new(
        "sweep-param",
        height,
        &format!("Mean AUROC at k against {key}"),
    );
    // The plot's key, for tests and for a reader of the SVG alone.
    svg.raw(&format!(
        "<desc data-param=\"{}\">{}</desc>",
        esc(key),
        esc(key)
    ));
    // Half a category's room at either end for numbers too, so no dot sits on the frame.
    let pad = frame.width * 0.04;
    let axis = Axis::new(
        drawn.iter().map(|(_, v)| *v),
        (frame.left + pad, frame.right() - pad),
    );
    let ys = frame.y_scale(y_dom);
    let (yt, yd) = ticks(y_dom.0, y_dom.1, 6);
    svg.y_axis(&frame, &ys, &labelled(&yt, yd), "mean AUROC at k");
    svg.raw("<g data-axis=\"x\">");
    for (x, label) in axis.ticks() {
        svg.line(
            (x, frame.bottom()),
            (x, frame.bottom() + 5.0),
            " stroke=\"#444\"",
        );
        svg.text(x, frame.bottom() + 19.0, "middle", "", &label);
    }
    svg.text(
        frame.left + frame.width / 2.0,
        frame.bottom() + 40.0,
        "middle",
        " font-size=\"14\"",
        key,
    );
    svg.raw("</g>");
    for (p, v) in &drawn {
        let Some(x) = axis.map(v) else { continue };
        if let Some((lo, hi)) = p.ci {
            svg.line(
                (x, ys.map(lo.max(y_dom.0))),
                (x, ys.map(hi.min(y_dom.1))),
                &format!(
                    " data-role=\"ci\" data-series=\"{}\" stroke=\"#888\" stroke-width=\"1.4\"",
                    esc(p.label)
                ),
            );
        }
        svg.raw(&format!(
            "<circle data-series=\"{}\" data-kind=\"variant\" data-auroc=\"{}\" cx=\"{}\" cy=\"{}\" \
             r=\"4.5\" fill=\"#1f77b4\"><title>{}: {}</title></circle>",
            esc(p.label),
            p.auroc,
            coord(x),
            coord(ys.map(p.auroc)),
            esc(p.label),
            fixed(p.auroc, 3)
        ));
    }
    svg.frame(&frame);
    Some(svg.finish())
}

/// The parallel coordinates of a model's variants: one vertical axis per swept key, then
/// AUROC; one polyline per variant coloured by its AUROC on a viridis ramp (a variant without
/// an AUROC is grey and dashed, ending at its last parameter). `None` without variants.
pub(crate) fn parallel(model: &str, keys: &[&str], points: &[VariantPoint<'_>]) -> Option<String> {
    if points.is_empty() || keys.is_empty() {
        return None;
    }
    let scored = extent(points.iter().map(|p| p.auroc));
    let layout = Parallel::new(keys, points, scored);
    let height = layout.frame.bottom() + 70.0;
    let mut svg = Svg::new(
        "parallel",
        height,
        &format!("Parallel coordinates of the {model} variants"),
    );
    svg.raw(&format!(
        "<desc data-model=\"{}\">{}</desc>",
        esc(model),
        esc(model)
    ));
    layout.draw_axes(&mut svg, keys);
    layout.draw_variants(&mut svg, points, scored);
    if let Some((lo, hi)) = scored {
        colorbar(&mut svg, layout.frame.bottom() + 34.0, (lo, hi));
    }
    Some(svg.finish())
}

/// The parallel coordinates' geometry: the frame, one axis per swept key and the AUROC axis.
struct Parallel {
    frame: Frame,
    /// The swept keys' axes, in key order.
    axes: Vec<Axis>,
    /// The last axis: AUROC, over `y_dom`.
    auroc_axis: Scale,
    y_dom: (f64, f64),
}

impl Parallel {
    fn new(keys: &[&str], points: &[VariantPoint<'_>], scored: Option<(f64, f64)>) -> Self {
        let (a_lo, a_hi) = scored.unwrap_or((0.5, 1.0));
        let y_dom = auroc_domain(a_lo, a_hi);
        let frame = frame_at(56.0, 300.0);
        let range = (frame.bottom(), frame.top);
        let axes: Vec<Axis> = keys
            .iter()
            .enumerate()
            .map(|(i, _)| {
                let values: Vec<&serde_json::Value> = points
                    .iter()
                    .filter_map(|p| p.values.get(i).copied().flatten())
                    .collect();
                Axis::new(values.into_iter(), range)
            })
            .collect();
        Self {
            frame,
            axes,
            auroc_axis: Scale::new(y_dom, range),
            y_dom,
        }
    }

    /// The x of axis `i` (the keys' axes, then AUROC), evenly spaced.
    fn axis_x(&self, i: usize) -> f64 {
        let n_axes = self.axes.len() + 1;
        let inner = self.frame.width - 120.0;
        self.frame.left + 40.0 + inner * i as f64 / (n_axes - 1).max(1) as f64
    }

    /// Every axis: the keys' in key order, then AUROC.
    fn draw_axes(&self, svg: &mut Svg, keys: &[&str]) {
        for (i, (key, axis)) in keys.iter().zip(&self.axes).enumerate() {
            self.draw_axis(svg, i, key, axis.ticks());
        }
        let (yt, yd) = ticks(self.y_dom.0, self.y_dom.1, 6);
        let auroc_ticks = yt
            .iter()
            .filter(|v| self.auroc_axis.contains(**v))
            .map(|&v| (self.auroc_axis.map(v), fixed_label(v, yd)))
            .collect();
        self.draw_axis(svg, keys.len(), "AUROC at k", auroc_ticks);
    }

    /// One axis: a vertical line, ticks to its left, the key above.
    fn draw_axis(&self, svg: &mut Svg, i: usize, title: &str, ticks: Vec<(f64, String)>) {
        let frame = &self.frame;
        let x = self.axis_x(i);
        svg.raw(&format!(
            "<g data-axis=\"p{i}\" data-key=\"{}\">",
            esc(title)
        ));
        svg.line(
            (x, frame.top),
            (x, frame.bottom()),
            " stroke=\"#444\" stroke-width=\"1.2\"",
        );
        for (y, label) in ticks {
            svg.line((x - 4.0, y), (x, y), " stroke=\"#444\"");
            svg.text(x - 7.0, y + 4.5, "end", " fill=\"#333\"", &label);
        }
        svg.text(x, frame.top - 14.0, "middle", " font-weight=\"600\"", title);
        svg.raw("</g>");
    }

    /// One polyline per variant, unscored variants first so that the coloured lines lie on top.
    fn draw_variants(
        &self,
        svg: &mut Svg,
        points: &[VariantPoint<'_>],
        scored: Option<(f64, f64)>,
    ) {
        let (a_lo, a_hi) = scored.unwrap_or((0.5, 1.0));
        let mut order: Vec<&VariantPoint<'_>> = points.iter().collect();
        order.sort_by(|a, b| {
            let key = |p: &VariantPoint<'_>| {
                if p.auroc.is_finite() {
                    p.auroc
                } else {
                    f64::NEG_INFINITY
                }
            };
            key(a).total_cmp(&key(b))
        });
        let span = (a_hi - a_lo).max(1e-12);
        for p in order {
            let (mut d, pen) = self.path_through_keys(p);
            let (color, kind, dash) = if p.auroc.is_finite() {
                let _ = write!(
                    d,
                    "{}{},{}",
                    if pen { "L" } else { "M" },
                    coord(self.axis_x(self.axes.len())),
                    coord(self.auroc_axis.map(p.auroc))
                );
                let t = if scored.is_some_and(|(lo, hi)| hi > lo) {
                    (p.auroc - a_lo) / span
                } else {
                    1.0
                };
                (ramp(t), "variant", "")
            } else {
                (
                    "#999".to_owned(),
                    "variant-unscored",
                    " stroke-dasharray=\"6 4\"",
                )
            };
            svg.raw(&format!(
                "<path data-series=\"{}\" data-kind=\"{kind}\" data-auroc=\"{}\" d=\"{d}\" fill=\"none\" \
                 stroke=\"{color}\" stroke-width=\"2.2\" stroke-opacity=\"0.9\" stroke-linejoin=\"round\"{dash}/>",
                esc(p.label),
                if p.auroc.is_finite() { p.auroc.to_string() } else { String::new() },
            ));
        }
    }

    /// A variant's path through the keys' axes, broken where it has no value, and whether the
    /// pen is down at its end.
    fn path_through_keys(&self, p: &VariantPoint<'_>) -> (String, bool) {
        let mut d = String::new();
        let mut pen = false;
        for (i, axis) in self.axes.iter().enumerate() {
            match p.values.get(i).copied().flatten().and_then(|v| axis.map(v)) {
                Some(y) => {
                    let _ = write!(
                        d,
                        "{}{},{}",
                        if pen { "L" } else { "M" },
                        coord(self.axis_x(i)),
                        coord(y)
                    );
                    pen = true;
                }
                None => pen = false,
            }
        }
        (d, pen)
    }
}

/// The colour bar at `y0`: the ramp from the lowest to the highest AUROC.
fn colorbar(svg: &mut Svg, y0: f64, (lo, hi): (f64, f64)) {
    let (x0, w, h) = (LEFT + plot_width() - 260.0, 200.0, 12.0);
    svg.raw("<g data-role=\"colorbar\">");
    let steps = 20;
    for s in 0..steps {
        let t = s as f64 / (steps - 1) as f64;
        svg.rect(
            x0 + w * s as f64 / steps as f64,
            y0,
            w / steps as f64 + 0.5,
            h,
            &format!(" fill=\"{}\" stroke=\"none\"", ramp(t)),
        );
    }
    svg.text(x0 - 6.0, y0 + 10.5, "end", "", &fixed(lo, 3));
    svg.text(x0 + w + 6.0, y0 + 10.5, "start", "", &fixed(hi, 3));
    svg.text(
        x0 + w / 2.0,
        y0 + h + 16.0,
        "middle",
        " fill=\"#555\"",
        "colour: mean AUROC at k",
    );
    svg.raw("</g>");
}

#[cfg(test)]
mod tests {
    use super::super::read::{circles, path_points};
    use super::*;
    use serde_json::json;

    fn points<'a>(values: &'a [[serde_json::Value; 2]], aurocs: &[f64]) -> Vec<VariantPoint<'a>> {
        values
            .iter()
            .zip(aurocs)
            .enumerate()
            .map(|(i, (v, a))| VariantPoint {
                label: ["v0", "v1", "v2", "v3"][i],
                values: v.iter().map(Some).collect(),
                auroc: *a,
                ci: None,
            })
            .collect()
    }

    #[test]
    fn one_polyline_per_variant_through_every_axis_and_the_best_is_brightest() {
        let values = [
            [json!(2), json!("sqrt")],
            [json!(4), json!("sqrt")],
            [json!(2), json!("all")],
            [json!(4), json!("all")],
        ];
        let aurocs = [0.80, 0.85, 0.90, f64::NAN];
        let pts = points(&values, &aurocs);
        let svg = parallel("rf", &["rf.trees", "rf.max-features"], &pts).expect("drawn");
        for (label, n_vertices) in [("v0", 3), ("v1", 3), ("v2", 3), ("v3", 2)] {
            let paths = path_points(&svg, &format!("data-series=\"{label}\""));
            assert_eq!(paths.len(), 1, "{label}");
            assert_eq!(paths[0].len(), n_vertices, "{label}: {:?}", paths[0]);
        }
        assert!(svg.contains("data-series=\"v3\" data-kind=\"variant-unscored\""));
        // The highest AUROC is the top end of the AUROC axis (y grows downwards).
        let end_y = |l: &str| path_points(&svg, &format!("data-series=\"{l}\""))[0][2].1;
        assert!(end_y("v2") < end_y("v1") && end_y("v1") < end_y("v0"));
        assert!(
            svg.contains(&format!("stroke=\"{}\"", ramp(1.0))),
            "best at the ramp's top"
        );
        assert!(
            svg.contains(&format!("stroke=\"{}\"", ramp(0.0))),
            "worst at its bottom"
        );
        assert!(svg.contains("data-role=\"colorbar\""));
        // A categorical axis has its values as tick labels.
        assert!(svg.contains(">sqrt</text>") && svg.contains(">all</text>"));
    }

    #[test]
    fn the_parameter_plot_puts_one_dot_per_scored_variant_in_value_order() {
        let values = [
            [json!(2), json!("a")],
            [json!(8), json!("a")],
            [json!(4), json!("b")],
        ];
        let pts = points(&values, &[0.8, 0.9, 0.85]);
        let svg = param_plot("rf.trees", 0, &pts).expect("drawn");
        let dots = circles(&svg, "data-kind=\"variant\"");
        assert_eq!(dots.len(), 3);
        // x follows the numeric value: 2 < 4 < 8.
        assert!(dots[0].0 < dots[2].0 && dots[2].0 < dots[1].0, "{dots:?}");
        assert_eq!(
            param_plot("rf.trees", 0, &points(&values, &[f64::NAN; 3])),
            None
        );
    }

    #[test]
    fn the_ramp_runs_from_dark_to_bright() {
        assert_eq!(ramp(0.0), "#440154");
        assert_eq!(ramp(1.0), "#fde725");
        assert_eq!(ramp(f64::NAN), "#440154");
        assert_eq!(ramp(2.0), "#fde725");
    }
}
