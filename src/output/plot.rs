//! Plots of the compare sweep, as SVG and PNG (`plotters`): error against time on log–log
//! axes with one curve per estimator (path tracing's over its paths per point), and time
//! against r = Δx/d (the paper's Figure 6).
//! Text uses DejaVu Sans from the system (Debian: fonts-dejavu-core), registered once.

use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

const FONT_FILES: [&str; 2] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Registers the font with plotters; Err names what is missing.
fn font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let bytes = FONT_FILES
                .iter()
                .find_map(|f| std::fs::read(f).ok())
                .ok_or_else(|| format!("no DejaVu Sans font for the plots' text (looked for {}); apt-get install fonts-dejavu-core", FONT_FILES.join(", ")))?;
            // plotters keeps registered fonts for the program's life.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).map_err(|_| "the DejaVu Sans font file is unreadable".to_string())
        })
        .clone()
}

/// One sweep configuration, as the plots need it.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotRow {
    /// The curve the row belongs to.
    pub method: String,
    /// A DETP method (plotted against r), not a peer.
    pub detp: bool,
    /// Photons, or paths per point for path tracing: each curve joins the least-error
    /// configuration at each budget.
    pub budget: u64,
    pub seconds: f64,
    /// Weighted relative RMSE against the reference.
    pub error: f64,
    pub reference_noise: f64,
    pub r: f64,
}

const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
    RGBColor(127, 127, 127),
];

type PlotError = Box<dyn std::error::Error>;

fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return 0.1..1.0;
    }
    (lo / 1.5)..(hi * 1.5)
}

fn error_vs_time<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    rows: &[PlotRow],
    title: &str,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let x = log_range(rows.iter().map(|r| r.seconds));
    let y = log_range(
        rows.iter()
            .map(|r| r.error)
            .chain(rows.iter().map(|r| r.reference_noise)),
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(x.clone().log_scale(), y.log_scale())?;
    chart
        .configure_mesh()
        .x_desc("wall time (s), tracing and direct light included")
        .y_desc("weighted relative RMSE against the reference")
        .x_label_formatter(&|v| format!("{v:.3}"))
        .y_label_formatter(&|v| format!("{v:.3}"))
        .draw()?;
    let mut methods: Vec<&str> = rows.iter().map(|r| r.method.as_str()).collect();
    methods.sort();
    methods.dedup();
    for (i, method) in methods.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let mine: Vec<&PlotRow> = rows.iter().filter(|r| r.method == *method).collect();
        // The curve: at each budget, the configuration (radius, k) with the least error;
        // every other configuration is a smaller marker.
        let mut best: std::collections::BTreeMap<u64, (f64, f64)> = Default::default();
        for r in &mine {
            let entry = best.entry(r.budget).or_insert((r.seconds, r.error));
            if r.error < entry.1 {
                *entry = (r.seconds, r.error);
            }
        }
        let curve: Vec<(f64, f64)> = best.values().copied().collect();
        chart
            .draw_series(LineSeries::new(curve.clone(), colour.stroke_width(2)))?
            .label(*method)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        chart.draw_series(curve.iter().map(|p| Circle::new(*p, 5, colour.filled())))?;
        chart.draw_series(
            mine.iter()
                .map(|r| Circle::new((r.seconds, r.error), 3, colour.stroke_width(1))),
        )?;
    }
    // The reference's own noise: errors below this line are not resolved by it.
    let mut noise: Vec<f64> = rows.iter().map(|r| r.reference_noise).collect();
    noise.sort_by(f64::total_cmp);
    if let Some(&level) = noise.get(noise.len() / 2) {
        chart
            .draw_series(LineSeries::new(
                vec![(x.start, level), (x.end, level)],
                BLACK.stroke_width(1),
            ))?
            .label("reference noise (its relative standard error)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    root.present()?;
    Ok(())
}

fn time_vs_r<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    rows: &[PlotRow],
    title: &str,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let most = rows
        .iter()
        .filter(|r| r.detp)
        .map(|r| r.budget)
        .max()
        .unwrap_or(0);
    let rows: Vec<&PlotRow> = rows.iter().filter(|r| r.budget == most && r.detp).collect();
    let x = log_range(rows.iter().map(|r| r.r));
    let y = log_range(rows.iter().map(|r| r.seconds));
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(x.log_scale(), y.log_scale())?;
    chart
        .configure_mesh()
        .x_desc("r = Δx / d")
        .y_desc(format!("wall time (s), {most} photons"))
        .x_label_formatter(&|v| format!("{v:.2}"))
        .y_label_formatter(&|v| format!("{v:.3}"))
        .draw()?;
    let mut methods: Vec<&str> = rows.iter().map(|r| r.method.as_str()).collect();
    methods.sort();
    methods.dedup();
    for (i, method) in methods.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let mut points: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.method == *method)
            .map(|r| (r.r, r.seconds))
            .collect();
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))?
            .label(*method)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        chart.draw_series(points.iter().map(|p| Circle::new(*p, 4, colour.filled())))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// Writes `stem.svg` and `stem.png` of one plot kind.
fn both(stem: &Path, draw: &dyn Fn(&Path, bool) -> Result<(), PlotError>) -> Result<(), String> {
    font()?;
    for (ext, svg) in [("svg", true), ("png", false)] {
        let final_path = stem.with_extension(ext);
        // Drawn into a temporary beside the target and renamed: never a half-written plot.
        let name = stem
            .file_name()
            .map_or("plot".into(), |n| n.to_string_lossy().into_owned());
        let temp = stem.with_file_name(format!(".detp-partial-{name}.{ext}"));
        draw(&temp, svg).map_err(|e| format!("{}: {e}", final_path.display()))?;
        std::fs::rename(&temp, &final_path)
            .map_err(|e| format!("{}: {e}", final_path.display()))?;
    }
    Ok(())
}

/// `error-vs-time.{svg,png}` and `time-vs-r.{svg,png}` in `folder`.
pub fn write_plots(folder: &Path, rows: &[PlotRow], scene_name: &str) -> Result<(), String> {
    let size = (900, 620);
    both(&folder.join("error-vs-time"), &|p, svg| {
        let title = format!("{scene_name}: error against time");
        if svg {
            error_vs_time(SVGBackend::new(p, size).into_drawing_area(), rows, &title)
        } else {
            error_vs_time(
                BitMapBackend::new(p, size).into_drawing_area(),
                rows,
                &title,
            )
        }
    })?;
    both(&folder.join("time-vs-r"), &|p, svg| {
        let title = format!("{scene_name}: time against r = Δx/d");
        if svg {
            time_vs_r(SVGBackend::new(p, size).into_drawing_area(), rows, &title)
        } else {
            time_vs_r(
                BitMapBackend::new(p, size).into_drawing_area(),
                rows,
                &title,
            )
        }
    })
}
