//! Progress on a terminal for the command-line tool: an indicatif bar on a terminal;
//! elsewhere (a log, CI, a pipe) a plain line on stderr every [`PLAIN_INTERVAL`].

use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

/// Plain lines start once the work has run [`PLAIN_INTERVAL`], so short commands stay quiet
/// and long ones still show they are alive.
pub struct TerminalProgress {
    bar: ProgressBar,
    plain: Option<std::sync::Mutex<PlainProgress>>,
}

/// How often plain progress lines are written.
pub const PLAIN_INTERVAL: std::time::Duration = std::time::Duration::from_secs(10);

struct PlainProgress {
    message: &'static str,
    len: u64,
    pos: u64,
    started: Instant,
    last_line: Option<Instant>,
}

impl PlainProgress {
    fn line(&mut self, now: Instant) {
        self.last_line = Some(now);
        eprintln!(
            "strata: {} {}/{} ({:.0} s)",
            self.message,
            self.pos,
            self.len,
            (now - self.started).as_secs_f64()
        );
    }
}

impl TerminalProgress {
    /// A bar on stderr when it is a terminal, plain lines otherwise.
    pub fn new() -> Self {
        use std::io::IsTerminal;
        if !std::io::stderr().is_terminal() {
            return Self {
                bar: ProgressBar::hidden(),
                plain: Some(std::sync::Mutex::new(PlainProgress {
                    message: "",
                    len: 0,
                    pos: 0,
                    started: Instant::now(),
                    last_line: None,
                })),
            };
        }
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template("{msg:>18} [{bar:40}] {pos}/{len} ({eta})")
                .expect("static template")
                .progress_chars("=> "),
        );
        Self { bar, plain: None }
    }

    fn with_plain(&self, f: impl FnOnce(&mut PlainProgress)) {
        if let Some(plain) = &self.plain {
            f(&mut plain.lock().unwrap_or_else(|e| e.into_inner()));
        }
    }
}

impl strata::Progress for TerminalProgress {
    fn start(&self, len: u64, message: &'static str) {
        self.bar.reset();
        self.bar.set_length(len);
        self.bar.set_position(0);
        self.bar.set_message(message);
        self.with_plain(|p| {
            *p = PlainProgress {
                message,
                len,
                pos: 0,
                started: Instant::now(),
                last_line: None,
            }
        });
    }

    fn inc(&self, n: u64) {
        self.bar.inc(n);
        self.with_plain(|p| {
            p.pos += n;
            let now = Instant::now();
            if now - p.last_line.unwrap_or(p.started) >= PLAIN_INTERVAL {
                p.line(now);
            }
        });
    }

    fn finish(&self) {
        self.bar.finish_and_clear();
        // Close a reported run with its final count.
        self.with_plain(|p| {
            if p.last_line.is_some() && p.pos > 0 {
                p.line(Instant::now());
                p.last_line = None;
            }
        });
    }
}
