//! PNG plots for seebelow experiments.
//!
//! * [`plot_estimate`]: a sampler's estimate over the surface grid, a heat map in the grid's
//!   plane frame (mm) with a colour bar and the palpated cells marked (hits and misses).
//! * [`plot_waypoints`]: palpation waypoints in three projected views (x–y, x–z, y–z; mm)
//!   over the ground-truth surface (area-sampled points) and the reconstruction (mesh edges).
//! * [`plot_sweep`]: the F-score of each variant of a sweep, every trial and the mean ± one
//!   standard deviation.
//!
//! Every plot is a PNG file. Text uses DejaVu Sans, shipped in `fonts/` (Bitstream Vera licence, `fonts/LICENSE-DejaVu.txt`)
//! and registered with plotters on first use. Inputs are in SI units (m, N/m); axes show mm.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

/// The plotting library, for callers of [`render`].
pub use plotters;

use std::collections::HashSet;
use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use seebelow_geometry::mesh::validate_mesh;
use seebelow_geometry::sample::sample_surface;
use seebelow_sdk::{CellEstimate, Grid, Mesh, Vec3};
use thiserror::Error;

/// The embedded font (DejaVu Sans).
static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
/// The family name every text style of this crate uses.
const FAMILY: &str = "sans-serif";

/// Colour of hit markers.
const HIT: RGBColor = RGBColor(230, 30, 30);

/// Points drawn from the ground-truth surface in [`plot_waypoints`].
pub const GROUND_TRUTH_SAMPLES: usize = 3000;

/// What can go wrong while plotting.
#[derive(Debug, Error)]
pub enum PlotError {
    /// The data cannot be plotted as given.
    #[error("invalid plot input: {0}")]
    Input(String),
    /// The embedded font could not be registered.
    #[error("font registration failed: {0}")]
    Font(String),
    /// Drawing or writing the file failed.
    #[error("{path}: drawing failed: {reason}")]
    Draw {
        /// The output file.
        path: String,
        /// The backend's message.
        reason: String,
    },
}

/// Result of a plot.
pub type PlotResult<T> = Result<T, PlotError>;

/// Which field of the sampler's estimate [`plot_estimate`] shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EstimateField {
    /// Posterior mean of stiffness (N/m).
    Mean,
    /// Probability that the cell is tumor, in [0, 1].
    PTumor,
}

impl EstimateField {
    fn label(self) -> &'static str {
        match self {
            EstimateField::Mean => "posterior mean stiffness (N/m)",
            EstimateField::PTumor => "P(tumor)",
        }
    }
    fn value(self, e: &CellEstimate) -> f64 {
        match self {
            EstimateField::Mean => e.mean,
            EstimateField::PTumor => e.p_tumor,
        }
    }
}

/// Registers the embedded font once (for every style the plots use).
pub fn ensure_font() -> PlotResult<()> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            register_font(FAMILY, style, FONT).map_err(|_| "invalid TrueType data".to_string())?;
        }
        Ok(())
    })
    .clone()
    .map_err(PlotError::Font)
}

fn draw_err(path: &Path) -> impl Fn(String) -> PlotError + '_ {
    move |reason| PlotError::Draw {
        path: path.display().to_string(),
        reason,
    }
}

/// Runs `draw` on a bitmap of `size` pixels and writes it to `path` as PNG.
pub fn render<F>(path: &Path, size: (u32, u32), draw: F) -> PlotResult<()>
where
    F: FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
{
    ensure_font()?;
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw(&root)
            .and_then(|()| root.present().map_err(|e| e.to_string()))
            .map_err(draw_err(path))?;
    }
    write_png(path, size, &rgb).map_err(draw_err(path))
}

/// Writes 8-bit RGB pixels as a PNG file.
fn write_png(path: &Path, (width, height): (u32, u32), rgb: &[u8]) -> Result<(), String> {
    let file = std::fs::File::create(path).map_err(|e| e.to_string())?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    writer.write_image_data(rgb).map_err(|e| e.to_string())?;
    writer.finish().map_err(|e| e.to_string())
}

/// Viridis colour at `t` in [0, 1] (piecewise linear through 9 anchors).
pub fn viridis(t: f64) -> RGBColor {
    const ANCHORS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 45, 123),
        (59, 82, 139),
        (44, 114, 142),
        (33, 145, 140),
        (40, 174, 128),
        (94, 201, 98),
        (170, 220, 50),
        (253, 231, 37),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (ANCHORS.len() - 1) as f64;
    let i = (x.floor() as usize).min(ANCHORS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (ANCHORS[i], ANCHORS[i + 1]);
    let mix = |p: u8, q: u8| (p as f64 + f * (q as f64 - p as f64)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn text(size: f64) -> TextStyle<'static> {
    (FAMILY, size).into_font().into()
}

fn check_finite(what: &str, points: &[Vec3]) -> PlotResult<()> {
    match points.iter().position(|p| !p.is_finite()) {
        Some(i) => Err(PlotError::Input(format!("{what} {i} is not finite"))),
        None => Ok(()),
    }
}

/// Plots a sampler's estimate over the grid (see the crate docs) to `path`.
///
/// `estimate` has one entry per grid cell; `palpated` lists `(cell index, hit)` pairs. Masked
/// cells (`valid = 0`) and non-finite estimates are drawn grey. `Mean` is coloured over the
/// range of the finite valid values, `PTumor` over [0, 1].
pub fn plot_estimate(
    path: impl AsRef<Path>,
    grid: &Grid,
    estimate: &[CellEstimate],
    palpated: &[(u32, bool)],
    what: EstimateField,
) -> PlotResult<()> {
    let path = path.as_ref();
    let info = grid.info;
    if info.nu == 0 || info.nv == 0 || grid.cells.len() != info.len() {
        return Err(PlotError::Input(format!(
            "grid of {} × {} cells holds {} cells",
            info.nu,
            info.nv,
            grid.cells.len()
        )));
    }
    if !(info.dx.is_finite() && info.dx > 0.0 && info.dy.is_finite() && info.dy > 0.0) {
        return Err(PlotError::Input(format!(
            "grid spacing {} × {} m is not positive",
            info.dx, info.dy
        )));
    }
    if estimate.len() != grid.cells.len() {
        return Err(PlotError::Input(format!(
            "{} estimates for {} grid cells",
            estimate.len(),
            grid.cells.len()
        )));
    }
    if let Some((c, _)) = palpated
        .iter()
        .find(|(c, _)| *c as usize >= grid.cells.len())
    {
        return Err(PlotError::Input(format!(
            "palpated cell {c} is outside the grid's {} cells",
            grid.cells.len()
        )));
    }
    let values: Vec<Option<f64>> = grid
        .cells
        .iter()
        .zip(estimate)
        .map(|(c, e)| {
            let v = what.value(e);
            (c.valid != 0 && v.is_finite()).then_some(v)
        })
        .collect();
    let (lo, hi) = match what {
        EstimateField::PTumor => (0.0, 1.0),
        EstimateField::Mean => {
            let (lo, hi) = values
                .iter()
                .flatten()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                    (a.min(v), b.max(v))
                });
            if !lo.is_finite() {
                (0.0, 1.0)
            } else if hi - lo <= 0.0 {
                (lo - 0.5, hi + 0.5)
            } else {
                (lo, hi)
            }
        }
    };
    let (dx, dy) = (info.dx * 1e3, info.dy * 1e3);
    let x_range = -0.5 * dx..(info.nu as f64 - 0.5) * dx;
    let y_range = -0.5 * dy..(info.nv as f64 - 0.5) * dy;
    let n_hits = palpated.iter().filter(|(_, h)| *h).count();
    let n_miss = palpated.len() - n_hits;
    let title = format!(
        "Sampler estimate: {} ({} palpations, {n_hits} hits)",
        what.label(),
        palpated.len()
    );
    let draw = |root: &DrawingArea<BitMapBackend<'_>, Shift>| -> Result<(), String> {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let (main, bar) = root.split_horizontally(root.dim_in_pixel().0 as i32 - 150);
        let mut chart = ChartBuilder::on(&main)
            .caption(&title, text(24.0))
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(60)
            .build_cartesian_2d(x_range.clone(), y_range.clone())
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("u: grid plane x (mm)")
            .y_desc("v: grid plane y (mm)")
            .label_style(text(15.0))
            .axis_desc_style(text(17.0))
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(values.iter().enumerate().map(|(i, v)| {
                let (u, w) = info.uv(i as u32);
                let (x, y) = (u as f64 * dx, w as f64 * dy);
                let colour = match v {
                    Some(v) => viridis((v - lo) / (hi - lo)).filled(),
                    None => RGBColor(215, 215, 215).filled(),
                };
                Rectangle::new(
                    [(x - 0.5 * dx, y - 0.5 * dy), (x + 0.5 * dx, y + 0.5 * dy)],
                    colour,
                )
            }))
            .map_err(|e| e.to_string())?;
        let at = |c: u32| {
            let (u, w) = info.uv(c);
            (u as f64 * dx, w as f64 * dy)
        };
        let marker =
            ((dx.min(dy) / (x_range.end - x_range.start)) * 700.0 * 0.35).clamp(3.0, 9.0) as i32;
        let misses = palpated.iter().filter(|(_, h)| !*h).map(|(c, _)| at(*c));
        chart
            .draw_series(
                misses
                    .clone()
                    .map(|p| Circle::new(p, marker, BLACK.stroke_width(4))),
            )
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(misses.map(|p| Circle::new(p, marker, WHITE.stroke_width(2))))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(
                palpated
                    .iter()
                    .filter(|(_, h)| *h)
                    .map(|(c, _)| TriangleMarker::new(at(*c), marker + 1, HIT.filled())),
            )
            .map_err(|e| e.to_string())?;
        // Legend above the colour bar, outside the map.
        bar.draw(&Circle::new((18, 16), 6, BLACK.stroke_width(4)))
            .map_err(|e| e.to_string())?;
        bar.draw(&Circle::new((18, 16), 6, WHITE.stroke_width(2)))
            .map_err(|e| e.to_string())?;
        bar.draw(&Text::new(format!("miss ({n_miss})"), (32, 7), text(16.0)))
            .map_err(|e| e.to_string())?;
        bar.draw(&TriangleMarker::new((18, 42), 7, HIT.filled()))
            .map_err(|e| e.to_string())?;
        bar.draw(&Text::new(format!("hit ({n_hits})"), (32, 33), text(16.0)))
            .map_err(|e| e.to_string())?;

        // Colour bar.
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(70)
            .margin_bottom(62)
            .margin_right(12)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(|e| e.to_string())?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(what.label())
            .label_style(text(14.0))
            .axis_desc_style(text(15.0))
            .draw()
            .map_err(|e| e.to_string())?;
        let steps = 100;
        cb.draw_series((0..steps).map(|k| {
            let a = lo + (hi - lo) * k as f64 / steps as f64;
            let b = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                viridis((k as f64 + 0.5) / steps as f64).filled(),
            )
        }))
        .map_err(|e| e.to_string())?;
        Ok(())
    };
    render(path, (1000, 800), draw)
}

/// Unique undirected edges of a mesh.
fn edges(mesh: &Mesh) -> Vec<(u32, u32)> {
    let mut set = HashSet::with_capacity(mesh.triangles.len() * 2);
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            set.insert((a.min(b), a.max(b)));
        }
    }
    let mut v: Vec<_> = set.into_iter().collect();
    v.sort_unstable();
    v
}

/// Plots waypoints over the ground truth and the reconstruction in three views (see the
/// crate docs) to `path`.
///
/// The ground truth is drawn as [`GROUND_TRUTH_SAMPLES`] area-sampled points (its vertices if
/// it has no triangles), the reconstruction as its mesh edges (its vertices if it has none).
pub fn plot_waypoints(
    path: impl AsRef<Path>,
    waypoints: &[Vec3],
    ground_truth: Option<&Mesh>,
    reconstruction: Option<&Mesh>,
) -> PlotResult<()> {
    let path = path.as_ref();
    check_finite("waypoint", waypoints)?;
    let mut truth_pts = Vec::new();
    if let Some(m) = ground_truth {
        validate_mesh(m).map_err(|e| PlotError::Input(format!("ground truth: {e}")))?;
        truth_pts = if m.triangles.is_empty() {
            m.vertices.clone()
        } else {
            sample_surface(m, GROUND_TRUTH_SAMPLES, 0).unwrap_or_else(|_| m.vertices.clone())
        };
    }
    let mut rec_edges = Vec::new();
    let mut rec_pts = Vec::new();
    if let Some(m) = reconstruction {
        validate_mesh(m).map_err(|e| PlotError::Input(format!("reconstruction: {e}")))?;
        if m.triangles.is_empty() {
            rec_pts = m.vertices.clone();
        } else {
            rec_edges = edges(m)
                .into_iter()
                .map(|(a, b)| (m.vertices[a as usize], m.vertices[b as usize]))
                .collect();
        }
    }
    let all: Vec<Vec3> = waypoints
        .iter()
        .chain(&truth_pts)
        .chain(&rec_pts)
        .copied()
        .chain(rec_edges.iter().flat_map(|(a, b)| [*a, *b]))
        .collect();
    if all.is_empty() {
        return Err(PlotError::Input(
            "nothing to plot: no waypoints, ground truth or reconstruction".into(),
        ));
    }
    let mm = |p: &Vec3| [p.x * 1e3, p.y * 1e3, p.z * 1e3];
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &all {
        let q = mm(p);
        for k in 0..3 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    // One span for every axis (equal scales in all views), at least 1 mm.
    let span = (0..3).map(|k| hi[k] - lo[k]).fold(1.0f64, f64::max) * 1.1;
    let range = |k: usize| {
        let c = 0.5 * (lo[k] + hi[k]);
        c - 0.5 * span..c + 0.5 * span
    };
    let views: [(usize, usize, &str); 3] = [(0, 1, "x–y"), (0, 2, "x–z"), (1, 2, "y–z")];
    let names = ["x (mm)", "y (mm)", "z (mm)"];
    let title = format!(
        "Palpation waypoints ({}) over the ground truth and the reconstruction",
        waypoints.len()
    );
    let truth_colour = RGBColor(150, 150, 150);
    let rec_colour = RGBColor(30, 90, 200);
    let way_colour = RGBColor(220, 40, 30);
    let draw = |root: &DrawingArea<BitMapBackend<'_>, Shift>| -> Result<(), String> {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let root = root.titled(&title, text(24.0)).map_err(|e| e.to_string())?;
        let panels = root.split_evenly((1, 3));
        for (panel, &(a, b, view)) in panels.iter().zip(&views) {
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("{view} view"), text(19.0))
                .margin(10)
                .x_label_area_size(45)
                .y_label_area_size(55)
                .build_cartesian_2d(range(a), range(b))
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc(names[a])
                .y_desc(names[b])
                .label_style(text(14.0))
                .axis_desc_style(text(16.0))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(|e| e.to_string())?;
            let proj = |p: &Vec3| {
                let q = mm(p);
                (q[a], q[b])
            };
            if !truth_pts.is_empty() {
                chart
                    .draw_series(
                        truth_pts
                            .iter()
                            .map(|p| Circle::new(proj(p), 1, truth_colour.filled())),
                    )
                    .map_err(|e| e.to_string())?
                    .label("ground truth (sampled)")
                    .legend(move |(x, y)| Circle::new((x, y), 4, truth_colour.filled()));
            }
            if !rec_edges.is_empty() {
                chart
                    .draw_series(rec_edges.iter().map(|(p, q)| {
                        PathElement::new(vec![proj(p), proj(q)], rec_colour.mix(0.6))
                    }))
                    .map_err(|e| e.to_string())?
                    .label("reconstruction (edges)")
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x - 8, y), (x + 8, y)], rec_colour.stroke_width(2))
                    });
            }
            if !rec_pts.is_empty() {
                chart
                    .draw_series(
                        rec_pts
                            .iter()
                            .map(|p| Cross::new(proj(p), 3, rec_colour.stroke_width(1))),
                    )
                    .map_err(|e| e.to_string())?
                    .label("reconstruction (vertices)")
                    .legend(move |(x, y)| Cross::new((x, y), 4, rec_colour.stroke_width(2)));
            }
            if !waypoints.is_empty() {
                chart
                    .draw_series(LineSeries::new(
                        waypoints.iter().map(proj),
                        way_colour.mix(0.4).stroke_width(1),
                    ))
                    .map_err(|e| e.to_string())?;
                chart
                    .draw_series(
                        waypoints
                            .iter()
                            .map(|p| Circle::new(proj(p), 2, way_colour.filled())),
                    )
                    .map_err(|e| e.to_string())?
                    .label("waypoints (tip centre)")
                    .legend(move |(x, y)| Circle::new((x, y), 4, way_colour.filled()));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(text(13.0))
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    };
    render(path, (1800, 680), draw)
}

/// Mean and sample standard deviation (n − 1; 0 for one value).
pub fn mean_std(values: &[f64]) -> Option<(f64, f64)> {
    if values.is_empty() {
        return None;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let std = if values.len() > 1 {
        (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    Some((mean, std))
}

/// Plots the F-score of each variant of a sweep to `path`: every trial as a dot (spread
/// sideways for visibility), the mean as a bar marker with ±1 sample standard deviation.
///
/// F-scores must be finite and in [0, 1]; a variant may have no trials (drawn as a name only).
pub fn plot_sweep(path: impl AsRef<Path>, variants: &[(String, Vec<f64>)]) -> PlotResult<()> {
    plot_sweep_metric(path, "F-score", variants)
}

/// [`plot_sweep`] with the metric named in the title and on the y axis (e.g. "world-frame
/// F-score (r = 3 mm)").
pub fn plot_sweep_metric(
    path: impl AsRef<Path>,
    metric: &str,
    variants: &[(String, Vec<f64>)],
) -> PlotResult<()> {
    let path = path.as_ref();
    if variants.is_empty() {
        return Err(PlotError::Input(
            "a sweep plot needs at least one variant".into(),
        ));
    }
    for (name, scores) in variants {
        if let Some(v) = scores
            .iter()
            .find(|v| !(v.is_finite() && (0.0..=1.0).contains(*v)))
        {
            return Err(PlotError::Input(format!(
                "variant `{name}` has F-score {v}, outside [0, 1]"
            )));
        }
    }
    let n = variants.len();
    let names: Vec<String> = variants.iter().map(|(s, _)| s.clone()).collect();
    let trials: usize = variants.iter().map(|(_, s)| s.len()).sum();
    let title = format!("{metric} per variant ({n} variants, {trials} trials)");
    let width = (260 + 190 * n as u32).clamp(700, 3000);
    let trial_colour = RGBColor(60, 120, 200);
    let mean_colour = RGBColor(200, 40, 30);
    let draw = |root: &DrawingArea<BitMapBackend<'_>, Shift>| -> Result<(), String> {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(root)
            .caption(&title, text(24.0))
            .margin(15)
            .x_label_area_size(60)
            .y_label_area_size(65)
            .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..1.05)
            .map_err(|e| e.to_string())?;
        let label = |x: &f64| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < n {
                names[i as usize].clone()
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n + 1)
            .x_label_formatter(&label)
            .y_labels(12)
            .x_desc("variant")
            .y_desc(metric)
            .label_style(text(15.0))
            .axis_desc_style(text(17.0))
            .draw()
            .map_err(|e| e.to_string())?;
        let dots: Vec<(f64, f64)> = variants
            .iter()
            .enumerate()
            .flat_map(|(i, (_, s))| {
                let m = s.len();
                s.iter().enumerate().map(move |(k, v)| {
                    // Spread the trials over ±0.25 of the slot, in trial order.
                    let off = if m > 1 {
                        -0.25 + 0.5 * k as f64 / (m - 1) as f64
                    } else {
                        0.0
                    };
                    (i as f64 + off, *v)
                })
            })
            .collect();
        chart
            .draw_series(
                dots.iter()
                    .map(|&p| Circle::new(p, 4, trial_colour.mix(0.7).filled())),
            )
            .map_err(|e| e.to_string())?
            .label("trial")
            .legend(move |(x, y)| Circle::new((x, y), 4, trial_colour.filled()));
        let stats: Vec<(usize, f64, f64)> = variants
            .iter()
            .enumerate()
            .filter_map(|(i, (_, s))| mean_std(s).map(|(m, sd)| (i, m, sd)))
            .collect();
        // Error bars: a vertical line from mean − std to mean + std with caps (clipped to [0, 1]).
        let bar = |i: usize, m: f64, sd: f64| {
            let (x, lo, hi) = (i as f64, (m - sd).max(0.0), (m + sd).min(1.0));
            let cap = 0.08;
            [
                vec![(x, lo), (x, hi)],
                vec![(x - cap, lo), (x + cap, lo)],
                vec![(x - cap, hi), (x + cap, hi)],
            ]
        };
        chart
            .draw_series(stats.iter().flat_map(|&(i, m, sd)| {
                bar(i, m, sd)
                    .into_iter()
                    .map(|p| PathElement::new(p, mean_colour.stroke_width(3)))
            }))
            .map_err(|e| e.to_string())?
            .label("mean ± std")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x - 8, y), (x + 8, y)], mean_colour.stroke_width(3))
            });
        chart
            .draw_series(
                stats
                    .iter()
                    .map(|&(i, m, _)| Circle::new((i as f64, m), 6, mean_colour.filled())),
            )
            .map_err(|e| e.to_string())?;
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(text(15.0))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(|e| e.to_string())?;
        Ok(())
    };
    render(path, (width, 650), draw)
}
