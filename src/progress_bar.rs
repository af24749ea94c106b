//! The terminal progress bar of `scanforge run` (indicatif; hidden when stderr is not a terminal).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use scanforge_pipeline::Progress;
use std::sync::Mutex;

pub struct CliProgress {
    bar: ProgressBar,
    names: Vec<&'static str>,
    current: Mutex<usize>,
}

const STEPS_PER_STAGE: u64 = 100;

impl CliProgress {
    pub fn new(names: &[&'static str]) -> Self {
        let bar =
            ProgressBar::with_draw_target(Some(names.len() as u64 * STEPS_PER_STAGE), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        CliProgress { bar, names: names.to_vec(), current: Mutex::new(0) }
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Progress for CliProgress {
    fn stage(&self, name: &'static str, _index: usize, _total: usize) {
        let i = self.names.iter().position(|n| *n == name).unwrap_or(0);
        *self.current.lock().unwrap_or_else(|e| e.into_inner()) = i;
        self.bar.set_position(i as u64 * STEPS_PER_STAGE);
        self.bar.set_message(name);
    }

    fn fraction(&self, fraction: f64) {
        let i = *self.current.lock().unwrap_or_else(|e| e.into_inner());
        self.bar.set_position(i as u64 * STEPS_PER_STAGE + (fraction.clamp(0.0, 1.0) * STEPS_PER_STAGE as f64) as u64);
    }

    fn cancelled(&self) -> bool {
        false
    }
}
