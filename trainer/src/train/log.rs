//! `RUN_DIR/metrics.jsonl`: one JSON object per optimizer step (step, loss, each loss term, lr,
//! gradient norm, views/s, data-wait and step time). On resume the lines after the checkpoint are
//! dropped, since those steps run again.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::TrainError;
use super::parallel::LossTerms;

/// One line of `metrics.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepMetrics {
    /// Optimizer steps completed (1 for the first step).
    pub step: u64,
    /// The weighted total loss.
    pub loss: f64,
    /// Depth term on target views.
    pub depth: f64,
    /// Mask term on target views.
    pub mask: f64,
    /// Depth term on input views.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_depth: Option<f64>,
    /// Mask term on input views.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_mask: Option<f64>,
    /// The learning rate of this step.
    pub lr: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
    /// Views (input + target) processed per second of wall time.
    pub views_per_s: f64,
    /// Seconds spent waiting for the loader.
    pub data_wait_s: f64,
    /// Seconds of the gradient exchange between processes (0 for one process).
    #[serde(default)]
    pub allreduce_s: f64,
    /// Wall seconds of the whole step.
    pub step_s: f64,
}

/// Where a step's wall time went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTiming {
    /// Waiting for the loader.
    pub data_wait_s: f64,
    /// The gradient exchange between processes.
    pub allreduce_s: f64,
    /// The whole step.
    pub step_s: f64,
}

impl StepMetrics {
    /// The metrics of a step from its loss terms; `views` counts the global batch's views.
    pub fn new(step: u64, terms: &LossTerms, lr: f64, grad_norm: f64, views: usize, timing: StepTiming) -> Self {
        let StepTiming { data_wait_s, allreduce_s, step_s } = timing;
        StepMetrics {
            step,
            loss: terms.total,
            depth: terms.depth,
            mask: terms.mask,
            input_depth: terms.input_depth,
            input_mask: terms.input_mask,
            lr,
            grad_norm,
            views_per_s: views as f64 / step_s.max(1e-9),
            data_wait_s,
            allreduce_s,
            step_s,
        }
    }

    /// The loss terms of the step.
    pub fn terms(&self) -> LossTerms {
        let (input_depth, input_mask) = (self.input_depth, self.input_mask);
        LossTerms { total: self.loss, depth: self.depth, mask: self.mask, input_depth, input_mask }
    }
}

/// The open metrics file and the losses so far (for the plot).
pub struct MetricsLog {
    path: PathBuf,
    file: BufWriter<File>,
    /// (step, loss terms) of every logged step, in order.
    pub losses: Vec<(u64, LossTerms)>,
}

impl MetricsLog {
    /// Opens `run_dir/metrics.jsonl`, keeping only the lines of steps ≤ `keep_until`.
    pub fn open(run_dir: &Path, keep_until: u64) -> Result<MetricsLog, TrainError> {
        let path = run_dir.join("metrics.jsonl");
        let io = |source| TrainError::Io { path: path.clone(), source };
        let old = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(io(e)),
        };
        let mut kept = Vec::new();
        for (n, line) in old.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let m: StepMetrics = serde_json::from_str(line)
                .map_err(|e| TrainError::Checkpoint { path: path.clone(), reason: format!("line {}: {e}", n + 1) })?;
            if m.step <= keep_until {
                kept.push(m);
            }
        }
        let mut file = BufWriter::new(File::create(&path).map_err(io)?);
        for m in &kept {
            writeln!(file, "{}", serde_json::to_string(m).expect("metrics serialise")).map_err(io)?;
        }
        file.flush().map_err(io)?;
        let losses = kept.iter().map(|m| (m.step, m.terms())).collect();
        Ok(MetricsLog { path, file, losses })
    }

    /// Appends one step (flushed at once, so a killed run keeps its log).
    pub fn write(&mut self, metrics: &StepMetrics) -> Result<(), TrainError> {
        let line = serde_json::to_string(metrics).expect("metrics serialise");
        writeln!(self.file, "{line}")
            .and_then(|()| self.file.flush())
            .map_err(|source| TrainError::Io { path: self.path.clone(), source })?;
        self.losses.push((metrics.step, metrics.terms()));
        Ok(())
    }
}

/// Reads every line of a `metrics.jsonl`.
pub fn read_metrics(path: &Path) -> Result<Vec<StepMetrics>, TrainError> {
    let text = std::fs::read_to_string(path).map_err(|source| TrainError::Io { path: path.into(), source })?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            serde_json::from_str(l).map_err(|e| TrainError::Checkpoint { path: path.into(), reason: e.to_string() })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(step: u64) -> StepMetrics {
        let terms = LossTerms { total: step as f64, depth: 1.0, mask: 2.0, ..LossTerms::default() };
        StepMetrics::new(step, &terms, 1e-3, 0.5, 8, StepTiming { step_s: 0.25, ..StepTiming::default() })
    }

    #[test]
    fn reopening_drops_the_steps_after_the_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let mut log = MetricsLog::open(dir.path(), 0).unwrap();
        for s in 1..=5 {
            log.write(&metrics(s)).unwrap();
        }
        drop(log);
        let log = MetricsLog::open(dir.path(), 3).unwrap();
        let totals: Vec<(u64, f64)> = log.losses.iter().map(|(s, t)| (*s, t.total)).collect();
        assert_eq!(totals, [(1, 1.0), (2, 2.0), (3, 3.0)]);
        assert_eq!(log.losses[2].1, LossTerms { total: 3.0, depth: 1.0, mask: 2.0, ..LossTerms::default() });
        let back = read_metrics(&dir.path().join("metrics.jsonl")).unwrap();
        assert_eq!(back, [metrics(1), metrics(2), metrics(3)]);
        assert_eq!(back[0].views_per_s, 32.0);
        assert!(!std::fs::read_to_string(dir.path().join("metrics.jsonl")).unwrap().contains("input_depth"));
    }

    #[test]
    fn lines_of_older_runs_without_allreduce_s_still_read() {
        let dir = tempfile::tempdir().unwrap();
        let line = serde_json::to_string(&metrics(1)).unwrap().replace(",\"allreduce_s\":0.0", "");
        assert!(!line.contains("allreduce_s"), "{line}");
        std::fs::write(dir.path().join("metrics.jsonl"), format!("{line}\n")).unwrap();
        assert_eq!(MetricsLog::open(dir.path(), 5).unwrap().losses, [(1, metrics(1).terms())]);
    }
}
