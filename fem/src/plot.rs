//! Line plots as standalone SVG: log–log for the error-against-cost studies (Figures 9–10,
//! 15–16 of the paper; points that are not positive and finite are left out) and linear
//! for profiles and histories (Figure 20).

use std::fmt::Write as _;

pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
}

/// How a series is drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Style {
    /// a line through the points, with markers
    #[default]
    LineMarkers,
    /// a line only (a reference curve)
    Line,
    /// small dots only (many scattered points)
    Dots,
}

/// One axis: range (log10 units when `log`), ticks.
struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
}

impl Axis {
    fn new(lo: f64, hi: f64, log: bool) -> Axis {
        if log {
            let (a, b) = decades(lo, hi);
            return Axis { lo: a, hi: b, log };
        }
        let (lo, hi) = if hi > lo {
            (lo, hi)
        } else {
            (lo - 0.5 * lo.abs().max(1.0), hi + 0.5 * hi.abs().max(1.0))
        };
        let step = nice_step(hi - lo);
        Axis {
            lo: (lo / step).floor() * step,
            hi: (hi / step).ceil() * step,
            log,
        }
    }

    /// position in [0, 1]
    fn at(&self, v: f64) -> f64 {
        let v = if self.log { v.log10() } else { v };
        (v - self.lo) / (self.hi - self.lo)
    }

    fn ticks(&self) -> Vec<(f64, String)> {
        if self.log {
            let mut t = Vec::new();
            let mut e = self.lo;
            while e <= self.hi + 1e-9 {
                t.push((
                    (e - self.lo) / (self.hi - self.lo),
                    format!("1e{}", e as i64),
                ));
                e += 1.0;
            }
            return t;
        }
        let step = nice_step(self.hi - self.lo);
        let n = ((self.hi - self.lo) / step).round() as usize;
        let decimals = (-step.log10().floor()).max(0.0) as usize;
        (0..=n)
            .map(|k| {
                let v = self.lo + k as f64 * step;
                let v = if v.abs() < 1e-9 * step { 0.0 } else { v };
                (
                    (v - self.lo) / (self.hi - self.lo),
                    format!("{v:.decimals$}"),
                )
            })
            .collect()
    }
}

/// 1, 2 or 5 times a power of ten, about a fifth of `range`.
fn nice_step(range: f64) -> f64 {
    let raw = range / 5.0;
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|&s| s >= raw)
        .unwrap_or(10.0 * p)
}

const COLOURS: [&str; 6] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf",
];
const MARKERS: [&str; 6] = [
    "square", "triangle", "circle", "diamond", "square", "triangle",
];

fn decades(lo: f64, hi: f64) -> (f64, f64) {
    let (a, b) = (lo.log10().floor(), hi.log10().ceil());
    if a == b {
        (a - 0.5, b + 0.5)
    } else {
        (a, b)
    }
}

fn marker(kind: &str, x: f64, y: f64, colour: &str) -> String {
    match kind {
        "square" => format!("<rect x=\"{:.1}\" y=\"{:.1}\" width=\"8\" height=\"8\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\"/>", x - 4.0, y - 4.0),
        "triangle" => format!(
            "<polygon points=\"{:.1},{:.1} {:.1},{:.1} {:.1},{:.1}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\"/>",
            x,
            y - 5.0,
            x - 5.0,
            y + 4.0,
            x + 5.0,
            y + 4.0
        ),
        "diamond" => format!(
            "<polygon points=\"{x:.1},{:.1} {:.1},{y:.1} {x:.1},{:.1} {:.1},{y:.1}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\"/>",
            y - 5.0,
            x + 5.0,
            y + 5.0,
            x - 5.0
        ),
        _ => format!("<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"4\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\"/>"),
    }
}

/// A log–log plot of the series.
pub fn loglog(title: &str, xlabel: &str, ylabel: &str, series: &[Series]) -> String {
    plot(title, xlabel, ylabel, series, true)
}

/// A plot of the series on linear axes.
pub fn linear(title: &str, xlabel: &str, ylabel: &str, series: &[Series]) -> String {
    plot(title, xlabel, ylabel, series, false)
}

fn plot(title: &str, xlabel: &str, ylabel: &str, series: &[Series], log: bool) -> String {
    let (w, h, ml, mr, mt, mb) = (640.0, 460.0, 80.0, 170.0, 40.0, 60.0);
    let usable =
        |(x, y): &(f64, f64)| x.is_finite() && y.is_finite() && (!log || (*x > 0.0 && *y > 0.0));
    let pts: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(usable)
        .collect();
    let mut svg = String::new();
    let _ = writeln!(svg, "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">");
    let _ = writeln!(svg, "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>");
    let _ = writeln!(
        svg,
        "<text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">{title}</text>",
        (ml + w - mr) / 2.0
    );
    if pts.is_empty() {
        let _ = writeln!(
            svg,
            "<text x=\"{}\" y=\"{}\">no data</text></svg>",
            w / 2.0,
            h / 2.0
        );
        return svg;
    }
    let range = |f: &dyn Fn(&(f64, f64)) -> f64| {
        pts.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(f(p)), b.max(f(p)))
            })
    };
    let (xlo, xhi) = range(&|p| p.0);
    let (ylo, yhi) = range(&|p| p.1);
    let ax = Axis::new(xlo, xhi, log);
    let ay = Axis::new(ylo, yhi, log);
    let pw = w - ml - mr;
    let ph = h - mt - mb;
    let sx = |x: f64| ml + ax.at(x) * pw;
    let sy = |y: f64| mt + ph - ay.at(y) * ph;
    let _ = writeln!(svg, "<rect x=\"{ml}\" y=\"{mt}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"black\"/>");
    for (p, label) in ax.ticks() {
        let x = ml + p * pw;
        let _ = writeln!(
            svg,
            "<line x1=\"{x:.1}\" y1=\"{mt}\" x2=\"{x:.1}\" y2=\"{}\" stroke=\"#ddd\"/>",
            mt + ph
        );
        let _ = writeln!(
            svg,
            "<text x=\"{x:.1}\" y=\"{}\" text-anchor=\"middle\">{label}</text>",
            mt + ph + 18.0
        );
    }
    for (p, label) in ay.ticks() {
        let y = mt + ph - p * ph;
        let _ = writeln!(
            svg,
            "<line x1=\"{ml}\" y1=\"{y:.1}\" x2=\"{}\" y2=\"{y:.1}\" stroke=\"#ddd\"/>",
            ml + pw
        );
        let _ = writeln!(
            svg,
            "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{label}</text>",
            ml - 6.0,
            y + 4.0
        );
    }
    let _ = writeln!(
        svg,
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{xlabel}</text>",
        ml + pw / 2.0,
        h - 15.0
    );
    let _ = writeln!(svg, "<text x=\"18\" y=\"{}\" text-anchor=\"middle\" transform=\"rotate(-90 18 {})\">{ylabel}</text>", mt + ph / 2.0, mt + ph / 2.0);
    for (k, s) in series.iter().enumerate() {
        let c = COLOURS[k % COLOURS.len()];
        let good: Vec<(f64, f64)> = s.points.iter().copied().filter(usable).collect();
        if s.style != Style::Dots {
            let path: Vec<String> = good
                .iter()
                .map(|(x, y)| format!("{:.1},{:.1}", sx(*x), sy(*y)))
                .collect();
            let _ = writeln!(
                svg,
                "<polyline points=\"{}\" fill=\"none\" stroke=\"{c}\" stroke-width=\"1.5\"/>",
                path.join(" ")
            );
        }
        for (x, y) in &good {
            match s.style {
                Style::LineMarkers => {
                    svg.push_str(&marker(MARKERS[k % MARKERS.len()], sx(*x), sy(*y), c))
                }
                Style::Dots => svg.push_str(&format!(
                    "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"1.5\" fill=\"{c}\"/>",
                    sx(*x),
                    sy(*y)
                )),
                Style::Line => {}
            }
            if s.style != Style::Line {
                svg.push('\n');
            }
        }
        let ly = mt + 20.0 + 22.0 * k as f64;
        let lx = ml + pw + 18.0;
        match s.style {
            Style::Line => {
                let _ = writeln!(
                    svg,
                    "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{c}\" stroke-width=\"1.5\"/>",
                    lx - 6.0,
                    ly - 4.0,
                    lx + 6.0,
                    ly - 4.0
                );
            }
            _ => svg.push_str(&marker(MARKERS[k % MARKERS.len()], lx, ly - 4.0, c)),
        }
        let _ = writeln!(
            svg,
            "<text x=\"{}\" y=\"{ly:.1}\">{}</text>",
            lx + 12.0,
            // a name from a file (a peer's package) may hold XML's special characters
            s.name
                .replace('&', "&amp;")
                .replace('<', "&lt;")
                .replace('>', "&gt;")
        );
    }
    svg.push_str("</svg>\n");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plots_place_points_and_ticks() {
        let series = [
            Series {
                name: "a".into(),
                points: vec![(1.0, 10.0), (10.0, 1.0), (-1.0, 5.0)],
                style: Style::LineMarkers,
            },
            Series {
                name: "b".into(),
                points: vec![(0.0, 0.0), (2.0, 4.0)],
                style: Style::Line,
            },
        ];
        let log = loglog("t", "x", "y", &series);
        // the non-positive points are left out of the log plot, kept in the linear one
        assert_eq!(log.matches("<polyline").count(), 2);
        assert!(log.contains(">1e0<") && log.contains(">1e1<"));
        let lin = linear("t", "x", "y", &series);
        assert!(lin.contains(">-5<") && lin.contains(">5<"), "{lin}");
        assert!(lin.contains(">10<"));
        assert_eq!(nice_step(7.0), 2.0);
        assert_eq!(nice_step(0.03), 0.01);
    }
}
