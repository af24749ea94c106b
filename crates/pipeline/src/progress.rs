use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// How a running pipeline reports where it is and learns that it should stop. Stages call
/// `fraction` and `cancelled` from inside their long loops, so a cancel reaches them promptly.
pub trait Progress: Send + Sync {
    /// A stage begins (`index` of `total`).
    fn stage(&self, name: &'static str, index: usize, total: usize);
    /// How far the current stage is, 0–1.
    fn fraction(&self, fraction: f64);
    /// Whether the job should stop now.
    fn cancelled(&self) -> bool;
}

/// Reports nothing and never cancels.
pub struct NoProgress;

impl Progress for NoProgress {
    fn stage(&self, _: &'static str, _: usize, _: usize) {}
    fn fraction(&self, _: f64) {}
    fn cancelled(&self) -> bool {
        false
    }
}

/// A shareable cancel signal.
#[derive(Debug, Clone, Default)]
pub struct CancelFlag(Arc<AtomicBool>);

impl CancelFlag {
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}
