//! The page's plots as inline SVG.
//!
//! Each function returns `None` when it has nothing to draw, so that its section is omitted.
//! Every `<svg>` carries `data-plot`, every data series `data-series` (the model, arm or signal)
//! and `data-kind`, and marks such as δ or the input window `data-role`, so that the structure
//! can be checked without a browser.
//!
//! One module per plot family: `offset` (Fig. 5), `timeline` (Fig. 6), `days` (Fig. 7),
//! `training`, `suit`, `parallel` (the sweep page); the primitives (scales, ticks, axes,
//! legends, paths) are in [`crate::svg`]. The unit tests read the SVG back (`read`): marks inside their frames, axis
//! ticks covering the data, no drawing for empty or non-finite input.

mod days;
mod offset;
mod parallel;
mod suit;
mod timeline;
mod training;

pub(crate) use days::days;
pub(crate) use offset::auroc_offset;
pub(crate) use parallel::{VariantPoint, parallel, param_plot, value_text};
pub(crate) use suit::suit;
pub(crate) use timeline::timeline;
pub(crate) use training::train_curves;

use crate::svg::{Frame, WIDTH, color, nice_domain};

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

/// A plot area with the page's left margin and full plot width, from `top`, `height` tall.
fn frame_at(top: f64, height: f64) -> Frame {
    Frame {
        left: LEFT,
        top,
        width: plot_width(),
        height,
    }
}

/// A y domain for AUROC values: padded by 4 % of their span so that no mark sits on the frame,
/// widened to nice ticks, and not beyond 1 unless a value is.
pub(super) fn auroc_domain(lo: f64, hi: f64) -> (f64, f64) {
    let pad = (hi - lo).max(0.01) * 0.04;
    let (d0, d1) = nice_domain(lo - pad, hi + pad, 6);
    (d0, if hi <= 1.0 { d1.min(1.0) } else { d1 })
}

/// Reading an SVG back in unit tests: the frames, the points of a series, the axis ticks.
#[cfg(test)]
pub(super) mod read {
    /// A rectangle `(left, top, right, bottom)`.
    pub(crate) type Rect = (f64, f64, f64, f64);

    /// A numeric attribute of a tag's text (what follows the tag's name).
    fn attr(tag: &str, name: &str) -> Option<f64> {
        let tag = format!(" {tag}");
        let key = format!(" {name}=\"");
        let at = tag.find(&key)? + key.len();
        tag[at..].split('"').next()?.parse().ok()
    }

    /// Every plot frame (the border drawn by `Svg::frame`), in document order.
    pub(crate) fn frames(svg: &str) -> Vec<Rect> {
        svg.split("<rect ")
            .skip(1)
            .map(|t| &t[..t.find("/>").unwrap_or(t.len())])
            .filter(|t| t.ends_with(" fill=\"none\" stroke=\"#444\" stroke-width=\"1\""))
            .filter_map(|t| {
                let (x, y) = (attr(t, "x")?, attr(t, "y")?);
                Some((x, y, x + attr(t, "width")?, y + attr(t, "height")?))
            })
            .collect()
    }

    /// The vertices of the `<path>`s whose opening tag contains `marker` (such as
    /// `data-series="tcn" data-kind="model"`), from their `M`/`L`/`H`/`V` commands.
    pub(crate) fn path_points(svg: &str, marker: &str) -> Vec<Vec<(f64, f64)>> {
        svg.split("<path ")
            .skip(1)
            .map(|t| &t[..t.find("/>").unwrap_or(t.len())])
            .filter(|t| t.contains(marker))
            .filter_map(|t| {
                let at = t.find(" d=\"")? + 4;
                let d = &t[at..at + t[at..].find('"')?];
                let mut points = Vec::new();
                let (mut x, mut y) = (0.0, 0.0);
                let mut rest = d;
                while let Some(cmd) = rest.chars().next() {
                    let end = rest[1..]
                        .find(|c: char| c.is_ascii_alphabetic())
                        .map_or(rest.len(), |i| i + 1);
                    let args: Vec<f64> = rest[1..end]
                        .split(',')
                        .filter_map(|v| v.parse().ok())
                        .collect();
                    match (cmd, args.as_slice()) {
                        ('M' | 'L', [a, b]) => (x, y) = (*a, *b),
                        ('H', [a]) => x = *a,
                        ('V', [b]) => y = *b,
                        _ => {}
                    }
                    if cmd != 'Z' {
                        points.push((x, y));
                    }
                    rest = &rest[end..];
                }
                Some(points)
            })
            .collect()
    }

    /// The centres `(cx, cy)` of the `<circle>`s whose tag contains `marker`.
    pub(crate) fn circles(svg: &str, marker: &str) -> Vec<(f64, f64)> {
        svg.split("<circle ")
            .skip(1)
            .map(|t| &t[..t.find('>').unwrap_or(t.len())])
            .filter(|t| t.contains(marker))
            .filter_map(|t| Some((attr(t, "cx")?, attr(t, "cy")?)))
            .collect()
    }

    /// The numeric labels of the axis `data-axis="{axis}"`, in document order.
    pub(crate) fn tick_labels(svg: &str, axis: &str) -> Vec<f64> {
        let key = format!("<g data-axis=\"{axis}\">");
        let Some(at) = svg.find(&key) else {
            return Vec::new();
        };
        let group = &svg[at..];
        let group = &group[..group.find("</g>").unwrap_or(group.len())];
        group
            .split("<text ")
            .skip(1)
            .filter_map(|t| {
                let text = &t[t.find('>')? + 1..t.find("</text>")?];
                // The labels write a minus as U+2212.
                text.replace('\u{2212}', "-").parse().ok()
            })
            .collect()
    }

    /// Whether every point lies inside `rect` (with half a pixel for rounding).
    pub(crate) fn inside(points: &[(f64, f64)], (l, t, r, b): Rect) -> bool {
        points
            .iter()
            .all(|&(x, y)| x >= l - 0.5 && x <= r + 0.5 && y >= t - 0.5 && y <= b + 0.5)
    }
}
