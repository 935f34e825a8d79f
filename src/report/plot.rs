//! PNG plots of a closed-loop run in the style of Figs. 6.2-6.6: the tank levels, each
//! fault channel's injected value against its estimate, and the pump flows.
//!
//! Text is drawn with DejaVu Sans (Debian's `fonts-dejavu-core`, installed by
//! `scripts/setup`), loaded once at run time.

use crate::plant::FaultEntry;
use crate::sim::trace::Trace;
use plotters::coord::ranged1d::Ranged;
use plotters::coord::CoordTranslate;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Where the font is looked for.
const FONT_PATHS: [&str; 2] =
    ["/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf", "/usr/share/fonts/dejavu/DejaVuSans.ttf"];

/// A plotting failure.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// No font file was found.
    #[error("no font for the plot labels: install fonts-dejavu-core (looked in {0:?})")]
    NoFont(&'static [&'static str]),
    /// Drawing or writing a PNG failed.
    #[error("drawing {file}: {message}")]
    Draw {
        /// The PNG.
        file: PathBuf,
        /// What failed.
        message: String,
    },
}

fn font() -> Result<(), PlotError> {
    static LOADED: OnceLock<bool> = OnceLock::new();
    let ok = *LOADED.get_or_init(|| {
        FONT_PATHS.iter().find_map(|p| std::fs::read(p).ok()).is_some_and(|bytes| {
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
        })
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::NoFont(&FONT_PATHS))
    }
}

/// A labelled line: name, colour, `(t, value)` points.
type Line = (String, RGBColor, Vec<(f64, f64)>);

/// One panel: a titled chart with a time axis and labelled lines.
struct Panel<'a> {
    title: String,
    y_label: &'a str,
    series: Vec<Line>,
}

/// The largest magnitude a chart draws: larger values are clipped to it, and NaN and
/// infinite ones are left out; the panel's title says how many of each.
const PLOT_LIMIT: f64 = 1e9;

/// `lines` ready to draw: non-finite points dropped, the others clipped to
/// `±`[`PLOT_LIMIT`]; with the counts of both.
fn drawable(lines: &[Line]) -> (Vec<Line>, usize, usize) {
    let (mut skipped, mut clipped) = (0, 0);
    let lines = lines
        .iter()
        .map(|(name, color, data)| {
            let points = data
                .iter()
                .filter(|(x, y)| {
                    let finite = x.is_finite() && y.is_finite();
                    skipped += usize::from(!finite);
                    finite
                })
                .map(|&(x, y)| {
                    clipped += usize::from(y.abs() > PLOT_LIMIT);
                    (x, y.clamp(-PLOT_LIMIT, PLOT_LIMIT))
                })
                .collect();
            (name.clone(), *color, points)
        })
        .collect();
    (lines, skipped, clipped)
}

fn draw(file: &Path, panels: &[Panel], height_each: u32) -> Result<(), PlotError> {
    let err = |e: &dyn std::fmt::Display| PlotError::Draw { file: file.to_path_buf(), message: e.to_string() };
    let root = BitMapBackend::new(file, (1100, height_each * panels.len() as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    for (area, panel) in root.split_evenly((panels.len(), 1)).iter().zip(panels) {
        let (series, skipped, clipped) = drawable(&panel.series);
        let mut title = panel.title.clone();
        if skipped > 0 {
            title += &format!(" ({skipped} non-finite values not drawn)");
        }
        if clipped > 0 {
            title += &format!(" ({clipped} values clipped to ±{PLOT_LIMIT:e})");
        }
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in series.iter().flat_map(|s| s.2.iter()) {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if x0 > x1 {
            continue;
        }
        let pad = ((y1 - y0) * 0.08).max(1e-6);
        let mut chart = ChartBuilder::on(area)
            .caption(&title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1.max(x0 + 1e-9), (y0 - pad)..(y1 + pad))
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(panel.y_label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| err(&e))?;
        let lines = series.iter().map(|(name, color, data)| (name.as_str(), *color, data.as_slice()));
        draw_lines(&mut chart, lines, false, None).map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))
}

/// Draws labelled lines (with a dot at every point if `markers`) on `chart` and their
/// legend box, at `legend` or plotters' default place: the part both kinds of chart share.
fn draw_lines<'a, 'b, X, Y>(
    chart: &mut ChartContext<'b, BitMapBackend<'b>, Cartesian2d<X, Y>>,
    lines: impl Iterator<Item = (&'a str, RGBColor, &'a [(f64, f64)])>,
    markers: bool,
    legend: Option<SeriesLabelPosition>,
) -> Result<(), DrawingAreaErrorKind<<BitMapBackend<'b> as DrawingBackend>::ErrorType>>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    for (name, color, data) in lines {
        chart
            .draw_series(LineSeries::new(data.iter().copied(), color.stroke_width(2)))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        if markers {
            chart.draw_series(data.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
        }
    }
    draw_legend(chart, legend)
}

/// Draws the legend box of `chart`'s labelled series, at `position` or plotters' default
/// place.
fn draw_legend<'b, CT: CoordTranslate>(
    chart: &mut ChartContext<'b, BitMapBackend<'b>, CT>,
    position: Option<SeriesLabelPosition>,
) -> Result<(), DrawingAreaErrorKind<<BitMapBackend<'b> as DrawingBackend>::ErrorType>> {
    let mut labels = chart.configure_series_labels();
    if let Some(position) = position {
        labels.position(position);
    }
    labels.background_style(WHITE.mix(0.8)).border_style(BLACK).label_font(("sans-serif", 14)).draw()
}

/// The frame of a chart of measured figures on all of `root`: the caption, the margin and
/// the axis label areas that [`write_loglog`] and [`write_pairs`] share.
fn figure_frame<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    title: &str,
) -> ChartBuilder<'a, 'b, BitMapBackend<'b>> {
    let mut builder = ChartBuilder::on(root);
    builder.caption(title, ("sans-serif", 20)).margin(16).x_label_area_size(40).y_label_area_size(80);
    builder
}

const COLORS: [RGBColor; 4] =
    [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];

/// The least-squares slope of `ln y` against `ln x` over the finite positive pairs: the
/// growth order of a cost `y ~ x^slope` (the scale studies' fits); `None` with fewer
/// than two such pairs.
pub fn loglog_slope(points: &[(f64, f64)]) -> Option<f64> {
    let p: Vec<(f64, f64)> =
        points.iter().filter(|(x, y)| *x > 0.0 && *y > 0.0 && y.is_finite()).map(|(x, y)| (x.ln(), y.ln())).collect();
    if p.len() < 2 {
        return None;
    }
    let k = p.len() as f64;
    let (mx, my) = (p.iter().map(|q| q.0).sum::<f64>() / k, p.iter().map(|q| q.1).sum::<f64>() / k);
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    Some(sxy / sxx)
}

/// Writes a log-log chart of labelled series of `(x, y)` points to `file` (PNG), one
/// colour and marker line per series: how a cost grows with problem size (the scale
/// study of BENCHMARKS.md). Points with `x <= 0` or `y <= 0` cannot be drawn and are left
/// out; a series left empty is left out of the legend too.
///
/// # Errors
/// [`PlotError`] if the font is missing, no series has a point to draw, or the PNG
/// cannot be written.
pub fn write_loglog(
    file: &Path,
    title: &str,
    axes: (&str, &str),
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<(), PlotError> {
    font()?;
    let err = |e: &dyn std::fmt::Display| PlotError::Draw { file: file.to_path_buf(), message: e.to_string() };
    let drawable: Vec<(&str, Vec<(f64, f64)>)> = series
        .iter()
        .map(|(name, pts)| (name.as_str(), pts.iter().copied().filter(|&(x, y)| x > 0.0 && y > 0.0).collect()))
        .filter(|(_, pts): &(&str, Vec<(f64, f64)>)| !pts.is_empty())
        .collect();
    if drawable.is_empty() {
        return Err(err(&"no series has a positive point to draw"));
    }
    let all = || drawable.iter().flat_map(|(_, pts)| pts.iter());
    let bounds =
        |f: fn(&(f64, f64)) -> f64| all().map(f).fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let ((x0, x1), (y0, y1)) = (bounds(|p| p.0), bounds(|p| p.1));
    let root = BitMapBackend::new(file, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = figure_frame(&root, title)
        // Headroom above the data for the legend (upper right).
        .build_cartesian_2d((x0 / 1.2..x1 * 1.2).log_scale(), (y0 / 2.0..y1 * 100.0).log_scale())
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(axes.0)
        .y_desc(axes.1)
        .x_labels(8)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| err(&e))?;
    let lines = drawable.iter().zip(COLORS.iter().cycle()).map(|((name, pts), &color)| (*name, color, pts.as_slice()));
    draw_lines(&mut chart, lines, true, Some(SeriesLabelPosition::UpperRight)).map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

/// Width (px) of one comparison in [`write_pairs`]: its two bars and its label.
const PAIR_WIDTH: u32 = 170;

/// Writes a bar chart of paired times to `file` (PNG), log scale: per comparison
/// `(name, other, ours, theirs)`, `ours` and `theirs` (seconds) side by side under its name,
/// with `theirs / ours` and the other side's name above the pair (the side-by-side study of
/// BENCHMARKS.md). `names` labels the two bars in the legend. The chart is 1100 px wide,
/// or [`PAIR_WIDTH`] per comparison if that is more.
///
/// # Errors
/// [`PlotError`] if the font is missing, there is nothing to draw (no pair, or a time that
/// is not positive and finite), or the PNG cannot be written.
pub fn write_pairs(
    file: &Path,
    title: &str,
    names: (&str, &str),
    pairs: &[(String, String, f64, f64)],
) -> Result<(), PlotError> {
    font()?;
    let err = |e: &dyn std::fmt::Display| PlotError::Draw { file: file.to_path_buf(), message: e.to_string() };
    let ok = |v: f64| v.is_finite() && v > 0.0;
    if pairs.is_empty() || !pairs.iter().all(|&(_, _, a, b)| ok(a) && ok(b)) {
        return Err(err(&"every pair needs two positive, finite times"));
    }
    let times = || pairs.iter().flat_map(|&(_, _, a, b)| [a, b]);
    let (lo, hi) = times().fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let (floor, n) = (lo / 10.0, pairs.len() as f64);
    // Room for every comparison's label under its bars.
    let width = (PAIR_WIDTH * pairs.len() as u32).max(1100);
    let root = BitMapBackend::new(file, (width, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = figure_frame(&root, title)
        // Headroom above the bars for the ratios and the legend.
        .build_cartesian_2d(0.0..n, (floor..hi * 100.0).log_scale())
        .map_err(|e| err(&e))?;
    let label = |x: &f64| {
        let i = x.floor() as usize;
        match pairs.get(i) {
            Some((name, _, _, _)) if (x - i as f64 - 0.5).abs() < 1e-9 => name.clone(),
            _ => String::new(),
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(2 * pairs.len() + 1)
        .x_label_formatter(&label)
        .y_desc("time (s)")
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| err(&e))?;
    for (side, (name, color)) in [(0.0, (names.0, COLORS[0])), (1.0, (names.1, COLORS[1]))] {
        let bars = pairs.iter().enumerate().map(move |(i, &(_, _, a, b))| {
            let (x, t) = (i as f64 + 0.1 + 0.4 * side, if side == 0.0 { a } else { b });
            Rectangle::new([(x, floor), (x + 0.4, t)], color.filled())
        });
        chart
            .draw_series(bars)
            .map_err(|e| err(&e))?
            .label(name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], color.filled()));
    }
    let ratios = pairs.iter().enumerate().map(|(i, (_, other, a, b))| {
        Text::new(format!("{:.1}x vs {other}", b / a), (i as f64 + 0.12, a.max(*b) * 3.0), ("sans-serif", 14))
    });
    chart.draw_series(ratios).map_err(|e| err(&e))?;
    draw_legend(&mut chart, Some(SeriesLabelPosition::UpperRight)).map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

/// Writes `levels.png` (Fig. 6.2), `faults.png` (Figs. 6.3-6.5: one panel per fault
/// channel, injected against estimated) and `flows.png` (Fig. 6.6) into `dir`; returns
/// the files written.
///
/// # Errors
/// [`PlotError`] if the font is missing or a PNG cannot be written.
pub fn write_plots(trace: &Trace, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    font()?;
    // At most 3000 evenly spaced rows, read once from the trace.
    let step = trace.len().div_ceil(3000).max(1);
    let rows: Vec<_> = trace.rows().step_by(step).collect();
    let series = |f: &dyn Fn(&crate::sim::trace::TraceRow) -> f64| rows.iter().map(|r| (r.t, f(r))).collect::<Vec<_>>();
    let (levels, flows) = rows.first().map_or((0, 0), |r| (r.levels.len(), r.flows.len()));
    let levels = Panel {
        title: "Water levels".into(),
        y_label: "level (cm)",
        series: (0..levels)
            .map(|k| (format!("tank {}", k + 1), COLORS[k % COLORS.len()], series(&|r| r.levels[k] * 100.0)))
            .collect(),
    };
    let flows = Panel {
        title: "Pump flows".into(),
        y_label: "flow (cm³/s)",
        series: (0..flows)
            .map(|k| (format!("pump {}", k + 1), COLORS[k % COLORS.len()], series(&|r| r.flows[k] * 1e6)))
            .collect(),
    };
    let faults: Vec<Panel> = trace
        .channels
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let (unit, scale) = match trace.entries[c] {
                FaultEntry::Sensor => ("fault (cm)", 100.0),
                FaultEntry::Actuator => ("fault (cm³/s)", 1e6),
            };
            Panel {
                title: format!("Fault and its estimate: {name}"),
                y_label: unit,
                series: vec![
                    ("injected".into(), RGBColor(90, 90, 90), series(&|r| r.f_true[c] * scale)),
                    ("estimate".into(), COLORS[0], series(&|r| r.f_hat[c] * scale)),
                ],
            }
        })
        .collect();
    let files = [dir.join("levels.png"), dir.join("faults.png"), dir.join("flows.png")];
    draw(&files[0], &[levels], 420)?;
    draw(&files[1], &faults, 300)?;
    draw(&files[2], &[flows], 420)?;
    trace
        .check()
        .map_err(|e| PlotError::Draw { file: files[0].clone(), message: format!("reading the trace: {e}") })?;
    Ok(files.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::trace::TraceRow;

    /// The slope of a power law is its exponent; unusable pairs are left out.
    #[test]
    fn loglog_slope_is_the_exponent_of_a_power_law() {
        let cube: Vec<(f64, f64)> = [3.0, 6.0, 12.0, 24.0].iter().map(|&x: &f64| (x, 0.5 * x.powi(3))).collect();
        assert!((loglog_slope(&cube).unwrap() - 3.0).abs() < 1e-12);
        let with_bad = [cube.clone(), vec![(48.0, f64::NAN), (0.0, 1.0), (96.0, -1.0)]].concat();
        assert!((loglog_slope(&with_bad).unwrap() - 3.0).abs() < 1e-12);
        assert_eq!(loglog_slope(&cube[..1]), None);
    }

    /// A short synthetic trace plots into three PNG files of the expected size.
    #[test]
    fn writes_three_pngs() {
        let mut trace = Trace::new(
            vec!["tank1.sensor".into(), "tank1.actuator".into()],
            vec![FaultEntry::Sensor, FaultEntry::Actuator],
            0.024,
        );
        for i in 0..500 {
            trace.push(TraceRow {
                t: i as f64 * 0.1,
                k: i as u64,
                j: 0,
                levels: vec![0.3, 0.2, 0.25 + 1e-4 * i as f64],
                flows: vec![2e-5, 5e-5],
                f_true: vec![if i > 200 { 0.07 } else { 0.0 }, 0.0],
                f_hat: vec![if i > 210 { 0.069 } else { 0.001 }, 1e-7],
                fresh: vec![true, true],
            });
        }
        let dir = std::env::temp_dir().join(format!("wncs-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let files = write_plots(&trace, &dir).unwrap();
        for (f, height) in files.iter().zip([420u32, 600, 420]) {
            let bytes = std::fs::read(f).unwrap();
            assert_eq!(&bytes[1..4], b"PNG", "{}", f.display());
            let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
            assert_eq!(h, height, "{}", f.display());
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Non-finite and absurd values (a diverged estimator) are left out or clipped, counted,
    /// and the plots are still written: plotters' axis code never sees an infinite range.
    #[test]
    fn non_finite_and_huge_values_are_skipped_or_clipped() {
        let data = vec![(0.0, 1.0), (1.0, f64::NAN), (2.0, f64::INFINITY), (3.0, 1e304), (4.0, -1e300)];
        let (lines, skipped, clipped) = drawable(&[("x".into(), COLORS[0], data)]);
        assert_eq!((skipped, clipped), (2, 2));
        assert_eq!(lines[0].2, vec![(0.0, 1.0), (3.0, PLOT_LIMIT), (4.0, -PLOT_LIMIT)]);
        let mut trace = Trace::new(vec!["tank1.sensor".into()], vec![FaultEntry::Sensor], 0.1);
        for i in 0..50 {
            trace.push(TraceRow {
                t: i as f64 * 0.1,
                k: i as u64,
                j: 0,
                levels: vec![if i > 10 { f64::NAN } else { 0.3 }],
                flows: vec![f64::INFINITY],
                f_true: vec![0.0],
                f_hat: vec![1e300 * i as f64],
                fresh: vec![true],
            });
        }
        let dir = std::env::temp_dir().join(format!("wncs-plot-nan-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(write_plots(&trace, &dir).unwrap().len(), 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A log-log chart is written; with nothing positive to draw it is an error naming the
    /// file, not an empty picture.
    #[test]
    fn loglog_writes_a_png_and_refuses_an_empty_chart() {
        let file = std::env::temp_dir().join(format!("wncs-loglog-{}.png", std::process::id()));
        let cubic: Vec<(f64, f64)> = [3.0, 6.0, 12.0].iter().map(|&n: &f64| (n, 1e-6 * n.powi(3))).collect();
        let series = vec![("cubic".to_string(), cubic), ("none".to_string(), vec![(0.0, 1.0)])];
        write_loglog(&file, "growth", ("N", "s"), &series).unwrap();
        let bytes = std::fs::read(&file).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 900);
        std::fs::remove_file(&file).unwrap();
        let e = write_loglog(&file, "growth", ("N", "s"), &series[1..]).unwrap_err();
        assert!(e.to_string().contains(&*file.to_string_lossy()), "{e}");
        assert!(!file.exists());
    }

    /// A chart of paired times is written (1100 px wide, wider for more than 6 pairs); a
    /// time that is not positive is an error naming the file, and nothing is written.
    #[test]
    fn pairs_write_a_png_and_refuse_a_non_positive_time() {
        let file = std::env::temp_dir().join(format!("wncs-pairs-{}.png", std::process::id()));
        let mut pairs = vec![("step".to_string(), "numpy".to_string(), 3.4e-6, 4.0e-4)];
        write_pairs(&file, "side by side", ("wncs", "theirs"), &pairs).unwrap();
        let bytes = std::fs::read(&file).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 1100);
        std::fs::remove_file(&file).unwrap();
        let nine = vec![pairs[0].clone(); 9];
        write_pairs(&file, "side by side", ("wncs", "theirs"), &nine).unwrap();
        let bytes = std::fs::read(&file).unwrap();
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 9 * PAIR_WIDTH);
        std::fs::remove_file(&file).unwrap();
        pairs.push(("design".to_string(), "cvxpy".to_string(), 0.0, 1.0));
        let e = write_pairs(&file, "side by side", ("wncs", "theirs"), &pairs).unwrap_err();
        assert!(e.to_string().contains(&*file.to_string_lossy()), "{e}");
        assert!(!file.exists());
    }
}
