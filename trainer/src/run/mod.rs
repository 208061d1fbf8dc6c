//! Running a training algorithm inside a run directory: epochs, the metrics CSV, the
//! learning-curve plot, atomic checkpoints, the exported blob and resumption.
//!
//! An algorithm plugs in through [`Algorithm`] plus a restore constructor of its own
//! (`fn restore(cfg, bytes) -> Result<Self, String>`). Its checkpoint is a [`seal`]ed
//! envelope around its own serde payload, and must hold everything the next epoch reads
//! (weights, optimiser state, every environment and PRNG stream, counters), so that a run
//! killed at any point and resumed from its last checkpoint ends with the same bits as one
//! that never stopped.
//!
//! The run directory:
//! - `config.json`: the full resolved [`crate::config::RunConfig`].
//! - `metrics.csv`: one row per epoch under the fixed names of [`crate::run::metrics`], flushed
//!   per row. On resume, rows past the checkpoint (written by the killed run after it) are
//!   dropped, so the file always reads as one uninterrupted run.
//! - `curve.svg`: success rates against environment steps, redrawn periodically.
//! - `checkpoint.bin`: the latest checkpoint, replaced atomically (temp file in the same
//!   folder, fsync, rename, fsync of the folder), so a kill leaves the old or the new one.
//! - `agent.blob`: the deployed agent's weight blob (runtime format), written at the end by
//!   algorithms that have a deployable agent.
//!
//! - `.lock`: the writer's lock (an exclusive `flock` and its process id), held from before
//!   the first write to the end of the run, so a folder has one writer ([`RunDir::create`],
//!   [`RunDir::resume`]); the kernel drops it when the process dies.
//!
//! Every file is read with a size cap ([`MAX_CONFIG_BYTES`], [`MAX_CHECKPOINT_BYTES`],
//! [`MAX_METRICS_BYTES`]), checked before the read where the file has a size.
//!
//! # Checkpoint envelope (format version [`CHECKPOINT_VERSION`])
//! | offset | size | field |
//! | --- | --- | --- |
//! | 0 | 8 | magic `HGR-CKPT` |
//! | 8 | 2 | format version, little-endian ([`CHECKPOINT_VERSION`]) |
//! | 10 | 1 | length `n` of the algorithm name |
//! | 11 | n | algorithm name, ASCII (`flat`, `hgr`) |
//! | 11 + n | 8 | payload length `p`, little-endian |
//! | 19 + n | p | payload: the algorithm's postcard-encoded checkpoint struct |
//! | 19 + n + p | 4 | CRC-32 (IEEE) of every byte before it, little-endian |
pub mod export;
pub mod metrics;
use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::engine::ppo::TrainError;
use crate::run::metrics::Row;

/// A training algorithm the run loop can drive, checkpoint and export.
pub trait Algorithm {
    /// The name written into checkpoints and logs (`"flat"`, `"hgr"`).
    fn name(&self) -> &'static str;

    /// One epoch (for PPO: one rollout and one update); its metrics row under the fixed
    /// names, starting with `global_step`.
    fn iterate(&mut self) -> Result<Row, TrainError>;

    /// Environment steps so far.
    fn global_step(&self) -> u64;

    /// Everything needed to continue bit for bit, as a [`seal`]ed envelope.
    fn checkpoint(&self) -> Result<Vec<u8>>;

    /// The deployed agent's weight blob in the runtime's format, or `None` when the
    /// algorithm has no agent the runtime can represent.
    fn export_blob(&self) -> Result<Option<Vec<u8>>>;

    /// The agent's score on `episodes` unseen seeds from `seed_offset`, evaluated in the
    /// trainer with the deployed decoding, for an algorithm that exports no blob (HRAC,
    /// SNN4HRL); `None` for those whose `agent.blob` the runtime evaluates. MazeBase: the
    /// success rate; AntGather: the mean episode reward.
    fn evaluate_unseen(
        &self,
        _episodes: u64,
        _seed_offset: u64,
    ) -> Option<Result<f64, TrainError>> {
        None
    }

    /// What the exported blob is, when it is not simply the last iteration's agent.
    fn blob_note(&self) -> Option<String> {
        None
    }

    /// Every learned tensor: each network's weights, then each optimiser's running means,
    /// in a fixed order. What [`digest`] hashes and the pin tests compare.
    fn learned(&self) -> Vec<&[f32]>;
}

/// The tensors of `nets` followed by the running means of `opts` (an [`Algorithm::learned`]).
pub fn learned_of<'a>(
    nets: impl IntoIterator<Item = Vec<&'a [f32]>>,
    opts: impl IntoIterator<Item = &'a crate::engine::optim::RmsProp>,
) -> Vec<&'a [f32]> {
    let mut out: Vec<&[f32]> = nets.into_iter().flatten().collect();
    for opt in opts {
        out.extend(opt.state().iter().map(Vec::as_slice));
    }
    out
}

/// A 64-bit FNV-1a digest of tensors: each one's length, then its values' bits, in order.
/// Two states have the same digest when they are the same bits (up to hash collisions).
pub fn digest(tensors: &[&[f32]]) -> u64 {
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(PRIME);
        }
    };
    for t in tensors {
        eat(&(t.len() as u64).to_le_bytes());
        for v in *t {
            eat(&v.to_bits().to_le_bytes());
        }
    }
    h
}

/// Refuses to restore a checkpoint whose saved config is not the run's, naming the fields
/// that differ (by their path in the config's `Debug` form) and their two values.
pub fn check_same_run<C: PartialEq + std::fmt::Debug>(saved: &C, cfg: &C) -> Result<(), String> {
    if saved == cfg {
        return Ok(());
    }
    let (old, new) = (debug_fields(saved), debug_fields(cfg));
    let mut diffs: Vec<String> = Vec::new();
    for (path, v) in &new {
        match old.iter().find(|(p, _)| p == path) {
            Some((_, w)) if w == v => {}
            Some((_, w)) => diffs.push(format!("{path} is {w} there, {v} in the run's config")),
            None => diffs.push(format!("{path} ({v} in the run's config) is not there")),
        }
    }
    for (path, w) in &old {
        if !new.iter().any(|(p, _)| p == path) {
            diffs.push(format!("{path} ({w} there) is not in the run's config"));
        }
    }
    const SHOWN: usize = 6;
    let more = diffs.len().saturating_sub(SHOWN);
    diffs.truncate(SHOWN);
    let mut msg = format!(
        "checkpoint belongs to another run: {}",
        if diffs.is_empty() {
            "its config differs from the run's".to_string()
        } else {
            diffs.join("; ")
        }
    );
    if more > 0 {
        msg.push_str(&format!(" (and {more} more)"));
    }
    Err(msg)
}

/// The leaves of a value's pretty `Debug` form as `(path, value)`: struct fields by name,
/// list and tuple items by index (`hgr.game.t_student`, `layers.0.rows`).
fn debug_fields(value: &impl std::fmt::Debug) -> Vec<(String, String)> {
    let text = format!("{value:#?}");
    let mut path: Vec<String> = Vec::new();
    let mut index: Vec<usize> = Vec::new();
    let mut out = Vec::new();
    for line in text.lines() {
        let t = line.trim();
        let t = t.strip_suffix(',').unwrap_or(t);
        if matches!(t, "}" | "]" | ")") {
            path.pop();
            index.pop();
            continue;
        }
        let named = t.split_once(": ").filter(|(n, _)| {
            !n.is_empty() && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        });
        let (name, v) = match named {
            Some((n, v)) => (n.to_string(), v),
            None => match index.last_mut() {
                Some(i) => {
                    *i += 1;
                    ((*i - 1).to_string(), t)
                }
                // The value's own opening line (`HgrConfig {`).
                None => (String::new(), t),
            },
        };
        if v.ends_with(['{', '[', '(']) {
            path.push(name);
            index.push(0);
            continue;
        }
        let full: Vec<&str> = path
            .iter()
            .map(String::as_str)
            .chain([name.as_str()])
            .filter(|s| !s.is_empty())
            .collect();
        out.push((full.join("."), v.to_string()));
    }
    out
}

/// Magic bytes at the start of every checkpoint.
pub const CHECKPOINT_MAGIC: [u8; 8] = *b"HGR-CKPT";
/// The checkpoint format version: the envelope's and the payloads' layout. Bump it when any
/// checkpointed struct changes shape (a config field added, say), so an old checkpoint is
/// refused by its version instead of failing to decode; the integration test
/// `checkpoint::config_layout_is_pinned_to_the_format_version` fails until it is bumped.
/// History: 1, the first; 2, `[hgr.student_finetune]` (entropy, advantage normalisation and
/// discount of the student in fine-tuning) joined the HGR config; 3, its softmax
/// temperature (`temperature`, `temperature_end`), `hgr.deploy_best` and the HGR
/// checkpoint's best agent; 4, the HGR checkpoint's last evaluation carries
/// `eval/greedy_success_rate`; 5, `[hgr.student_finetune]`'s `fresh_value` and
/// `restart_optimizer`; 6, its `gae_lambda`, `lr_scale` and `epochs`, and
/// `hgr.teacher_log_std`; 7, one HGR for both environments: an HGR checkpoint (MazeBase's or
/// AntGather's) records `[hgr]`'s settings and the environment's record, its best agent a
/// score, and a flat one the maze's record instead of the `[env]` section; 8, one config
/// shape: an SNN4HRL checkpoint (either environment's) records `[snn4hrl]` with the ant's
/// `cell_size`; 9, `[hgr.game]`'s `progress_reward`; 10, `hgr.relative_codes`; 11,
/// `[hgr.teacher_imitation]`; 12, `hgr.teacher_shaping`; 13, `hgr.teacher_goals`.
pub const CHECKPOINT_VERSION: u16 = 13;

/// Wraps an algorithm's serialised checkpoint in the envelope (module doc).
pub fn seal(algo: &str, payload: &[u8]) -> Vec<u8> {
    assert!(
        algo.len() <= usize::from(u8::MAX),
        "algorithm names are short"
    );
    let mut out = Vec::with_capacity(payload.len() + 32);
    out.extend_from_slice(&CHECKPOINT_MAGIC);
    out.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
    out.push(algo.len() as u8);
    out.extend_from_slice(algo.as_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(payload);
    let crc = hgr_runtime::crc32::crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// The payload of a checkpoint written by `algo`, after checking the magic, version, name,
/// length and checksum; an error saying which check failed.
pub fn unseal<'a>(bytes: &'a [u8], algo: &str) -> Result<&'a [u8], String> {
    if bytes.len() < 11 || bytes[..8] != CHECKPOINT_MAGIC {
        return Err("not an hgr checkpoint (bad magic)".into());
    }
    let version = u16::from_le_bytes([bytes[8], bytes[9]]);
    if version != CHECKPOINT_VERSION {
        return Err(format!(
            "checkpoint format version {version} is not supported (this build reads \
             {CHECKPOINT_VERSION}): it was written by {} build of hgr",
            if version < CHECKPOINT_VERSION {
                "an older"
            } else {
                "a newer"
            }
        ));
    }
    let n = usize::from(bytes[10]);
    let Some(name) = bytes.get(11..11 + n) else {
        return Err("checkpoint is truncated (algorithm name)".into());
    };
    if name != algo.as_bytes() {
        return Err(format!(
            "checkpoint was written by algorithm `{}`, not `{algo}`",
            String::from_utf8_lossy(name)
        ));
    }
    let at = 11 + n;
    let Some(len) = bytes.get(at..at + 8) else {
        return Err("checkpoint is truncated (payload length)".into());
    };
    let len = u64::from_le_bytes(len.try_into().unwrap_or_else(|_| unreachable!()));
    let body = at + 8;
    let expected = usize::try_from(len)
        .ok()
        .and_then(|l| l.checked_add(body + 4))
        .ok_or("checkpoint payload length is impossible")?;
    if bytes.len() != expected {
        return Err(format!(
            "checkpoint is {} bytes, its header says {expected} (truncated or extended)",
            bytes.len()
        ));
    }
    let (content, crc) = bytes.split_at(expected - 4);
    let crc = u32::from_le_bytes(crc.try_into().unwrap_or_else(|_| unreachable!()));
    if hgr_runtime::crc32::crc32(content) != crc {
        return Err("checkpoint checksum does not match: the file is corrupt".into());
    }
    Ok(&content[body..])
}

/// [`seal`] of a postcard-encoded value.
pub fn encode<T: Serialize>(algo: &str, value: &T) -> Result<Vec<u8>> {
    let payload = postcard::to_allocvec(value).context("could not encode the checkpoint")?;
    Ok(seal(algo, &payload))
}

/// The value [`encode`] wrote, checked by [`unseal`]; trailing payload bytes are an error.
pub fn decode<T: DeserializeOwned>(bytes: &[u8], algo: &str) -> Result<T, String> {
    let payload = unseal(bytes, algo)?;
    let (value, rest) = postcard::take_from_bytes(payload).map_err(|e| {
        format!(
            "checkpoint payload does not decode ({e}): the file is damaged, or a build of \
                 hgr with another checkpoint layout wrote it under the same format version"
        )
    })?;
    if !rest.is_empty() {
        return Err(format!(
            "checkpoint payload has {} unexpected trailing bytes",
            rest.len()
        ));
    }
    Ok(value)
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, fsync, rename
/// over `path`, fsync of the folder. A reader (or a resumed run) sees the old content or the
/// new, never a mix.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .with_context(|| format!("{} has no file name", path.display()))?;
    let mut tmp_name = name.to_os_string();
    tmp_name.push(".tmp");
    let tmp = dir.join(tmp_name);
    let written = File::create(&tmp)
        .with_context(|| format!("could not create {}", tmp.display()))
        .and_then(|mut file| {
            file.write_all(bytes)
                .and_then(|()| file.sync_all())
                .with_context(|| format!("could not write {}", tmp.display()))
        })
        .and_then(|()| {
            fs::rename(&tmp, path).with_context(|| {
                format!("could not rename {} to {}", tmp.display(), path.display())
            })
        });
    if let Err(e) = written {
        // A half-written temporary file would keep a full disk full: it goes too.
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    // The rename itself is durable only once the folder is synced.
    File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("could not sync the folder {}", dir.display()))
}

/// The most bytes read from a config file (`--config`, `config.json`): 1 MiB, a thousand
/// times a full config's size.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// The most bytes read from a checkpoint (`checkpoint.bin`, `--student-from`'s): 256 MiB.
pub const MAX_CHECKPOINT_BYTES: u64 = 1 << 28;
/// The most bytes read from a `metrics.csv`: 256 MiB (a 50 M-step run writes a few MB).
pub const MAX_METRICS_BYTES: u64 = 1 << 28;

/// The bytes of a user's file, at most `cap` of them (checked before the read where the file
/// has a size, so a huge file or `/dev/zero` is refused without reading it); `what` names the
/// file's kind in the error, which gives the cap.
pub fn read_capped(path: &Path, cap: u64, what: &str) -> Result<Vec<u8>> {
    Ok(hgr_runtime::read_capped(path, cap, what)?)
}

/// [`read_capped`] of a UTF-8 text file.
pub fn read_text_capped(path: &Path, cap: u64, what: &str) -> Result<String> {
    String::from_utf8(read_capped(path, cap, what)?)
        .map_err(|e| anyhow::anyhow!("{}: not UTF-8 text ({e})", path.display()))
}

/// A run directory (module doc) and its file names. One opened to write ([`RunDir::create`],
/// [`RunDir::resume`]) holds the folder's lock for as long as it or a clone lives.
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
    /// The writer's lock on `.lock` (none for a folder opened to read).
    lock: Option<Arc<File>>,
}

impl RunDir {
    /// `config.json`.
    pub const CONFIG: &'static str = "config.json";
    /// `metrics.csv`.
    pub const METRICS: &'static str = "metrics.csv";
    /// `checkpoint.bin`.
    pub const CHECKPOINT: &'static str = "checkpoint.bin";
    /// `curve.svg`.
    pub const PLOT: &'static str = "curve.svg";
    /// `agent.blob`.
    pub const BLOB: &'static str = "agent.blob";
    /// `.lock`: the writer's lock file.
    pub const LOCK: &'static str = ".lock";

    /// Creates the folder for a new run and takes its lock, before any training. A folder
    /// that already holds a run is refused (it would be overwritten), and so is one another
    /// trainer holds.
    pub fn create(root: &Path) -> Result<RunDir> {
        fs::create_dir_all(root)
            .with_context(|| format!("could not create the run folder {}", root.display()))?;
        // The lock first: of two trainers started at once on one folder, one gets it and
        // the other is refused, before either has written anything.
        let dir = RunDir {
            root: root.to_path_buf(),
            lock: Some(Self::lock(root)?),
        };
        for name in [Self::CONFIG, Self::METRICS, Self::CHECKPOINT] {
            if dir.path(name).exists() {
                bail!(
                    "{} already holds a run ({name} exists): continue it with `trainer train \
                     --resume {}`, or choose another --out",
                    root.display(),
                    root.display()
                );
            }
        }
        Ok(dir)
    }

    /// An existing run's folder opened to continue it: its lock taken (refused while another
    /// trainer holds it; a lock left by a killed process is free) and the temporary files a
    /// killed write left behind removed.
    pub fn resume(root: &Path) -> Result<RunDir> {
        let mut dir = Self::open(root)?;
        dir.lock = Some(Self::lock(root)?);
        let entries =
            fs::read_dir(root).with_context(|| format!("could not list {}", root.display()))?;
        for entry in entries {
            let path = entry
                .with_context(|| format!("could not list {}", root.display()))?
                .path();
            if path.extension().is_some_and(|e| e == "tmp") && path.is_file() {
                fs::remove_file(&path).with_context(|| {
                    format!(
                        "could not remove the stale temporary file {}",
                        path.display()
                    )
                })?;
            }
        }
        Ok(dir)
    }

    /// Takes the folder's writer lock: `.lock` locked exclusively (without waiting) and our
    /// process id written into it for the message another trainer gets.
    fn lock(root: &Path) -> Result<Arc<File>> {
        use std::io::{Read, Seek};
        let path = root.join(Self::LOCK);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| {
                format!(
                    "the run folder {} is not writable (could not create {})",
                    root.display(),
                    path.display()
                )
            })?;
        match file.try_lock() {
            Ok(()) => {}
            Err(fs::TryLockError::WouldBlock) => {
                // The holder writes its process id just after it takes the lock: give it a
                // moment (a process id is a few bytes; a lock file is never read past 64).
                let mut pid = None;
                for _ in 0..50 {
                    let mut text = String::new();
                    let _ = (&file).seek(std::io::SeekFrom::Start(0));
                    let _ = (&file).take(64).read_to_string(&mut text);
                    pid = text.trim().parse::<u32>().ok();
                    if pid.is_some() {
                        break;
                    }
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                let holder = pid.map_or("another process".to_string(), |pid| {
                    format!("process {pid}")
                });
                bail!(
                    "{} is in use: {holder} is writing a run there (it holds {}); wait for \
                     it to end or stop it, or choose another --out",
                    root.display(),
                    path.display()
                );
            }
            Err(fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("could not lock {}", path.display()));
            }
        }
        file.set_len(0)
            .and_then(|()| writeln!(file, "{}", std::process::id()))
            .with_context(|| format!("could not write {}", path.display()))?;
        Ok(Arc::new(file))
    }

    /// An existing run's folder (it must hold `config.json`), opened to read.
    pub fn open(root: &Path) -> Result<RunDir> {
        let dir = RunDir {
            root: root.to_path_buf(),
            lock: None,
        };
        if !dir.path(Self::CONFIG).is_file() {
            bail!(
                "{} is not a run folder: it has no {}",
                root.display(),
                Self::CONFIG
            );
        }
        Ok(dir)
    }

    /// The folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// A file of the run.
    pub fn path(&self, name: &str) -> PathBuf {
        self.root.join(name)
    }

    /// The saved config's text (at most [`MAX_CONFIG_BYTES`]).
    pub fn read_config(&self) -> Result<String> {
        read_text_capped(&self.path(Self::CONFIG), MAX_CONFIG_BYTES, "a config")
    }

    /// Saves the config (atomically).
    pub fn write_config(&self, text: &str) -> Result<()> {
        write_atomic(&self.path(Self::CONFIG), text.as_bytes())
    }

    /// The last checkpoint's bytes, if there is one (at most [`MAX_CHECKPOINT_BYTES`]).
    pub fn read_checkpoint(&self) -> Result<Option<Vec<u8>>> {
        let p = self.path(Self::CHECKPOINT);
        if !p.exists() {
            return Ok(None);
        }
        read_capped(&p, MAX_CHECKPOINT_BYTES, "a checkpoint").map(Some)
    }
}

/// The metrics CSV: one row per epoch, flushed per row; on resume the rows past the
/// checkpoint are dropped first.
#[derive(Debug)]
struct MetricsLog {
    out: BufWriter<File>,
    path: PathBuf,
    /// The header, once known (read back on resume, else the first row's names).
    columns: Option<Vec<String>>,
}

/// What the plot draws of one epoch.
#[derive(Debug, Clone, Copy)]
struct CurvePoint {
    step: f64,
    success: Option<f64>,
    eval: Option<f64>,
    /// The row's `stage` (0 pretraining, 1 fine-tuning); `None` for algorithms without one.
    stage: Option<f64>,
    /// `charts/success_rate` of a pretraining row: the game's success, not the task's.
    game: Option<f64>,
}

impl CurvePoint {
    fn of(step: f64, num: impl Fn(&str) -> Option<f64>, series: [&str; 2]) -> CurvePoint {
        let stage = num("stage");
        CurvePoint {
            step,
            success: num(series[0]),
            eval: num(series[1]),
            stage,
            game: if stage == Some(0.0) {
                num("charts/success_rate")
            } else {
                None
            },
        }
    }

    fn pretraining(&self) -> bool {
        self.stage == Some(0.0)
    }
}

impl MetricsLog {
    /// Opens `path` so that it holds the header and exactly the rows with `global_step ≤
    /// keep_until` (all rows a checkpoint at that step had reported), rewriting it
    /// atomically if rows must go; returns the kept rows' curve points.
    fn open(
        path: &Path,
        keep_until: u64,
        series: [&str; 2],
    ) -> Result<(MetricsLog, Vec<CurvePoint>)> {
        let text = if path.exists() {
            read_text_capped(path, MAX_METRICS_BYTES, "a metrics.csv")?
        } else {
            String::new()
        };
        let mut lines = text.split_inclusive('\n');
        let mut kept = String::new();
        let mut columns = None;
        let mut points = Vec::new();
        // A header without its newline is a header the killed run did not finish.
        if let Some(header) = lines.next().filter(|h| h.ends_with('\n')) {
            let cols: Vec<String> = header.trim_end().split(',').map(str::to_owned).collect();
            kept.push_str(header);
            let at = |name: &str| cols.iter().position(|c| c == name);
            let step_at = at("global_step");
            for (at_line, line) in (2..).zip(lines) {
                // A row without its newline was cut off by the kill.
                if !line.ends_with('\n') {
                    break;
                }
                let values: Vec<&str> = line.trim_end().split(',').collect();
                let num = |i: Option<usize>| i.and_then(|i| values.get(i)?.parse::<f64>().ok());
                let Some(step) = num(step_at) else {
                    bail!(
                        "{} line {at_line}: the row has no readable global_step; the file is \
                         damaged",
                        path.display()
                    );
                };
                // Rows past the checkpoint go, whole or not.
                if step > keep_until as f64 {
                    break;
                }
                // A kept row that is malformed was not a kill's doing: named, not dropped.
                if values.len() != cols.len() {
                    bail!(
                        "{} line {at_line}: {} fields under a header of {}; the file is \
                         damaged (a row written onto a torn one?), so the run cannot resume \
                         from it as it is",
                        path.display(),
                        values.len(),
                        cols.len()
                    );
                }
                if let Some((i, v)) =
                    (values.iter().enumerate()).find(|(_, v)| v.parse::<f64>().is_err())
                {
                    bail!(
                        "{} line {at_line}: {} = `{v}` is not a number; the file is damaged",
                        path.display(),
                        cols[i]
                    );
                }
                kept.push_str(line);
                points.push(CurvePoint::of(step, |name| num(at(name)), series));
            }
            columns = Some(cols);
        }
        if kept.len() != text.len() {
            write_atomic(path, kept.as_bytes())?;
        }
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("could not open {}", path.display()))?;
        Ok((
            MetricsLog {
                out: BufWriter::new(file),
                path: path.to_path_buf(),
                columns,
            },
            points,
        ))
    }

    fn write(&mut self, row: &Row) -> Result<()> {
        let names: Vec<&str> = row.iter().map(|(n, _)| *n).collect();
        match &self.columns {
            None => {
                writeln!(self.out, "{}", names.join(","))
                    .with_context(|| format!("could not write {}", self.path.display()))?;
                self.columns = Some(names.iter().map(|s| (*s).to_owned()).collect());
            }
            Some(cols) if !cols.iter().map(String::as_str).eq(names.iter().copied()) => {
                bail!(
                    "metrics columns changed in {}: the file has {}, the run reports {}",
                    self.path.display(),
                    cols.join(","),
                    names.join(",")
                )
            }
            Some(_) => {}
        }
        let values: Vec<String> = row.iter().map(|(_, v)| format!("{v}")).collect();
        writeln!(self.out, "{}", values.join(","))
            .and_then(|()| self.out.flush())
            .with_context(|| format!("could not write {}", self.path.display()))
    }
}

/// What the progress line says of an epoch: the stage and the figure that matters in it
/// (the game's success in pretraining, the curve's training metric otherwise); `-` where the
/// epoch has no value.
fn progress_status(p: &CurvePoint, curve: &Curve) -> String {
    let num = |v: Option<f64>| {
        v.filter(|v| v.is_finite())
            .map_or_else(|| "-".to_owned(), |v| format!("{v:.3}"))
    };
    match p.stage {
        Some(_) if p.pretraining() => format!("pretraining game, game success {}", num(p.game)),
        Some(_) => format!("fine-tuning, {} {}", curve.task_label, num(p.success)),
        None => format!("{} {}", curve.y_label, num(p.success)),
    }
}

fn value(row: &Row, name: &str) -> Option<f64> {
    row.iter().find(|(n, _)| *n == name).map(|&(_, v)| v)
}

/// A plotted metric: its name, its colour and how to read it from a point.
type Series = fn(&CurvePoint) -> Option<f64>;

/// What `curve.svg` draws: a training and an evaluation metric against environment steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Curve {
    /// The y axis' label.
    pub y_label: &'static str,
    /// The training metric (the first series) and the evaluation metric.
    pub series: [&'static str; 2],
    /// The y axis is [0, 1] (rates); otherwise it spans the values drawn.
    pub unit_range: bool,
    /// The training metric's name once the task is trained (after a pretraining game).
    pub task_label: &'static str,
}

impl Curve {
    /// MazeBase: `charts/success_rate` and `eval/success_rate` on [0, 1].
    pub const SUCCESS: Curve = Curve {
        y_label: "success rate",
        series: ["charts/success_rate", "eval/success_rate"],
        unit_range: true,
        task_label: "task success",
    };
    /// AntGather: `charts/episode_reward` and `eval/episode_reward`.
    pub const REWARD: Curve = Curve {
        y_label: "episode reward",
        series: ["charts/episode_reward", "eval/episode_reward"],
        unit_range: false,
        task_label: "episode reward",
    };
}

/// The learning curve as a self-contained SVG: the curve's training metric and, where the
/// run evaluates, its evaluation metric against environment steps (non-finite values, such
/// as a metric a stage does not report, are left out).
fn plot_svg(title: &str, curve: &Curve, points: &[CurvePoint]) -> String {
    const W: f64 = 720.0;
    const H: f64 = 420.0;
    const L: f64 = 64.0;
    const R: f64 = 24.0;
    const T: f64 = 40.0;
    const B: f64 = 48.0;
    let max_step = points.iter().map(|p| p.step).fold(1.0, f64::max);
    let x = |s: f64| L + (W - L - R) * s / max_step;
    let (lo, hi) = if curve.unit_range {
        (0.0, 1.0)
    } else {
        let finite = points
            .iter()
            .flat_map(|p| [p.success, p.eval])
            .flatten()
            .filter(|v| v.is_finite());
        let (lo, hi) = finite.fold((0.0f64, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
        if hi - lo < 1e-9 {
            (lo, lo + 1.0)
        } else {
            (lo, hi)
        }
    };
    let y = |v: f64| T + (H - T - B) * (1.0 - ((v - lo) / (hi - lo)).clamp(0.0, 1.0));
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" \
         viewBox=\"0 0 {W} {H}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"{W}\" height=\"{H}\" fill=\"white\"/>\n\
         <text x=\"{L}\" y=\"24\" font-size=\"14\">{}</text>\n",
        escape(title)
    );
    for i in 0..=5 {
        let frac = f64::from(i) / 5.0;
        let v = lo + (hi - lo) * frac;
        svg += &format!(
            "<line x1=\"{L}\" x2=\"{}\" y1=\"{y:.1}\" y2=\"{y:.1}\" stroke=\"#ddd\"/>\
             <text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{v:.1}</text>\n",
            W - R,
            L - 6.0,
            y(v) + 4.0,
            y = y(v)
        );
        let s = max_step * frac;
        svg += &format!(
            "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n",
            x(s),
            H - B + 16.0,
            human(s)
        );
    }
    svg += &format!(
        "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">environment steps</text>\n\
         <text x=\"16\" y=\"{:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 16 {:.1})\">\
         {}</text>\n",
        (L + W - R) / 2.0,
        H - 12.0,
        (T + H - B) / 2.0,
        (T + H - B) / 2.0,
        curve.y_label
    );
    // A run with a pretraining game: the game's success (a rate; drawn on rate plots) apart
    // from the task's training metric, and a line where fine-tuning starts.
    let staged = points.iter().any(CurvePoint::pretraining);
    let switch = points
        .iter()
        .position(|p| p.stage.is_some_and(|s| s != 0.0))
        .filter(|_| staged)
        .map(|i| points[i.saturating_sub(1)].step);
    if let Some(at) = switch {
        svg += &format!(
            "<line x1=\"{x:.1}\" x2=\"{x:.1}\" y1=\"{T}\" y2=\"{}\" stroke=\"#888\" \
             stroke-dasharray=\"4 3\"/><text x=\"{:.1}\" y=\"{}\" fill=\"#555\">\
             fine-tuning starts</text>\n",
            H - B,
            x(at) + 4.0,
            H - B - 6.0,
            x = x(at)
        );
    }
    let train_label = if staged {
        format!("{} (task, fine-tuning)", curve.series[0])
    } else {
        curve.series[0].to_owned()
    };
    let mut series: Vec<(String, &str, Series)> = Vec::new();
    if staged && curve.unit_range {
        series.push((
            "charts/success_rate (pretraining game)".into(),
            "#2ca02c",
            |p| p.game,
        ));
    }
    series.push((train_label, "#1f77b4", |p| {
        p.success.filter(|_| !p.pretraining())
    }));
    series.push((curve.series[1].into(), "#d62728", |p| p.eval));
    let mut legend_y = T + 8.0;
    for (name, colour, get) in series {
        let pts: Vec<String> = points
            .iter()
            .filter_map(|p| {
                get(p)
                    .filter(|v| v.is_finite())
                    .map(|v| format!("{:.1},{:.1}", x(p.step), y(v)))
            })
            .collect();
        if pts.is_empty() {
            continue;
        }
        svg += &format!(
            "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\" points=\"{}\"/>\n\
             <line x1=\"{}\" x2=\"{}\" y1=\"{legend_y}\" y2=\"{legend_y}\" stroke=\"{colour}\" \
             stroke-width=\"2\"/><text x=\"{}\" y=\"{}\">{}</text>\n",
            pts.join(" "),
            L + 12.0,
            L + 36.0,
            L + 42.0,
            legend_y + 4.0,
            escape(&name)
        );
        legend_y += 16.0;
    }
    svg += &format!(
        "<rect x=\"{L}\" y=\"{T}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#333\"/>\n\
         </svg>\n",
        W - L - R,
        H - T - B
    );
    svg
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// `1.2M`, `350k`, `0`: short axis labels.
fn human(v: f64) -> String {
    if v >= 1e6 {
        format!("{:.1}M", v / 1e6)
    } else if v >= 1e3 {
        format!("{:.0}k", v / 1e3)
    } else {
        format!("{v:.0}")
    }
}

/// How a run is driven (from [`crate::config::RunConfig`]).
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Stop once this many environment steps are done.
    pub total_steps: u64,
    /// Checkpoint every this many epochs (and at the end).
    pub checkpoint_every: u64,
    /// Redraw the plot every this many epochs (and at the end).
    pub plot_every: u64,
    /// The plot's title.
    pub title: String,
    /// What the plot draws.
    pub curve: Curve,
    /// Show a progress bar on stderr (it stays hidden when stderr is not a terminal).
    pub progress: bool,
    /// Print nothing (an MPI rank other than 0, whose rank 0 says it all).
    pub quiet: bool,
}

/// What a finished run reports.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    /// Environment steps at the end.
    pub global_step: u64,
    /// Epochs run by this invocation.
    pub epochs: u64,
    /// `charts/success_rate` of the last epoch run, if any ran.
    pub last_success_rate: Option<f64>,
    /// Whether a blob was written.
    pub blob_written: bool,
}

/// Trains `alg` in `dir` until `opts.total_steps`, starting from whatever step `alg` is at
/// (0 for a new run, the checkpoint's for a resumed one).
pub fn train<A: Algorithm + ?Sized>(
    alg: &mut A,
    dir: &RunDir,
    opts: &RunOptions,
) -> Result<RunSummary> {
    let start_step = alg.global_step();
    let (mut log, mut points) =
        MetricsLog::open(&dir.path(RunDir::METRICS), start_step, opts.curve.series)?;
    let mut epoch = points.len() as u64;
    let bar = if opts.progress {
        ProgressBar::with_draw_target(Some(opts.total_steps), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {human_pos}/{human_len} steps  {msg}  [{elapsed_precise}, eta {eta}]",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(start_step.min(opts.total_steps));
    // Lines that must be seen even without a terminal (the bar is hidden then).
    let say = |msg: String| {
        if !opts.quiet {
            bar.suspend(|| eprintln!("{msg}"));
        }
    };
    let t0 = Instant::now();
    let mut summary = RunSummary {
        global_step: start_step,
        epochs: 0,
        last_success_rate: None,
        blob_written: false,
    };
    while alg.global_step() < opts.total_steps {
        let row = alg.iterate().map_err(|e| {
            anyhow::anyhow!(
                "{e} (epoch {}); {} keeps the last checkpoint",
                epoch + 1,
                dir.root().display()
            )
        })?;
        epoch += 1;
        summary.epochs += 1;
        log.write(&row)?;
        let success = value(&row, "charts/success_rate");
        summary.last_success_rate = success;
        let [_, eval_name] = opts.curve.series;
        let point = CurvePoint::of(
            alg.global_step() as f64,
            |n| value(&row, n),
            opts.curve.series,
        );
        let status = progress_status(&point, &opts.curve);
        points.push(point);
        let sps = value(&row, "charts/SPS").unwrap_or(0.0);
        bar.set_position(alg.global_step().min(opts.total_steps));
        let eval = value(&row, eval_name)
            .filter(|e| e.is_finite())
            .map(|e| format!("  eval {e:.3}"))
            .unwrap_or_default();
        bar.set_message(format!("{status}  SPS {sps:.0}{eval}"));
        let finished = alg.global_step() >= opts.total_steps;
        if epoch.is_multiple_of(opts.plot_every) || finished {
            write_atomic(
                &dir.path(RunDir::PLOT),
                plot_svg(&opts.title, &opts.curve, &points).as_bytes(),
            )?;
        }
        if epoch.is_multiple_of(opts.checkpoint_every) || finished {
            write_atomic(&dir.path(RunDir::CHECKPOINT), &alg.checkpoint()?)?;
            if bar.is_hidden() {
                say(format!(
                    "epoch {epoch}: step {} of {}, {status}{eval}, checkpoint written",
                    alg.global_step(),
                    opts.total_steps,
                ));
            }
        }
    }
    bar.finish_and_clear();
    // A run resumed after its end (or asked for no more steps) still gets its final files.
    if summary.epochs == 0 {
        write_atomic(
            &dir.path(RunDir::PLOT),
            plot_svg(&opts.title, &opts.curve, &points).as_bytes(),
        )?;
        if !dir.path(RunDir::CHECKPOINT).exists() {
            write_atomic(&dir.path(RunDir::CHECKPOINT), &alg.checkpoint()?)?;
        }
    }
    match alg.export_blob()? {
        Some(blob) => {
            write_atomic(&dir.path(RunDir::BLOB), &blob)?;
            summary.blob_written = true;
            if let Some(note) = alg.blob_note() {
                say(note);
            }
        }
        None => say(format!(
            "{}: no weight blob exported (the runtime deploys teacher + student + phi and \
             nothing else; this algorithm's agent is not that: flat PPO has no hierarchy, \
             HRAC projects its subgoals, SNN4HRL has a manager over skills)",
            alg.name()
        )),
    }
    summary.global_step = alg.global_step();
    say(format!(
        "done: {} epochs, {} environment steps in {:.1} s; results in {}",
        summary.epochs,
        summary.global_step,
        t0.elapsed().as_secs_f64(),
        dir.root().display()
    ));
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_round_trips_and_rejects_damage() {
        let sealed = seal("flat", b"payload");
        assert_eq!(unseal(&sealed, "flat").unwrap(), b"payload");
        assert!(unseal(&sealed, "hgr").unwrap_err().contains("`flat`"));
        assert!(unseal(&sealed[..sealed.len() - 1], "flat").is_err());
        let mut flipped = sealed.clone();
        flipped[24] ^= 1; // inside the payload (the header is 23 bytes)
        assert!(unseal(&flipped, "flat").unwrap_err().contains("corrupt"));
        assert!(unseal(b"junk", "flat").unwrap_err().contains("magic"));
        let older_v = CHECKPOINT_VERSION - 1;
        let mut older = sealed.clone();
        older[8..10].copy_from_slice(&older_v.to_le_bytes());
        let e = unseal(&older, "flat").unwrap_err();
        assert!(
            e.contains(&format!("version {older_v}")) && e.contains("older build"),
            "{e}"
        );
        let newer_v = CHECKPOINT_VERSION + 1;
        let mut newer = sealed;
        newer[8..10].copy_from_slice(&newer_v.to_le_bytes());
        let e = unseal(&newer, "flat").unwrap_err();
        assert!(
            e.contains(&format!("version {newer_v}")) && e.contains("newer build"),
            "{e}"
        );
    }

    #[test]
    fn plot_lists_only_series_present() {
        let pts = [
            CurvePoint {
                step: 10.0,
                success: Some(0.5),
                eval: None,
                stage: None,
                game: None,
            },
            CurvePoint {
                step: 20.0,
                success: Some(0.7),
                eval: None,
                stage: None,
                game: None,
            },
        ];
        let svg = plot_svg("t", &Curve::SUCCESS, &pts);
        assert!(svg.contains("charts/success_rate"));
        assert!(!svg.contains("eval/success_rate"));
        assert!(!svg.contains("fine-tuning starts"));
        assert!(svg.ends_with("</svg>\n"));
    }

    /// A pretraining game then fine-tuning: the game's success is its own series, the task's
    /// starts at the switch, and a line marks it.
    #[test]
    fn plot_names_the_game_apart_from_the_task_and_marks_the_switch() {
        let row = |step: f64, stage: f64, success: f64| {
            let row: Row = vec![
                ("global_step", step),
                ("stage", stage),
                ("charts/success_rate", success),
                ("eval/success_rate", 0.0),
            ];
            CurvePoint::of(step, |n| value(&row, n), Curve::SUCCESS.series)
        };
        let pts = [
            row(10.0, 0.0, 0.8),
            row(20.0, 0.0, 0.9),
            row(30.0, 1.0, 0.05),
        ];
        assert_eq!(pts[1].game, Some(0.9));
        assert_eq!(pts[2].game, None);
        let svg = plot_svg("t", &Curve::SUCCESS, &pts);
        assert!(
            svg.contains("charts/success_rate (pretraining game)"),
            "{svg}"
        );
        assert!(
            svg.contains("charts/success_rate (task, fine-tuning)"),
            "{svg}"
        );
        assert_eq!(svg.matches("fine-tuning starts").count(), 1);
        // The task's series has the fine-tuning point only; the game's the two others.
        assert_eq!(svg.matches("<polyline").count(), 3);
        assert_eq!(
            progress_status(&pts[0], &Curve::SUCCESS),
            "pretraining game, game success 0.800"
        );
        assert_eq!(
            progress_status(&pts[2], &Curve::SUCCESS),
            "fine-tuning, task success 0.050"
        );
        let mut ant = row(5.0, 0.0, f64::NAN);
        ant.success = Some(f64::NAN);
        assert_eq!(
            progress_status(&ant, &Curve::REWARD),
            "pretraining game, game success -"
        );
    }
}
