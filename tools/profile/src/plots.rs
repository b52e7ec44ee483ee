//! PNG plots drawn with plotters into an RGB buffer and written with `png`.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::load::{ProfileError, Recording};

const FONT: &[u8] = include_bytes!("../fonts/DejaVuSansMono.ttf");
const FAMILY: &str = "sans-serif";
/// Callbacks drawn per service in the latency plot (the busiest ones).
const MAX_SERIES: usize = 6;
/// Width of the timeline window, ending at the last span.
const TIMELINE_WINDOW_S: f64 = 5.0;

fn fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is a valid TrueType file; a failure here is a build defect.
        register_font(FAMILY, FontStyle::Normal, FONT).unwrap_or_else(|_| {
            panic!("embedded font DejaVuSansMono.ttf does not parse");
        });
    });
}

/// An RGB image.
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Image {
    fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            rgb: vec![255; (width * height * 3) as usize],
        }
    }

    /// Writes the image as an 8-bit RGB PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), ProfileError> {
        let err = |detail: String| ProfileError::Png {
            path: path.to_owned(),
            detail,
        };
        let file = std::fs::File::create(path).map_err(|source| ProfileError::Io {
            path: path.to_owned(),
            source,
        })?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.width, self.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| err(e.to_string()))?;
        w.write_image_data(&self.rgb)
            .map_err(|e| err(e.to_string()))?;
        w.finish().map_err(|e| err(e.to_string()))
    }
}

/// Draws with `f` on a fresh white image; a drawing error leaves the text of the error in the
/// image's place rather than failing the whole report.
fn draw(
    width: u32,
    height: u32,
    f: impl FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<(), String>,
) -> Image {
    fonts();
    let mut img = Image::new(width, height);
    {
        let root = BitMapBackend::with_buffer(&mut img.rgb, (width, height)).into_drawing_area();
        let _ = root.fill(&WHITE);
        if let Err(e) = f(&root) {
            let _ = root.fill(&WHITE);
            let _ = root.draw_text(
                &format!("plot failed: {e}"),
                &(FAMILY, 16).into_font().color(&RED),
                (10, 10),
            );
        }
        let _ = root.present();
    }
    img
}

fn colour(i: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
    ];
    C[i % C.len()]
}

/// The points of one line in a chart with axes `X` and `Y`.
type Points<X, Y> = Vec<(<X as Ranged>::ValueType, <Y as Ranged>::ValueType)>;

/// Draws one coloured line per named series and the legend naming them.
fn lines<'a, DB, X, Y, N>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    series: Vec<(N, Points<X, Y>)>,
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    X: Ranged,
    Y: Ranged,
    X::ValueType: Clone + 'static,
    Y::ValueType: Clone + 'static,
    N: Into<String>,
{
    for (i, (name, pts)) in series.into_iter().enumerate() {
        let c = colour(i);
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c));
    }
    chart
        .configure_series_labels()
        .label_font((FAMILY, 12).into_font())
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())
}

/// Log-spaced duration bins from 1 µs to 10 s: `(centre µs, count)` per bin.
fn histogram(durations_ns: impl Iterator<Item = u64>) -> Vec<(f64, u32)> {
    const BINS_PER_DECADE: usize = 8;
    const DECADES: usize = 7; // 1 µs .. 10 s
    let mut counts = vec![0u32; BINS_PER_DECADE * DECADES];
    for d in durations_ns {
        let us = (d as f64 / 1e3).max(1.0);
        let b = (us.log10() * BINS_PER_DECADE as f64) as usize;
        let last = counts.len() - 1;
        counts[b.min(last)] += 1;
    }
    counts
        .into_iter()
        .enumerate()
        .map(|(i, c)| (10f64.powf((i as f64 + 0.5) / BINS_PER_DECADE as f64), c))
        .collect()
}

fn duration_label(us: f64) -> String {
    if us >= 1e6 {
        format!("{:.0} s", us / 1e6)
    } else if us >= 1e3 {
        format!("{:.0} ms", us / 1e3)
    } else {
        format!("{us:.0} µs")
    }
}

/// Duration histograms: one panel per service, one line per callback.
pub fn latency(rec: &Recording) -> Image {
    let n = rec.services.len().max(1);
    let panel_h = 260;
    draw(1000, panel_h * n as u32, |root| {
        if rec.services.is_empty() {
            return Err("no service profiles in the recording".into());
        }
        let panels = root.split_evenly((n, 1));
        for (svc, area) in rec.services.values().zip(panels) {
            let mut cbs: Vec<_> = svc
                .callbacks
                .iter()
                .filter(|c| !c.spans.is_empty())
                .collect();
            cbs.sort_by_key(|c| std::cmp::Reverse(c.spans.len()));
            cbs.truncate(MAX_SERIES);
            let series: Vec<(String, Vec<(f64, u32)>)> = cbs
                .iter()
                .map(|c| (c.name.clone(), histogram(c.spans.iter().map(|s| s.dur_ns))))
                .collect();
            let ymax = series
                .iter()
                .flat_map(|(_, h)| h.iter().map(|&(_, c)| c))
                .max()
                .unwrap_or(1)
                .max(1);
            let mut chart = ChartBuilder::on(&area)
                .caption(
                    format!("{}: callback duration", svc.name),
                    (FAMILY, 18).into_font(),
                )
                .margin(8)
                .x_label_area_size(36)
                .y_label_area_size(56)
                .build_cartesian_2d((1f64..1e7f64).log_scale(), 0u32..ymax + ymax / 10 + 1)
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_label_formatter(&|us| duration_label(*us))
                .x_desc("duration (log)")
                .y_desc("runs")
                .label_style((FAMILY, 12).into_font())
                .draw()
                .map_err(|e| e.to_string())?;
            lines(&mut chart, series)?;
        }
        Ok(())
    })
}

/// CPU use per service over the run (cores, from consecutive profiles).
pub fn cpu(rec: &Recording) -> Image {
    draw(1000, 420, |root| {
        let t0 = rec
            .services
            .values()
            .filter_map(|s| s.cpu.first().map(|c| c.0))
            .min()
            .unwrap_or(0);
        let series: Vec<(&str, Vec<(f64, f64)>)> = rec
            .services
            .values()
            .map(|s| {
                let pts = s
                    .cpu
                    .windows(2)
                    .filter(|w| w[1].0 > w[0].0)
                    .map(|w| {
                        let dt = (w[1].0 - w[0].0) as f64;
                        let t = (w[1].0 - t0) as f64 / 1e9;
                        (t, w[1].1.saturating_sub(w[0].1) as f64 / dt)
                    })
                    .collect();
                (s.name.as_str(), pts)
            })
            .collect();
        let tmax = series
            .iter()
            .flat_map(|(_, p)| p.iter().map(|q| q.0))
            .fold(1.0, f64::max);
        let ymax = series
            .iter()
            .flat_map(|(_, p)| p.iter().map(|q| q.1))
            .fold(0.1, f64::max);
        let mut chart = ChartBuilder::on(root)
            .caption(
                "CPU per service (cores, per run-clock second)",
                (FAMILY, 18).into_font(),
            )
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0f64..tmax, 0f64..ymax * 1.1)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("run time (s)")
            .y_desc("cores")
            .label_style((FAMILY, 12).into_font())
            .draw()
            .map_err(|e| e.to_string())?;
        lines(&mut chart, series)?;
        Ok(())
    })
}

/// Every service's callback runs on one time axis over the last seconds of the run: which stage
/// of the decision cycle ran when, and for how long.
pub fn timeline(rec: &Recording) -> Image {
    let names: Vec<&str> = rec.services.keys().map(String::as_str).collect();
    let rows = names.len().max(1);
    draw(1200, 80 + 40 * rows as u32, |root| {
        let end = rec
            .spans()
            .map(|(_, _, s)| s.start_ns + s.dur_ns)
            .max()
            .unwrap_or(0);
        let start = end.saturating_sub((TIMELINE_WINDOW_S * 1e9) as u64);
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!("callback runs, last {TIMELINE_WINDOW_S} s of the run"),
                (FAMILY, 18).into_font(),
            )
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(140)
            .build_cartesian_2d(0f64..TIMELINE_WINDOW_S, 0f64..rows as f64)
            .map_err(|e| e.to_string())?;
        let label_names = names.clone();
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(rows * 2 + 1)
            .y_label_formatter(&move |y| {
                let i = y.floor() as usize;
                if (y - y.floor() - 0.5).abs() < 0.01 {
                    label_names
                        .get(i)
                        .map_or(String::new(), |s| (*s).to_owned())
                } else {
                    String::new()
                }
            })
            .x_desc("time (s)")
            .label_style((FAMILY, 12).into_font())
            .draw()
            .map_err(|e| e.to_string())?;
        // At least a pixel wide: a 20 µs callback still shows.
        let min_w = TIMELINE_WINDOW_S / 1100.0;
        for (row, svc) in rec.services.values().enumerate() {
            let c = colour(row);
            let rects = svc
                .callbacks
                .iter()
                .flat_map(|cb| cb.spans.iter())
                .filter(|s| s.start_ns + s.dur_ns >= start)
                .map(|s| {
                    let x0 = s.start_ns.saturating_sub(start) as f64 / 1e9;
                    let x1 = (x0 + s.dur_ns as f64 / 1e9).max(x0 + min_w);
                    let y = row as f64;
                    Rectangle::new([(x0, y + 0.15), (x1, y + 0.85)], c.filled())
                });
            chart.draw_series(rects).map_err(|e| e.to_string())?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_bins_are_log_spaced_and_clamped() {
        let h = histogram([1_000u64, 1_000, 1_000_000, 100_000_000_000].into_iter());
        assert_eq!(h.iter().map(|b| b.1).sum::<u32>(), 4);
        // 1 µs → first bin; 1 ms → decade 3; 100 s → clamped into the last bin.
        assert_eq!(h[0].1, 2);
        assert_eq!(h[24].1, 1);
        assert_eq!(h.last().unwrap().1, 1);
    }

    #[test]
    fn plots_of_an_empty_recording_still_render() {
        let rec = Recording::default();
        for img in [latency(&rec), cpu(&rec), timeline(&rec)] {
            assert_eq!(img.rgb.len(), (img.width * img.height * 3) as usize);
            // Something (axes, captions) was drawn on the white background.
            assert!(img.rgb.iter().any(|&b| b < 200));
        }
    }
}
