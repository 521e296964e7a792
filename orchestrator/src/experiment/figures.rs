//! The experiments' figures, each drawn once for both an SVG and a PNG file.
//!
//! A figure is plain data (curves in SI units or mm, already extracted from the recording)
//! plus a drawing function generic over the plotters backend: the SVG goes through
//! plotters' SVG backend, the PNG through [`MatBackend`] (OpenCV; no font file needed).
//! All text is ASCII, which the PNG's built-in fonts can draw.

use super::RoleTensions;
use super::png_backend::{MatBackend, canvas, save_png};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// A figure that can be drawn on any plotters backend.
pub trait Figure {
    /// Size in pixels (SVG user units).
    fn size(&self) -> (u32, u32);
    /// Draws the whole figure on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Writes `figure` as `<dir>/<stem>.svg` and `<dir>/<stem>.png`; returns both paths.
pub fn write<F: Figure>(figure: &F, dir: &Path, stem: &str) -> Result<[PathBuf; 2], String> {
    let svg = dir.join(format!("{stem}.svg"));
    let png = dir.join(format!("{stem}.png"));
    {
        let root = SVGBackend::new(&svg, figure.size()).into_drawing_area();
        figure
            .draw(&root)
            .and_then(|()| root.present().map_err(|e| e.to_string()))
            .map_err(|e| format!("figure {}: {e}", svg.display()))?;
    }
    let (w, h) = figure.size();
    let mut img = canvas(w, h).map_err(|e| format!("figure {}: canvas: {e}", png.display()))?;
    {
        let root = MatBackend::new(&mut img).into_drawing_area();
        figure
            .draw(&root)
            .map_err(|e| format!("figure {}: {e}", png.display()))?;
    }
    save_png(&img, &png)?;
    Ok([svg, png])
}

/// plotters' drawing errors as text (they borrow the backend's error type).
fn e<T: std::fmt::Display>(err: T) -> String {
    err.to_string()
}

/// `range` with room above for the legend (a third of the plot's height).
fn with_legend_room(range: Range<f64>) -> Range<f64> {
    let span = range.end - range.start;
    range.start..range.end + span * 0.5
}

/// A value range covering `values` with 5 % padding (unit range when there is nothing finite).
fn range_of(values: impl Iterator<Item = f64>) -> Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad)..(hi + pad)
}

/// The colour of curve `i` (muscle, swing).
fn colour(i: usize) -> RGBColor {
    const C: [RGBColor; 6] = [
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(23, 190, 207),
    ];
    C[i % C.len()]
}

/// A chart on f64 axes, as every panel here is.
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// One panel in the figures' common style: caption, margins, label areas and a mesh with
/// its axis names; `whole_x` labels the x axis with whole numbers (trials), at most that
/// many.
fn panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    (x, x_desc): (Range<f64>, &str),
    (y, y_desc): (Range<f64>, &str),
    whole_x: Option<usize>,
) -> Result<Chart<'a, DB>, String> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x, y)
        .map_err(e)?;
    let whole = |v: &f64| format!("{v:.0}");
    let mut mesh = chart.configure_mesh();
    mesh.label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .x_desc(x_desc)
        .y_desc(y_desc);
    if let Some(n) = whole_x {
        mesh.x_labels(n).x_label_formatter(&whole);
    }
    mesh.draw().map_err(e)?;
    Ok(chart)
}

/// Draws the legend of the series labelled so far.
fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE)
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(e)
}

/// The legend mark of a line drawn in `c`.
fn line_mark(c: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
}

/// A white page with `title` on top in `size` points: what every figure draws on.
fn page<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    size: u32,
) -> Result<DrawingArea<DB, Shift>, String> {
    root.fill(&WHITE).map_err(e)?;
    root.titled(title, ("sans-serif", size)).map_err(e)
}

/// `pts` as a solid line in `c`, in the legend as `label` when there is one.
fn line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    pts: &[(f64, f64)],
    c: RGBColor,
    label: Option<String>,
) -> Result<(), String> {
    let series = chart
        .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
        .map_err(e)?;
    if let Some(label) = label {
        series.label(label).legend(line_mark(c));
    }
    Ok(())
}

/// A filled dot in `c` at each of `pts` (the trials of a trend).
fn dots<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    pts: &[(f64, f64)],
    c: RGBColor,
) -> Result<(), String> {
    chart
        .draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled())))
        .map_err(e)?;
    Ok(())
}

/// One muscle shown in the length-and-tension figure.
#[derive(Debug, Clone)]
pub struct FeaturedMuscle {
    pub name: String,
    /// "antagonist" or "agonist": its role where the first motion loads it most.
    pub role: &'static str,
}

/// One motion's curves of the featured muscles, aligned with `t_s`.
#[derive(Debug, Clone)]
pub struct MotionCurves {
    pub trial: u32,
    /// Time after the motion's start, s.
    pub t_s: Vec<f64>,
    /// Per muscle: reference length minus the first motion's initial reference, mm.
    pub ref_mm: Vec<Vec<f64>>,
    /// Per muscle: measured length minus the same baseline, mm.
    pub measured_mm: Vec<Vec<f64>>,
    /// Per muscle: measured tension, N.
    pub tension_n: Vec<Vec<f64>>,
}

/// Experiment 1, the paper's "Transition of muscle length and tension": one column per
/// motion, lengths (reference dashed, measured solid) above tensions, on shared axes.
#[derive(Debug, Clone)]
pub struct LengthTension {
    pub muscles: Vec<FeaturedMuscle>,
    pub motions: Vec<MotionCurves>,
}

impl Figure for LengthTension {
    fn size(&self) -> (u32, u32) {
        (560 * self.motions.len().max(1) as u32 + 40, 860)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let root = page(root, "Transition of muscle length and tension", 26)?;
        let cols = self.motions.len().max(1);
        let panels = root.split_evenly((2, cols));
        let t_range = range_of(self.motions.iter().flat_map(|m| m.t_s.iter().copied()));
        let l_range = range_of(self.motions.iter().flat_map(|m| {
            m.ref_mm
                .iter()
                .chain(&m.measured_mm)
                .flat_map(|v| v.iter().copied())
        }));
        let t_max = self
            .motions
            .iter()
            .flat_map(|m| m.tension_n.iter().flatten().copied())
            .filter(|v| v.is_finite())
            .fold(1.0f64, f64::max);
        for (k, m) in self.motions.iter().enumerate() {
            let mut chart = panel(
                &panels[k],
                &format!("motion {}: muscle length (dashed: reference)", m.trial),
                (t_range.clone(), "time, s"),
                (with_legend_room(l_range.clone()), "length change, mm"),
                None,
            )?;
            for (i, muscle) in self.muscles.iter().enumerate() {
                let c = colour(i);
                let pts = |v: &[f64]| {
                    m.t_s
                        .iter()
                        .copied()
                        .zip(v.iter().copied())
                        .collect::<Vec<_>>()
                };
                if let Some(r) = m.ref_mm.get(i) {
                    chart
                        .draw_series(DashedLineSeries::new(pts(r), 8, 5, c.stroke_width(1)))
                        .map_err(e)?;
                }
                if let Some(l) = m.measured_mm.get(i) {
                    let label = format!("{} ({})", muscle.name, muscle.role);
                    line(&mut chart, &pts(l), c, Some(label))?;
                }
            }
            legend(&mut chart, SeriesLabelPosition::UpperRight)?;

            let mut chart = panel(
                &panels[cols + k],
                &format!("motion {}: muscle tension", m.trial),
                (t_range.clone(), "time, s"),
                (with_legend_room(0.0..t_max * 1.05), "tension, N"),
                None,
            )?;
            for (i, muscle) in self.muscles.iter().enumerate() {
                let c = colour(i);
                if let Some(t) = m.tension_n.get(i) {
                    let pts: Vec<(f64, f64)> =
                        m.t_s.iter().copied().zip(t.iter().copied()).collect();
                    let label = format!("{} ({})", muscle.name, muscle.role);
                    line(&mut chart, &pts, c, Some(label))?;
                }
            }
            legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        Ok(())
    }
}

/// One swing's racket-face and shuttle positions in the base frame, m.
#[derive(Debug, Clone)]
pub struct SwingPaths {
    /// "swing 2 (hit)" and the like.
    pub label: String,
    pub truth_racket: Vec<[f64; 3]>,
    pub truth_shuttle: Vec<[f64; 3]>,
    /// Vision's valid observations.
    pub vision_racket: Vec<[f64; 3]>,
    pub vision_shuttle: Vec<[f64; 3]>,
    /// The true racket face centre at the planned hit time, m.
    pub racket_at_hit: Option<[f64; 3]>,
}

/// Experiment 2: racket face and shuttle, truth (lines) and vision (dots), one row per
/// swing, x-z and x-y projections on shared axes.
#[derive(Debug, Clone)]
pub struct Trajectories {
    pub swings: Vec<SwingPaths>,
}

impl Figure for Trajectories {
    fn size(&self) -> (u32, u32) {
        (1200, 380 * self.swings.len().max(1) as u32 + 50)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let root = page(
            root,
            "Racket face and shuttle around the planned hit: truth (lines) and vision (dots)",
            24,
        )?;
        let panels = root.split_evenly((self.swings.len().max(1), 2));
        let all = |axis: usize| {
            range_of(self.swings.iter().flat_map(move |s| {
                s.truth_racket
                    .iter()
                    .chain(&s.truth_shuttle)
                    .chain(&s.vision_racket)
                    .chain(&s.vision_shuttle)
                    .map(move |p| p[axis])
            }))
        };
        let (x, y, z) = (all(0), all(1), all(2));
        for (k, s) in self.swings.iter().enumerate() {
            for (col, (axis, range, name)) in [(2usize, z.clone(), "z"), (1, y.clone(), "y")]
                .into_iter()
                .enumerate()
            {
                let mut chart = panel(
                    &panels[2 * k + col],
                    &format!("{}: x-{name}", s.label),
                    (x.clone(), "x, m"),
                    (with_legend_room(range), &format!("{name}, m")),
                    None,
                )?;
                let proj = |v: &[[f64; 3]]| v.iter().map(|p| (p[0], p[axis])).collect::<Vec<_>>();
                for (i, (truth, vision, what)) in [
                    (&s.truth_racket, &s.vision_racket, "racket face"),
                    (&s.truth_shuttle, &s.vision_shuttle, "shuttle"),
                ]
                .into_iter()
                .enumerate()
                {
                    let c = colour(i + 2);
                    // Darker dots of the same hue: vision beside its truth.
                    let d = RGBColor(c.0 / 2, c.1 / 2, c.2 / 2);
                    let truth = proj(truth);
                    line(&mut chart, &truth, c, Some(format!("{what}, truth")))?;
                    // Open rings every 50 ms: a still (hanging) shuttle is a point.
                    chart
                        .draw_series(
                            truth
                                .iter()
                                .step_by(10)
                                .map(|&p| Circle::new(p, 5, c.stroke_width(1))),
                        )
                        .map_err(e)?;
                    chart
                        .draw_series(
                            proj(vision)
                                .into_iter()
                                .map(|p| Circle::new(p, 3, d.filled())),
                        )
                        .map_err(e)?
                        .label(format!("{what}, vision"))
                        .legend(move |(x, y)| Circle::new((x + 10, y), 3, d.filled()));
                }
                if let Some(p) = s.racket_at_hit {
                    let p = (p[0], p[axis]);
                    chart
                        .draw_series(std::iter::once(Cross::new(p, 7, BLACK.stroke_width(2))))
                        .map_err(e)?
                        .label("racket face at the planned hit time")
                        .legend(|(x, y)| Cross::new((x + 10, y), 5, BLACK.stroke_width(2)));
                }
                legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
            }
        }
        Ok(())
    }
}

/// One swing's tensions over time: (time after the start s, largest antagonist tension N,
/// mean agonist tension N).
#[derive(Debug, Clone)]
pub struct SwingTension {
    pub label: String,
    pub series: Vec<(f64, f64, f64)>,
}

/// Experiment 2: tensions per swing, overlaid: the largest antagonist tension and the mean
/// agonist tension over time.
#[derive(Debug, Clone)]
pub struct SwingTensions {
    pub swings: Vec<SwingTension>,
}

impl Figure for SwingTensions {
    fn size(&self) -> (u32, u32) {
        (1200, 480)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let root = page(root, "Muscle tension per swing", 24)?;
        let panels = root.split_evenly((1, 2));
        let t = range_of(
            self.swings
                .iter()
                .flat_map(|s| s.series.iter().map(|p| p.0)),
        );
        let top = self
            .swings
            .iter()
            .flat_map(|s| s.series.iter().flat_map(|p| [p.1, p.2]))
            .filter(|v| v.is_finite())
            .fold(1.0f64, f64::max);
        for (col, title) in [
            (0usize, "largest antagonist tension"),
            (1, "mean agonist tension"),
        ] {
            let mut chart = panel(
                &panels[col],
                title,
                (t.clone(), "time, s"),
                (with_legend_room(0.0..top * 1.05), "tension, N"),
                None,
            )?;
            for (i, s) in self.swings.iter().enumerate() {
                let c = colour(i);
                let pts: Vec<(f64, f64)> = s
                    .series
                    .iter()
                    .map(|p| (p.0, if col == 0 { p.1 } else { p.2 }))
                    .collect();
                line(&mut chart, &pts, c, Some(s.label.clone()))?;
            }
            legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        Ok(())
    }
}

/// A trial's number and tensions.
pub type TrialTensions = (u32, RoleTensions);

/// The per-trial numbers over the trials, to see whether the corrections converge.
#[derive(Debug, Clone)]
pub struct Trend {
    /// "motion" or "swing".
    pub trial_name: &'static str,
    /// Per trial: its number and tensions.
    pub tensions: Vec<TrialTensions>,
    /// What the right panel shows, with its unit.
    pub error_name: &'static str,
    /// Per trial with a value: (trial, value in the unit of `error_name`).
    pub error: Vec<(u32, f64)>,
}

impl Figure for Trend {
    fn size(&self) -> (u32, u32) {
        (1200, 480)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let title = format!("Per {}: do the corrections converge?", self.trial_name);
        let root = page(root, &title, 24)?;
        let panels = root.split_evenly((1, 2));
        let last = self.tensions.iter().map(|t| t.0).max().unwrap_or(1).max(2);
        let x = 0.8..f64::from(last) + 0.2;
        let top = self
            .tensions
            .iter()
            .flat_map(|t| t.1.values())
            .filter(|v| v.is_finite())
            .fold(1.0f64, f64::max);
        let ticks = Some((last as usize).min(20));
        let mut chart = panel(
            &panels[0],
            "tension",
            (x.clone(), self.trial_name),
            (with_legend_room(0.0..top * 1.05), "tension, N"),
            ticks,
        )?;
        let names = ["antagonist peak", "antagonist mean", "agonist mean"];
        for (i, name) in names.into_iter().enumerate() {
            let c = colour(i);
            let value = |t: &TrialTensions| t.1.values()[i];
            let pts: Vec<(f64, f64)> = self
                .tensions
                .iter()
                .map(|t| (f64::from(t.0), value(t)))
                .collect();
            line(&mut chart, &pts, c, Some(name.into()))?;
            dots(&mut chart, &pts, c)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;

        let top = self
            .error
            .iter()
            .map(|p| p.1)
            .filter(|v| v.is_finite())
            .fold(1e-3f64, f64::max);
        let mut chart = panel(
            &panels[1],
            self.error_name,
            (x, self.trial_name),
            (0.0..top * 1.15, self.error_name),
            ticks,
        )?;
        let c = colour(3);
        let pts: Vec<(f64, f64)> = self.error.iter().map(|p| (f64::from(p.0), p.1)).collect();
        line(&mut chart, &pts, c, None)?;
        dots(&mut chart, &pts, c)?;
        Ok(())
    }
}

/// What a sweep panel puts on its x axis.
type PointX = fn(&SweepPoint) -> Option<f64>;

/// One robot of a sweep.
#[derive(Debug, Clone, Copy)]
pub struct SweepPoint {
    /// Swing 1's miss distance, mm (0 = hit).
    pub planned_miss_mm: Option<f64>,
    /// The robot's model error (RMS tendon-length error at the hit pose), mm.
    pub model_error_mm: Option<f64>,
    /// The first swing that hit; None = none did.
    pub first_hit_swing: Option<u32>,
    pub experiment1_met: bool,
}

/// A sweep's outcomes: the first swing that hit (swings + 1 = never) against the planned
/// swing's miss (left) and the model error (right); green where experiment 1 was met, red
/// where not.
#[derive(Debug, Clone)]
pub struct SweepOutcomes {
    /// Swings per run.
    pub swings: u32,
    pub points: Vec<SweepPoint>,
}

impl Figure for SweepOutcomes {
    fn size(&self) -> (u32, u32) {
        (1100, 460)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let root = page(
            root,
            "First swing that hits (top row: none); green = experiment 1 met",
            20,
        )?;
        let panels = root.split_evenly((1, 2));
        let never = f64::from(self.swings + 1);
        let y = |p: &SweepPoint| p.first_hit_swing.map_or(never, f64::from);
        let xs: [(&str, PointX); 2] = [
            ("planned swing's miss, mm", |p| p.planned_miss_mm),
            ("model error (RMS tendon length at the hit pose), mm", |p| {
                p.model_error_mm
            }),
        ];
        for (area, (desc, x)) in panels.iter().zip(xs) {
            let range = range_of(self.points.iter().filter_map(x));
            let mut chart = panel(
                area,
                "",
                (range, desc),
                (0.5..never + 0.5, "first hit swing"),
                None,
            )?;
            for (met, c) in [(true, colour(1)), (false, colour(0))] {
                let pts: Vec<(f64, f64)> = self
                    .points
                    .iter()
                    .filter(|p| p.experiment1_met == met)
                    .filter_map(|p| Some((x(p)?, y(p))))
                    .collect();
                dots(&mut chart, &pts, c)?;
            }
        }
        Ok(())
    }
}
