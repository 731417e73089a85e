//! Progress of the CLI's long stages: an indicatif bar on a terminal, and
//! plain lines at a steady interval where stderr is not one (CI, `nohup`, a
//! log file), so that a ten-minute training is never silent.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How often a line is printed when stderr is not a terminal.
pub const LINE_INTERVAL: Duration = Duration::from_secs(15);

/// A progress bar, or its line-printing stand-in (see the module docs).
pub struct Progress {
    bar: indicatif::ProgressBar,
    lines: Option<Mutex<Lines>>,
}

struct Lines {
    what: String,
    message: String,
    len: u64,
    pos: u64,
    start: Instant,
    last: Instant,
}

impl Lines {
    fn line(&self, done: bool) -> String {
        let elapsed = self.start.elapsed().as_secs_f64();
        let rate = if elapsed > 0.0 { self.pos as f64 / elapsed } else { 0.0 };
        let mut s = if self.len > 0 { format!("{}: {}/{}", self.what, self.pos, self.len) } else { format!("{}: {}", self.what, self.pos) };
        if done {
            s.push_str(&format!(" in {}", clock(elapsed)));
        } else {
            s.push_str(&format!(" ({rate:.2}/s"));
            if self.len > self.pos && rate > 0.0 {
                s.push_str(&format!(", ETA {}", clock((self.len - self.pos) as f64 / rate)));
            }
            s.push(')');
        }
        if !self.message.is_empty() {
            s.push_str(&format!(" {}", self.message));
        }
        s
    }
}

/// `h:mm:ss` or `m:ss`.
fn clock(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
    } else {
        format!("{}:{:02}", s / 60, s % 60)
    }
}

impl Progress {
    /// A bar of `total` steps (0: unknown yet) named `what`.
    pub fn new(total: u64, what: &str) -> Progress {
        Progress::with_terminal(total, what, std::io::stderr().is_terminal())
    }

    fn with_terminal(total: u64, what: &str, terminal: bool) -> Progress {
        if terminal {
            let bar = indicatif::ProgressBar::new(total);
            bar.set_style(
                indicatif::ProgressStyle::with_template("{msg:>12} [{bar:40.cyan/blue}] {pos}/{len} ({per_sec}, ETA {eta})")
                    .expect("valid template")
                    .progress_chars("=> "),
            );
            bar.set_message(what.to_string());
            return Progress { bar, lines: None };
        }
        let now = Instant::now();
        let lines = Lines { what: what.to_string(), message: String::new(), len: total, pos: 0, start: now, last: now };
        eprintln!("{}", lines.line(false));
        Progress { bar: indicatif::ProgressBar::hidden(), lines: Some(Mutex::new(lines)) }
    }

    fn with_lines(&self, f: impl FnOnce(&mut Lines)) {
        if let Some(l) = &self.lines {
            let mut l = l.lock().unwrap_or_else(|e| e.into_inner());
            f(&mut l);
            if l.last.elapsed() >= LINE_INTERVAL {
                l.last = Instant::now();
                eprintln!("{}", l.line(false));
            }
        }
    }

    pub fn set_position(&self, pos: u64) {
        self.bar.set_position(pos);
        self.with_lines(|l| l.pos = pos);
    }

    pub fn set_length(&self, len: u64) {
        self.bar.set_length(len);
        self.with_lines(|l| l.len = len);
    }

    pub fn set_message(&self, message: impl Into<String>) {
        let message = message.into();
        self.with_lines(|l| l.message = message.clone());
        if self.lines.is_none() {
            self.bar.set_message(message);
        }
    }

    /// Runs `f` with the bar cleared from the terminal (for printing beside it).
    pub fn suspend<R>(&self, f: impl FnOnce() -> R) -> R {
        self.bar.suspend(f)
    }

    pub fn finish_and_clear(&self) {
        self.bar.finish_and_clear();
        if let Some(l) = &self.lines {
            let l = l.lock().unwrap_or_else(|e| e.into_inner());
            eprintln!("{}", l.line(true));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_give_the_count_rate_and_eta() {
        let p = Progress::with_terminal(1800, "train", false);
        p.set_message("loss 0.41");
        p.set_position(600);
        let l = p.lines.as_ref().unwrap().lock().unwrap();
        let text = l.line(false);
        assert!(text.starts_with("train: 600/1800 ("), "{text}");
        assert!(text.contains("/s, ETA ") && text.ends_with(" loss 0.41"), "{text}");
        assert!(l.line(true).contains("600/1800 in 0:0"), "{}", l.line(true));
        assert_eq!(clock(3725.0), "1:02:05");
        assert_eq!(clock(65.4), "1:05");
    }
}
