//! A job's live progress: which stage runs, how far it is, and each stage's timing, shared
//! between the blocking pipeline thread (which writes it) and the heartbeat (which stores it).

use crate::queue::{ProgressUpdate, StageProgress};
use scanforge_pipeline::{CancelFlag, Progress};
use std::sync::Mutex;
use std::time::Instant;

pub struct JobProgress {
    inner: Mutex<Inner>,
    cancel: CancelFlag,
}

struct Inner {
    stages: Vec<StageProgress>,
    current: Option<(usize, Instant)>,
}

impl JobProgress {
    /// Progress over the given stage names, all pending.
    pub fn new(stage_names: &[&str]) -> Self {
        let stages = stage_names
            .iter()
            .map(|n| StageProgress { name: n.to_string(), state: "pending".into(), seconds: 0.0, progress: 0.0 })
            .collect();
        JobProgress { inner: Mutex::new(Inner { stages, current: None }), cancel: CancelFlag::default() }
    }

    pub fn cancel(&self) {
        self.cancel.cancel();
    }

    /// Marks the running stage done.
    pub fn finish(&self) {
        let mut inner = self.lock();
        inner.close_current();
    }

    /// A snapshot for the queue.
    pub fn update(&self) -> ProgressUpdate {
        let inner = self.lock();
        let mut stages = inner.stages.clone();
        if let Some((i, started)) = inner.current {
            stages[i].seconds = started.elapsed().as_secs_f64();
        }
        let total = stages.len().max(1) as f64;
        let progress = stages.iter().map(|s| if s.state == "done" { 1.0 } else { s.progress }).sum::<f64>() / total;
        let stage = inner
            .current
            .map(|(i, _)| stages[i].name.clone())
            .or_else(|| stages.iter().rev().find(|s| s.state == "done").map(|s| s.name.clone()));
        ProgressUpdate { stage, progress: progress.clamp(0.0, 1.0), stages }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Inner {
    fn close_current(&mut self) {
        if let Some((i, started)) = self.current.take() {
            let s = &mut self.stages[i];
            s.state = "done".into();
            s.progress = 1.0;
            s.seconds = started.elapsed().as_secs_f64();
        }
    }
}

impl Progress for JobProgress {
    fn stage(&self, name: &'static str, _index: usize, _total: usize) {
        let mut inner = self.lock();
        inner.close_current();
        if let Some(i) = inner.stages.iter().position(|s| s.name == name) {
            inner.stages[i].state = "running".into();
            inner.current = Some((i, Instant::now()));
        }
    }

    fn fraction(&self, fraction: f64) {
        let mut inner = self.lock();
        if let Some((i, _)) = inner.current {
            inner.stages[i].progress = fraction.clamp(0.0, 1.0);
        }
    }

    fn cancelled(&self) -> bool {
        self.cancel.is_cancelled()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overall_progress_counts_done_stages_and_the_running_fraction() {
        let p = JobProgress::new(&["load", "thin", "write", "evaluate"]);
        p.stage("load", 0, 4);
        p.stage("thin", 1, 4);
        p.fraction(0.5);
        let u = p.update();
        assert_eq!(u.stage.as_deref(), Some("thin"));
        assert!((u.progress - 1.5 / 4.0).abs() < 1e-12, "{}", u.progress);
        assert_eq!(u.stages[0].state, "done");
        p.finish();
        assert_eq!(p.update().stages[1].state, "done");
    }
}
