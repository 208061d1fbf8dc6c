//! Metrics under fixed names (cleanrl's), and a CSV writer that never loses a written row.
//!
//! Names: `global_step`, `losses/policy`, `losses/value`, `losses/entropy`,
//! `losses/approx_kl`, `losses/clipfrac`, `losses/imitation`, `charts/SPS`,
//! `charts/success_rate`, `charts/episodes`, `charts/episode_reward`, and, where evaluation
//! runs, `eval/success_rate`.
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::{Context, Result, bail};

use crate::ppo::UpdateStats;

/// One row of named values, in a fixed column order.
pub type Row = Vec<(&'static str, f64)>;

/// The loss columns of one PPO update.
pub fn loss_columns(s: &UpdateStats) -> Row {
    vec![
        ("losses/policy", s.policy),
        ("losses/value", s.value),
        ("losses/entropy", s.entropy),
        ("losses/approx_kl", s.approx_kl),
        ("losses/clipfrac", s.clipfrac),
        ("losses/imitation", s.imitation),
    ]
}

/// Appends rows to a CSV file, flushing after each so that a killed run keeps every row it
/// reported. The header is the first row's names; later rows must have the same columns.
#[derive(Debug)]
pub struct CsvLog {
    out: BufWriter<File>,
    columns: Option<Vec<&'static str>>,
    path: std::path::PathBuf,
}

impl CsvLog {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> Result<Self> {
        let file =
            File::create(path).with_context(|| format!("could not create {}", path.display()))?;
        Ok(CsvLog {
            out: BufWriter::new(file),
            columns: None,
            path: path.to_path_buf(),
        })
    }

    /// Writes one row (and the header before the first).
    pub fn write(&mut self, row: &Row) -> Result<()> {
        let names: Vec<&'static str> = row.iter().map(|(n, _)| *n).collect();
        match &self.columns {
            None => {
                writeln!(self.out, "{}", names.join(","))?;
                self.columns = Some(names);
            }
            Some(cols) if *cols != names => {
                bail!("metrics row columns changed in {}", self.path.display())
            }
            Some(_) => {}
        }
        let values: Vec<String> = row.iter().map(|(_, v)| format!("{v}")).collect();
        writeln!(self.out, "{}", values.join(","))?;
        self.out
            .flush()
            .with_context(|| format!("could not write {}", self.path.display()))
    }
}
