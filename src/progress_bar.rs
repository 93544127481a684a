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
        let elapsed = (now - self.started).as_secs_f64();
        let eta = if self.pos > 0 && self.pos < self.len {
            format!(
                ", about {:.0} s left",
                elapsed / self.pos as f64 * (self.len - self.pos) as f64
            )
        } else {
            String::new()
        };
        eprintln!(
            "strata: {} {}/{} ({elapsed:.0} s{eta})",
            self.message, self.pos, self.len
        );
    }
}

impl TerminalProgress {
    /// A bar on stderr when it is a terminal, plain lines otherwise.
    pub fn new() -> Self {
        Self::drawn_by(None)
    }

    /// Like [`TerminalProgress::new`], drawn below the other bars of `multi`.
    pub fn drawn_by(multi: Option<&indicatif::MultiProgress>) -> Self {
        if !stderr_is_terminal() {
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
        let mut bar = ProgressBar::new(0);
        if let Some(multi) = multi {
            bar = multi.add(bar);
        }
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

pub fn stderr_is_terminal() -> bool {
    use std::io::IsTerminal;
    std::io::stderr().is_terminal()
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

/// A study's progress: an overall bar of runs with ETA above the current render's bar on
/// a terminal; elsewhere a plain line when a run starts, at most every [`PLAIN_INTERVAL`].
pub struct StudyProgress {
    overall: ProgressBar,
    render: TerminalProgress,
    /// Time of the last plain line and the runs already done at the start (a resume).
    plain: Option<std::sync::Mutex<(Option<Instant>, Option<usize>)>>,
    started: Instant,
}

impl StudyProgress {
    pub fn new() -> Self {
        if !stderr_is_terminal() {
            return Self {
                overall: ProgressBar::hidden(),
                render: TerminalProgress::new(),
                plain: Some(std::sync::Mutex::new((None, None))),
                started: Instant::now(),
            };
        }
        let multi = indicatif::MultiProgress::new();
        let overall = multi.add(ProgressBar::new(0));
        overall.set_style(
            ProgressStyle::with_template("{prefix:>18} [{bar:40}] {pos}/{len} runs ({eta}) {msg}")
                .expect("static template")
                .progress_chars("=> "),
        );
        overall.set_prefix("study");
        Self {
            render: TerminalProgress::drawn_by(Some(&multi)),
            overall,
            plain: None,
            started: Instant::now(),
        }
    }
}

impl strata::study::StudyObserver for StudyProgress {
    fn run(&self, done: usize, total: usize, label: &str) {
        self.overall.set_length(total as u64);
        self.overall.set_position(done as u64);
        self.overall.set_message(label.to_string());
        if done == total {
            self.overall.finish_and_clear();
        }
        if let Some(plain) = &self.plain {
            let mut state = plain.lock().unwrap_or_else(|e| e.into_inner());
            let (last, first_done) = &mut *state;
            let first_done = *first_done.get_or_insert(done);
            let now = Instant::now();
            if done == total || last.is_none_or(|t| now - t >= PLAIN_INTERVAL) {
                *last = Some(now);
                let elapsed = (now - self.started).as_secs_f64();
                let new_runs = done - first_done.min(done);
                let eta = if new_runs > 0 {
                    format!(
                        ", about {:.0} s left",
                        elapsed / new_runs as f64 * (total - done) as f64
                    )
                } else {
                    String::new()
                };
                eprintln!("strata: study {done}/{total} runs ({elapsed:.0} s{eta}) {label}");
            }
        }
    }

    fn note(&self, message: &str) {
        self.overall.suspend(|| eprintln!("{message}"));
    }

    fn render_progress(&self) -> &dyn strata::Progress {
        &self.render
    }
}
