//! The one progress bar of every long command, on stderr:
//! `label [#####.....] 12/40 3.1 it/s ETA 9 s`. Redrawn in place with `\r` at most ten times a
//! second, with a final newline on finish, and only when stderr is a terminal: in a log file
//! or a pipe a `\r` redraw is noise, so there it draws nothing.
//!
//! An internal helper, not part of this crate's API: public (and hidden from the docs)
//! only because the CLI's commands share it.
use std::io::{IsTerminal, Write};
use std::time::Instant;

/// A progress bar on stderr; see the module documentation.
pub struct Progress {
    label: String,
    start: Instant,
    last: Option<Instant>,
    enabled: bool,
}

impl Progress {
    /// A bar that draws only when `enabled` (false for `--quiet` and tests) and stderr is a
    /// terminal; otherwise every call is a no-op.
    pub fn new(label: &str, enabled: bool) -> Self {
        Self::with_terminal(label, enabled, std::io::stderr().is_terminal())
    }

    /// As [`Progress::new`], with the terminal test given (`terminal = false`: never draws).
    pub fn with_terminal(label: &str, enabled: bool, terminal: bool) -> Self {
        Progress {
            label: label.to_string(),
            start: Instant::now(),
            last: None,
            enabled: enabled && terminal,
        }
    }

    /// True when this bar draws anything.
    pub fn is_drawn(&self) -> bool {
        self.enabled
    }

    /// The bar text for `done` of `total` after `secs` seconds (no terminal control).
    pub fn line(label: &str, done: usize, total: usize, secs: f64) -> String {
        let width = 30usize;
        let frac = if total == 0 { 1.0 } else { done as f64 / total as f64 };
        let fill = ((frac * width as f64).round() as usize).min(width);
        let rate = if secs > 0.0 { done as f64 / secs } else { 0.0 };
        let eta = if rate > 0.0 { (total.saturating_sub(done)) as f64 / rate } else { 0.0 };
        format!(
            "{label} [{}{}] {done}/{total} {rate:.1} it/s ETA {eta:.0} s",
            "#".repeat(fill),
            ".".repeat(width - fill)
        )
    }

    /// Reports progress; draws when 100 ms have passed or the work is done.
    pub fn update(&mut self, done: usize, total: usize) {
        if !self.enabled {
            return;
        }
        let now = Instant::now();
        let due = self.last.map(|t| now.duration_since(t).as_millis() >= 100).unwrap_or(true);
        if !due && done < total {
            return;
        }
        self.last = Some(now);
        let secs = now.duration_since(self.start).as_secs_f64();
        let mut err = std::io::stderr().lock();
        let _ = write!(err, "\r{}", Self::line(&self.label, done, total, secs));
        if done >= total {
            let _ = writeln!(err);
            // Finished: a later update (a loop that reports completion twice) draws nothing.
            self.enabled = false;
        }
        let _ = err.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bar_fills_in_proportion() {
        let l = Progress::line("synth", 10, 40, 2.0);
        assert!(l.starts_with("synth [########......................] 10/40 5.0 it/s ETA 6 s"), "{l}");
        assert!(Progress::line("x", 3, 3, 1.0).contains(&"#".repeat(30)));
    }

    #[test]
    fn draws_only_on_a_terminal_and_when_enabled() {
        assert!(Progress::with_terminal("x", true, true).is_drawn());
        assert!(!Progress::with_terminal("x", true, false).is_drawn());
        assert!(!Progress::with_terminal("x", false, true).is_drawn());
    }
}
