//! SVG plots of the transport benchmark: latency percentile curves (one chart per payload
//! size, one curve per transport, HdrHistogram's classic axes) and the median against the
//! payload size.

use crate::Error;
use crate::transport::{HopResult, Kind};
use plotters::prelude::*;
use std::ops::Range;
use std::path::{Path, PathBuf};

const SIZE: (u32, u32) = (960, 600);

/// One colour per transport, in [`Kind::ALL`] order.
fn colour(kind: Kind) -> RGBColor {
    match kind {
        Kind::RawPoll => RGBColor(31, 119, 180),
        Kind::RuntimePoll => RGBColor(255, 127, 14),
        Kind::RawEvent => RGBColor(44, 160, 44),
        Kind::RuntimeEvent => RGBColor(214, 39, 40),
        Kind::Socket => RGBColor(148, 103, 189),
        Kind::Channel => RGBColor(140, 86, 75),
        Kind::Zenoh => RGBColor(23, 190, 207),
    }
}

fn plot_err(file: &Path) -> impl Fn(&dyn std::fmt::Debug) -> Error + '_ {
    move |e| Error::Plot {
        file: file.to_path_buf(),
        detail: format!("{e:?}"),
    }
}

/// "3,110,400".
pub fn thousands(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// The percentile at x = 1 / (1 - q): 10 → "90%", 1000 → "99.9%".
fn percentile_label(x: f64) -> String {
    if x < 1.0 + 1e-9 {
        return "0%".into();
    }
    let digits = (x.log10().ceil() as i32 - 2).max(0) as usize;
    format!("{:.digits$}%", 100.0 * (1.0 - 1.0 / x))
}

fn bytes_label(b: f64) -> String {
    match b {
        b if b >= 1e6 => format!("{} MB", b / 1e6),
        b if b >= 1e3 => format!("{} kB", b / 1e3),
        b => format!("{b} B"),
    }
}

/// (1 / (1 - q), µs) points of the hop histogram, up to the last finite percentile.
fn curve(r: &HopResult) -> Vec<(f64, f64)> {
    r.hops
        .iter_quantiles(5)
        .filter(|v| v.quantile_iterated_to() < 1.0)
        .map(|v| {
            (
                1.0 / (1.0 - v.quantile_iterated_to()),
                v.value_iterated_to().max(1) as f64 / 1000.0,
            )
        })
        .collect()
}

/// Writes `transport-<size>.svg` for every size and `transport-p50.svg` into `dir`.
pub fn transport_plots(dir: &Path, results: &[HopResult]) -> Result<Vec<PathBuf>, Error> {
    let mut sizes: Vec<usize> = results.iter().map(|r| r.size).collect();
    sizes.sort_unstable();
    sizes.dedup();
    let mut written = Vec::new();
    for size in sizes {
        let of_size: Vec<&HopResult> = results.iter().filter(|r| r.size == size).collect();
        let path = dir.join(format!("transport-{size}.svg"));
        percentile_curves(&path, size, &of_size)?;
        written.push(path);
    }
    if !results.is_empty() {
        let path = dir.join("transport-p50.svg");
        median_by_size(&path, results)?;
        written.push(path);
    }
    Ok(written)
}

fn percentile_curves(path: &Path, size: usize, results: &[&HopResult]) -> Result<(), Error> {
    let curves: Vec<(Kind, Vec<(f64, f64)>)> = results.iter().map(|r| (r.kind, curve(r))).collect();
    let points = curves.iter().flat_map(|(_, c)| c.iter());
    let (mut x_max, mut y_min, mut y_max) = (10.0f64, f64::MAX, 0.0f64);
    for &(x, y) in points {
        x_max = x_max.max(x);
        y_min = y_min.min(y);
        y_max = y_max.max(y);
    }
    if y_max <= 0.0 {
        (y_min, y_max) = (0.1, 1.0);
    }
    log_log_svg(
        path,
        &format!(
            "one hop, {} B payload: latency by percentile",
            thousands(size)
        ),
        (1.0..x_max * 1.2, "percentile"),
        (y_min * 0.8..y_max * 1.25, "one-way latency, us"),
        &|x| percentile_label(*x),
        |chart| {
            for (kind, points) in curves {
                kind_line(chart, kind, points)?;
            }
            Ok(())
        },
    )
}

fn median_by_size(path: &Path, results: &[HopResult]) -> Result<(), Error> {
    let p50 = |r: &HopResult| r.hops.value_at_quantile(0.5).max(1) as f64 / 1000.0;
    let (mut s_min, mut s_max, mut y_min, mut y_max) = (f64::MAX, 0.0f64, f64::MAX, 0.0f64);
    for r in results {
        s_min = s_min.min(r.size as f64);
        s_max = s_max.max(r.size as f64);
        y_min = y_min.min(p50(r));
        y_max = y_max.max(p50(r));
    }
    if s_max <= s_min {
        s_max = s_min * 10.0;
    }
    log_log_svg(
        path,
        "one hop: median latency by payload size",
        (s_min * 0.7..s_max * 1.4, "payload"),
        (y_min * 0.7..y_max * 1.4, "median one-way latency, us"),
        &|b| bytes_label(*b),
        |chart| {
            for kind in Kind::ALL {
                let mut points: Vec<(f64, f64)> = results
                    .iter()
                    .filter(|r| r.kind == kind)
                    .map(|r| (r.size as f64, p50(r)))
                    .collect();
                if points.is_empty() {
                    continue;
                }
                points.sort_by(|a, b| a.0.total_cmp(&b.0));
                kind_line(chart, kind, points.clone())?;
                let c = colour(kind);
                chart.draw_series(points.into_iter().map(|p| Circle::new(p, 3, c.filled())))?;
            }
            Ok(())
        },
    )
}

/// A chart of the plots: log-scaled on both axes, drawn on an SVG file.
type LogChart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<LogCoord<f64>, LogCoord<f64>>>;

/// What drawing on a [`LogChart`] can fail with.
type Drawn = Result<(), DrawingAreaErrorKind<std::io::Error>>;

/// Writes the SVG `path` in the plots' common style: `caption`, both axes log-scaled with
/// their names, x labels from `x_label`, the series `series` draws, and their legend.
fn log_log_svg(
    path: &Path,
    caption: &str,
    (x, x_desc): (Range<f64>, &str),
    (y, y_desc): (Range<f64>, &str),
    x_label: &dyn Fn(&f64) -> String,
    series: impl FnOnce(&mut LogChart<'_, '_>) -> Drawn,
) -> Result<(), Error> {
    let err = plot_err(path);
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(x.log_scale(), y.log_scale())
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(x_label)
        .draw()
        .map_err(|e| err(&e))?;
    series(&mut chart).map_err(|e| err(&e))?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

/// `points` as the line of `kind`, with its legend entry.
fn kind_line(chart: &mut LogChart<'_, '_>, kind: Kind, points: Vec<(f64, f64)>) -> Drawn {
    let c = colour(kind);
    chart
        .draw_series(LineSeries::new(points, c.stroke_width(2)))?
        .label(kind.label())
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2)));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_read_as_a_person_writes_them() {
        assert_eq!(percentile_label(1.0), "0%");
        assert_eq!(percentile_label(10.0), "90%");
        assert_eq!(percentile_label(100.0), "99%");
        assert_eq!(percentile_label(1000.0), "99.9%");
        assert_eq!(thousands(3_110_400), "3,110,400");
        assert_eq!(thousands(64), "64");
        assert_eq!(thousands(100_000), "100,000");
    }
}
