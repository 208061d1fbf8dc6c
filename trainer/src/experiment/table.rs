//! The statistics, Markdown tables and plots of `trainer experiment`.
//!
//! A run's **reward per epoch** is its task success rate in that epoch
//! (`charts/success_rate` of the epoch's training episodes; MazeBase pays 1 for a completed
//! task and nothing else, so this is the epoch's mean episode reward). Only task epochs
//! count: HGR's and SNN4HRL's pretraining epochs (`stage` 0) have no task episodes. Then, as
//! the paper defines them, the **maximum reward** is the highest reward of any epoch and the
//! **average reward** the total reward divided by the number of epochs. The **final success
//! rate** is the run's last `eval/success_rate` (the deployed agent on seeds training never
//! used), or its last epoch's reward for algorithms without an evaluation. The **deployed**
//! column is the finished agent on unseen seeds from 10⁶ (`deployed.json`,
//! [`crate::experiment::deployed`]): 1000 MazeBase layouts, 100 AntGather episodes. Each is reported
//! as mean ± standard deviation over seeds (sample standard deviation, n − 1; 0 for one seed).
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, bail};

/// What a table reads from a run's `metrics.csv` and how it names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Measure {
    /// The per-epoch reward column.
    pub reward: &'static str,
    /// The evaluation column whose last value is the final figure.
    pub eval: &'static str,
    /// The final figure's table heading.
    pub final_label: &'static str,
    /// The deployed figure's table heading.
    pub deployed_label: &'static str,
    /// The plot's y axis.
    pub axis: &'static str,
    /// The y axis spans [0, 1] (rates); otherwise the data's range.
    pub unit_range: bool,
}

impl Measure {
    /// MazeBase: the epoch's task success rate; the final greedy success rate.
    pub const MAZE: Measure = Measure {
        reward: "charts/success_rate",
        eval: "eval/success_rate",
        final_label: "Final success rate",
        deployed_label: "Deployed success, 1000 unseen layouts",
        axis: "success rate per epoch",
        unit_range: true,
    };
    /// AntGather: the epoch's mean episode reward; the final greedy episode reward.
    pub const ANT: Measure = Measure {
        reward: "charts/episode_reward",
        eval: "eval/episode_reward",
        final_label: "Final eval reward",
        deployed_label: "Deployed reward, 100 unseen episodes",
        axis: "episode reward per epoch",
        unit_range: false,
    };
}

/// One run's task epochs: `(global_step, reward)`, and its final success rate.
#[derive(Debug, Clone, PartialEq)]
pub struct RunCurve {
    /// Task epochs in order.
    pub epochs: Vec<(f64, f64)>,
    /// The last `eval/success_rate` (or the last epoch's reward).
    pub final_success: f64,
}

impl RunCurve {
    /// Reads a run's `metrics.csv`.
    pub fn read(path: &Path, m: &Measure) -> Result<RunCurve> {
        let text =
            crate::run::read_text_capped(path, crate::run::MAX_METRICS_BYTES, "a metrics.csv")?;
        RunCurve::parse_measure(&text, m).with_context(|| format!("{}", path.display()))
    }

    /// Reads a run's `metrics.csv` as [`column_curve`] does.
    pub fn read_column(path: &Path, column: &str) -> Result<RunCurve> {
        let text =
            crate::run::read_text_capped(path, crate::run::MAX_METRICS_BYTES, "a metrics.csv")?;
        column_curve(&text, column).with_context(|| format!("{}", path.display()))
    }

    /// Parses the text of a MazeBase `metrics.csv`.
    pub fn parse(text: &str) -> Result<RunCurve> {
        RunCurve::parse_measure(text, &Measure::MAZE)
    }

    /// Parses the text of a `metrics.csv`, reading `m`'s columns.
    pub fn parse_measure(text: &str, m: &Measure) -> Result<RunCurve> {
        let (cols, lines) = header(text)?;
        let at = |n: &str| cols.iter().position(|c| *c == n);
        let (Some(step_at), Some(success_at)) = (at("global_step"), at(m.reward)) else {
            bail!("metrics file lacks global_step or {}", m.reward);
        };
        let (stage_at, eval_at) = (at("stage"), at(m.eval));
        let mut epochs = Vec::new();
        let mut last_eval = None;
        for line in lines {
            let v: Vec<&str> = line.split(',').collect();
            let num = |i: usize| v.get(i).and_then(|s| s.parse::<f64>().ok());
            let (Some(step), Some(success)) = (num(step_at), num(success_at)) else {
                bail!("a row has no readable global_step or {}", m.reward);
            };
            if let Some(e) = eval_at.and_then(num).filter(|e| e.is_finite()) {
                last_eval = Some(e);
            }
            if stage_at.and_then(num).is_none_or(|s| s == 1.0) {
                epochs.push((step, success));
            }
        }
        let final_success = last_eval
            .or_else(|| epochs.last().map(|e| e.1))
            .unwrap_or(0.0);
        Ok(RunCurve {
            epochs,
            final_success,
        })
    }

    /// The highest reward of any task epoch (0 without any). Not clamped at 0: AntGather's
    /// epoch rewards are negative while the ant still dies in most episodes.
    pub fn max_reward(&self) -> f64 {
        let m = self.epochs.iter().map(|e| e.1).fold(f64::NAN, f64::max);
        if m.is_nan() { 0.0 } else { m }
    }

    /// Total reward / number of task epochs (0 without any).
    pub fn average_reward(&self) -> f64 {
        if self.epochs.is_empty() {
            0.0
        } else {
            self.epochs.iter().map(|e| e.1).sum::<f64>() / self.epochs.len() as f64
        }
    }

    /// The reward of the last task epoch at or before `step`.
    pub fn at(&self, step: f64) -> Option<f64> {
        self.epochs
            .iter()
            .take_while(|e| e.0 <= step)
            .last()
            .map(|e| e.1)
    }
}

/// Mean and sample standard deviation (n − 1; 0 for fewer than two values).
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
    (mean, var.sqrt())
}

/// One table row: an algorithm's runs (one per seed).
#[derive(Debug, Clone)]
pub struct Row {
    /// The row label (the paper's).
    pub label: String,
    /// Its runs.
    pub runs: Vec<RunCurve>,
    /// Each run's deployed figure, in the runs' order (empty: not evaluated).
    pub deployed: Vec<f64>,
}

fn pm((m, s): (f64, f64)) -> String {
    format!("{m:.3} ± {s:.3}")
}

/// The table in the paper's form plus the final success rate and the deployed figure, as
/// Markdown.
pub fn markdown(title: &str, rows: &[Row], m: &Measure) -> String {
    let mut out = format!(
        "### {title}\n\n| Algorithm | Maximum reward | Average reward | {} | {} | seeds |\n\
         | --- | --- | --- | --- | --- | --- |\n",
        m.final_label, m.deployed_label
    );
    for r in rows {
        let of = |f: fn(&RunCurve) -> f64| mean_std(&r.runs.iter().map(f).collect::<Vec<_>>());
        let deployed = if r.deployed.is_empty() {
            "—".to_owned()
        } else {
            pm(mean_std(&r.deployed))
        };
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {deployed} | {} |",
            r.label,
            pm(of(RunCurve::max_reward)),
            pm(of(RunCurve::average_reward)),
            pm(of(|c| c.final_success)),
            r.runs.len()
        );
    }
    out
}

const COLOURS: [&str; 8] = [
    "#2ca02c", "#00c87f", "#d62ad6", "#e6b800", "#d62728", "#111111", "#1e90ff", "#8c564b",
];

/// The curves as an SVG: per row, the mean over seeds of the reward per epoch (resampled on
/// a grid of environment steps: each run's latest task epoch) with a shaded ± std band.
pub fn plot(title: &str, rows: &[Row], total_steps: f64, m: &Measure) -> String {
    plot_axis(title, rows, total_steps, m.axis, m.unit_range)
}

/// [`plot`] with the y axis named `axis`, spanning [0, 1] when `unit_range` (else the
/// data's range).
fn plot_axis(title: &str, rows: &[Row], total_steps: f64, axis: &str, unit_range: bool) -> String {
    const W: f64 = 760.0;
    const H: f64 = 440.0;
    const L: f64 = 64.0;
    const R: f64 = 220.0;
    const T: f64 = 40.0;
    const B: f64 = 48.0;
    const GRID: usize = 80;
    let max_step = total_steps.max(1.0);
    let x = |s: f64| L + (W - L - R) * s / max_step;
    let (lo, hi) = if unit_range {
        (0.0, 1.0)
    } else {
        let all = rows
            .iter()
            .flat_map(|r| r.runs.iter())
            .flat_map(|c| c.epochs.iter().map(|e| e.1))
            .filter(|v| v.is_finite());
        let (a, b) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        if a < b {
            (a, b)
        } else if a.is_finite() {
            (a - 1.0, a + 1.0)
        } else {
            (0.0, 1.0)
        }
    };
    let y = |v: f64| T + (H - T - B) * (1.0 - ((v - lo) / (hi - lo)).clamp(0.0, 1.0));
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" viewBox=\"0 0 {W} {H}\" \
         font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"{W}\" height=\"{H}\" fill=\"white\"/>\n\
         <text x=\"{L}\" y=\"24\" font-size=\"14\">{}</text>\n",
        title.replace('&', "&amp;").replace('<', "&lt;")
    );
    for i in 0..=5 {
        let v = lo + (hi - lo) * f64::from(i) / 5.0;
        let _ = writeln!(
            svg,
            "<line x1=\"{L}\" x2=\"{:.1}\" y1=\"{yv:.1}\" y2=\"{yv:.1}\" stroke=\"#ddd\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{v:.1}</text>\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{:.2}M</text>",
            W - R,
            L - 6.0,
            y(v) + 4.0,
            x(max_step * f64::from(i) / 5.0),
            H - B + 16.0,
            max_step * f64::from(i) / 5.0 / 1e6,
            yv = y(v)
        );
    }
    let _ = writeln!(
        svg,
        "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">environment steps</text>\
         <text x=\"16\" y=\"{c:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 16 {c:.1})\">{}</text>",
        (L + W - R) / 2.0,
        H - 12.0,
        axis.replace('&', "&amp;").replace('<', "&lt;"),
        c = (T + H - B) / 2.0
    );
    for (k, row) in rows.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        let mut upper = Vec::new();
        let mut lower = Vec::new();
        let mut mean = Vec::new();
        for g in 0..=GRID {
            let s = max_step * g as f64 / GRID as f64;
            let vals: Vec<f64> = row.runs.iter().filter_map(|r| r.at(s)).collect();
            if vals.is_empty() {
                continue;
            }
            let (mu, sd) = mean_std(&vals);
            mean.push(format!("{:.1},{:.1}", x(s), y(mu)));
            upper.push(format!("{:.1},{:.1}", x(s), y(mu + sd)));
            lower.push(format!("{:.1},{:.1}", x(s), y(mu - sd)));
        }
        if mean.is_empty() {
            continue;
        }
        lower.reverse();
        let band = [upper, lower].concat().join(" ");
        let ly = T + 8.0 + 18.0 * k as f64;
        let _ = write!(
            svg,
            "<polygon points=\"{band}\" fill=\"{colour}\" fill-opacity=\"0.18\" stroke=\"none\"/>\n\
             <polyline points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.8\"/>\n\
             <line x1=\"{:.1}\" x2=\"{:.1}\" y1=\"{ly:.1}\" y2=\"{ly:.1}\" stroke=\"{colour}\" stroke-width=\"3\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\">{}</text>\n",
            mean.join(" "),
            W - R + 12.0,
            W - R + 36.0,
            W - R + 42.0,
            ly + 4.0,
            row.label.replace('&', "&amp;").replace('<', "&lt;")
        );
    }
    let _ = write!(
        svg,
        "<rect x=\"{L}\" y=\"{T}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"none\" stroke=\"#333\"/>\n</svg>\n",
        W - L - R,
        H - T - B
    );
    svg
}

/// A `metrics.csv` text's column names and the lines after them.
fn header(text: &str) -> Result<(Vec<&str>, std::str::Lines<'_>)> {
    let mut lines = text.lines();
    let Some(header) = lines.next() else {
        bail!("empty metrics file");
    };
    Ok((header.split(',').collect(), lines))
}

/// One run's `column` against environment steps: every row of its `metrics.csv` where the
/// column holds a finite number, pretraining included (`trainer plot`).
pub fn column_curve(text: &str, column: &str) -> Result<RunCurve> {
    let (cols, lines) = header(text)?;
    let at = |n: &str| cols.iter().position(|c| *c == n);
    let Some(step_at) = at("global_step") else {
        bail!("metrics file lacks global_step");
    };
    let Some(col_at) = at(column) else {
        bail!(
            "metrics file has no column {column} (it has {})",
            cols.join(", ")
        );
    };
    let mut epochs = Vec::new();
    for line in lines {
        let v: Vec<&str> = line.split(',').collect();
        let num = |i: usize| v.get(i).and_then(|s| s.parse::<f64>().ok());
        let Some(step) = num(step_at) else {
            bail!("a row has no readable global_step");
        };
        if let Some(x) = num(col_at).filter(|x| x.is_finite()) {
            epochs.push((step, x));
        }
    }
    let final_success = epochs.last().map_or(f64::NAN, |e| e.1);
    Ok(RunCurve {
        epochs,
        final_success,
    })
}

/// `trainer plot`'s figures for `rows` (each run read by [`column_curve`]): the SVG of
/// the mean ± std curves of `column`, and a Markdown table with, per row, the mean ±
/// std over its runs of the column's last value at or before each of `at` (environment
/// steps) and the runs' count.
pub fn column_figures(title: &str, column: &str, rows: &[Row], at: &[f64]) -> (String, String) {
    let all = || rows.iter().flat_map(|r| r.runs.iter());
    let total = all()
        .flat_map(|c| c.epochs.last().map(|e| e.0))
        .fold(1.0, f64::max);
    let unit_range = all()
        .flat_map(|c| c.epochs.iter())
        .all(|e| (0.0..=1.0).contains(&e.1));
    let svg = plot_axis(title, rows, total, column, unit_range);
    let mut md = format!("| {column} |");
    for s in at {
        let _ = write!(md, " {} |", steps_label(*s));
    }
    md.push_str(" runs |\n|---|");
    for _ in at {
        md.push_str("---|");
    }
    md.push_str("---|\n");
    for r in rows {
        let _ = write!(md, "| {} |", r.label);
        for s in at {
            let vals: Vec<f64> = r.runs.iter().filter_map(|c| c.at(*s)).collect();
            if vals.is_empty() {
                md.push_str(" – |");
            } else {
                let _ = write!(md, " {} |", pm(mean_std(&vals)));
            }
        }
        let _ = writeln!(md, " {} |", r.runs.len());
    }
    (svg, md)
}

/// `2000000` as `2 M`, `500000` as `0.5 M`.
fn steps_label(s: f64) -> String {
    format!("{} M", s / 1e6)
}

#[cfg(test)]
mod tests {
    use super::*;

    const CSV: &str = "global_step,stage,charts/success_rate,eval/success_rate\n\
        100,0,0.9,0.0\n200,0,0.8,0.0\n300,1,0.2,0.1\n400,1,0.6,0.1\n500,1,0.4,0.5\n";

    #[test]
    fn column_curves_read_every_stage_and_skip_what_is_not_a_number() {
        let csv = "global_step,stage,x\n100,0,0.5\n200,0,NaN\n300,1,\n400,1,2.5\n";
        let c = column_curve(csv, "x").unwrap();
        assert_eq!(c.epochs, vec![(100.0, 0.5), (400.0, 2.5)]);
        let err = column_curve(csv, "y").unwrap_err().to_string();
        assert!(
            err.contains("no column y") && err.contains("global_step, stage, x"),
            "{err}"
        );
        assert!(column_curve("", "x").is_err());
    }

    #[test]
    fn column_figures_table_is_mean_pm_std_of_the_last_value_at_or_before_each_step() {
        let a = column_curve("global_step,x\n100,0.1\n200,0.3\n", "x").unwrap();
        let b = column_curve("global_step,x\n100,0.3\n200,0.5\n", "x").unwrap();
        let rows = [Row {
            label: "L".into(),
            runs: vec![a, b],
            deployed: Vec::new(),
        }];
        let (svg, md) = column_figures("T", "x", &rows, &[50.0, 150.0, 1000.0]);
        assert!(svg.starts_with("<svg") && svg.contains(">T</text>") && svg.contains(">x</text>"));
        let last = md.lines().last().unwrap();
        // √((0.1² + 0.1²) / 1) = 0.141 at 150 and 1000; nothing yet at 50.
        assert_eq!(last, "| L | – | 0.200 ± 0.141 | 0.400 ± 0.141 | 2 |");
        assert!(
            md.starts_with("| x | 0.00005 M | 0.00015 M | 0.001 M | runs |"),
            "{md}"
        );
    }

    #[test]
    fn max_and_average_count_only_task_epochs() {
        let c = RunCurve::parse(CSV).unwrap();
        assert_eq!(c.epochs, vec![(300.0, 0.2), (400.0, 0.6), (500.0, 0.4)]);
        assert_eq!(c.max_reward(), 0.6);
        assert!((c.average_reward() - 0.4).abs() < 1e-12);
        assert_eq!(c.final_success, 0.5);
        assert_eq!(c.at(250.0), None);
        assert_eq!(c.at(450.0), Some(0.6));
    }

    #[test]
    fn runs_without_stages_or_evaluation_use_every_row() {
        let c = RunCurve::parse("global_step,charts/success_rate\n10,0.5\n20,1\n").unwrap();
        assert_eq!(c.epochs.len(), 2);
        assert_eq!(c.final_success, 1.0);
        assert_eq!(c.average_reward(), 0.75);
    }

    #[test]
    fn mean_and_sample_std() {
        let (m, s) = mean_std(&[1.0, 2.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((s - 1.0).abs() < 1e-12);
        assert_eq!(mean_std(&[4.0]), (4.0, 0.0));
        let (m, s) = mean_std(&[0.2, 0.4]);
        assert!((m - 0.3).abs() < 1e-12 && (s - 0.02f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn markdown_rows_are_mean_pm_std_over_seeds() {
        let run = |rewards: &[f64], fin: f64| RunCurve {
            epochs: rewards
                .iter()
                .enumerate()
                .map(|(i, &r)| (i as f64, r))
                .collect(),
            final_success: fin,
        };
        let mut rows = [Row {
            label: "HGR".into(),
            runs: vec![run(&[0.0, 0.5, 1.0], 0.9), run(&[0.2, 0.4], 0.7)],
            deployed: vec![0.95, 0.85],
        }];
        let md = markdown("T", &rows, &Measure::MAZE);
        // max: 1.0 and 0.4 → 0.7 ± 0.424; avg: 0.5 and 0.3 → 0.4 ± 0.141; final 0.8 ± 0.141;
        // deployed 0.9 ± 0.071.
        assert!(
            md.contains(
                "| HGR | 0.700 ± 0.424 | 0.400 ± 0.141 | 0.800 ± 0.141 | 0.900 ± 0.071 | 2 |"
            ),
            "{md}"
        );
        assert!(
            md.contains("| Deployed success, 1000 unseen layouts |"),
            "{md}"
        );
        rows[0].deployed.clear();
        let md = markdown("T", &rows, &Measure::MAZE);
        assert!(md.contains("| 0.800 ± 0.141 | — | 2 |"), "{md}");
        let svg = plot("T", &rows, 3.0, &Measure::MAZE);
        assert!(svg.contains("<polygon") && svg.contains("HGR") && svg.ends_with("</svg>\n"));
    }
}
