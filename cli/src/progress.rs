//! Progress display of the commands: indicatif bars on a terminal; otherwise (a log file, CI) a
//! plain line at most once a minute, so a long run shows that it is alive and how far it is.

use bipose_app::eval::EvalEvent;
use bipose_app::run_dir::EpochRecord;
use bipose_app::train::TrainEvent;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// How often a non-terminal progress line is printed.
const LOG_EVERY: Duration = Duration::from_secs(60);

/// Rate-limited plain progress lines for when stderr is not a terminal.
struct LogLines {
    on: bool,
    last: Option<Instant>,
}

impl LogLines {
    fn new() -> Self {
        LogLines {
            on: !std::io::stderr().is_terminal(),
            last: None,
        }
    }

    /// Prints `line()` if stderr is not a terminal and a minute has passed since the last one
    /// (the first call only starts the clock).
    fn tick(&mut self, line: impl FnOnce() -> String) {
        if !self.on {
            return;
        }
        let now = Instant::now();
        match self.last {
            None => self.last = Some(now),
            Some(t) if now.duration_since(t) >= LOG_EVERY => {
                self.last = Some(now);
                eprintln!("{}", line());
            }
            Some(_) => {}
        }
    }
}

fn eta(done: usize, total: usize, per_s: f64) -> String {
    if per_s <= 0.0 || done >= total {
        return "–".into();
    }
    let s = ((total - done) as f64 / per_s).round() as u64;
    format!("{}:{:02}", s / 60, s % 60)
}

/// A progress bar on a terminal (hidden otherwise).
pub fn bar(len: u64, template: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    if let Ok(s) = ProgressStyle::with_template(template) {
        pb.set_style(s.progress_chars("=> "));
    }
    pb
}

/// The line printed after each epoch; `epochs` is the run's epoch count. Epochs are counted
/// from 1 here as everywhere on the console (`metrics.jsonl`'s `epoch` is the 0-based index).
fn epoch_line(r: &EpochRecord, epochs: usize) -> String {
    let val = match (r.val_ad_pct, r.val_ad_mean_mm) {
        (Some(a), Some(m)) => format!(", val ADD(-S)<0.1d {a:.1} % (mean {m:.1} mm)"),
        _ => String::new(),
    };
    format!(
        "epoch {:>3}/{epochs}: loss {:.4} (L_d {:.4}, L_s {:.4}, L_m {:.4}, L_att {:.4}), lr {:.1e}, {:.1} samples/s, {} skipped, {:.1} s{val}",
        r.epoch + 1, r.loss, r.loss_pose, r.loss_s2m, r.loss_m2s, r.loss_att, r.lr, r.samples_per_s, r.skipped, r.seconds
    )
}

/// Shows the events of one training run.
pub struct TrainDisplay {
    bar: Option<ProgressBar>,
    epoch: (usize, usize),
    log: LogLines,
}

impl Default for TrainDisplay {
    fn default() -> Self {
        TrainDisplay {
            bar: None,
            epoch: (0, 0),
            log: LogLines::new(),
        }
    }
}

impl TrainDisplay {
    /// Shows one event.
    pub fn on(&mut self, e: &TrainEvent) {
        match e {
            TrainEvent::Status(s) => eprintln!("{s}"),
            TrainEvent::EpochStart {
                epoch,
                epochs,
                samples,
                lr,
            } => {
                let pb = bar(
                    *samples as u64,
                    "{prefix} [{bar:30}] {pos}/{len} {msg} (ETA {eta})",
                );
                pb.set_prefix(format!("epoch {}/{epochs} lr {lr:.1e}", epoch + 1));
                self.bar = Some(pb);
                self.epoch = (*epoch, *epochs);
            }
            TrainEvent::Step {
                done,
                total,
                samples_per_s,
                mean,
            } => {
                let (epoch, epochs) = self.epoch;
                self.log.tick(|| {
                    format!(
                        "epoch {}/{epochs}: {done}/{total} samples, {samples_per_s:.1}/s, loss {:.4}, epoch ETA {}",
                        epoch + 1,
                        mean.total,
                        eta(*done, *total, *samples_per_s)
                    )
                });
                if let Some(pb) = &self.bar {
                    pb.set_position(*done as u64);
                    pb.set_message(format!(
                        "{samples_per_s:.1}/s loss {:.4} L_d {:.4} L_s {:.4} L_m {:.4} L_att {:.4}",
                        mean.total, mean.pose, mean.s2m, mean.m2s, mean.att
                    ));
                }
            }
            TrainEvent::Rendering(d, t) => {
                self.log
                    .tick(|| format!("rendering the test set: {d}/{t} frames"));
                let pb = self.bar.get_or_insert_with(|| {
                    bar(
                        *t as u64,
                        "rendering test set [{bar:30}] {pos}/{len} frames (ETA {eta})",
                    )
                });
                pb.set_length(*t as u64);
                pb.set_position(*d as u64);
                if d >= t {
                    pb.finish_and_clear();
                    self.bar = None;
                }
            }
            TrainEvent::Validating(d, t) => {
                if let Some(pb) = &self.bar {
                    pb.set_message(format!("validating {d}/{t}"));
                }
            }
            TrainEvent::EpochEnd(r) => {
                if let Some(pb) = self.bar.take() {
                    pb.finish_and_clear();
                }
                eprintln!("{}", epoch_line(r, self.epoch.1.max(r.epoch + 1)));
            }
        }
    }

    /// Clears a bar left open by an interrupted epoch.
    pub fn finish(&mut self) {
        if let Some(pb) = self.bar.take() {
            pb.finish_and_clear();
        }
    }
}

/// Shows the events of an evaluation.
pub fn eval_display() -> impl FnMut(&EvalEvent) {
    let mut pb: Option<ProgressBar> = None;
    let mut log = LogLines::new();
    move |e| match e {
        EvalEvent::Status(s) => eprintln!("{s}"),
        EvalEvent::Estimating(d, t) => {
            log.tick(|| format!("estimating: {d}/{t} instances"));
            let b = pb.get_or_insert_with(|| {
                bar(*t as u64, "estimating [{bar:30}] {pos}/{len} (ETA {eta})")
            });
            b.set_position(*d as u64);
            if d == t {
                b.finish_and_clear();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epoch_lines_count_from_one() {
        let r = EpochRecord {
            epoch: 0,
            loss: 1.0,
            ..EpochRecord::default()
        };
        let line = epoch_line(&r, 3);
        assert!(line.starts_with("epoch   1/3: loss 1.0000"), "{line}");
    }

    #[test]
    fn eta_is_minutes_and_seconds_of_the_remaining_samples() {
        assert_eq!(eta(100, 8000, 25.0), "5:16");
        assert_eq!(eta(8000, 8000, 25.0), "–");
        assert_eq!(eta(0, 10, 0.0), "–");
    }

    #[test]
    fn log_lines_start_the_clock_then_wait_a_minute() {
        let mut l = LogLines {
            on: true,
            last: None,
        };
        let mut printed = 0;
        l.tick(|| {
            printed += 1;
            String::new()
        });
        l.tick(|| {
            printed += 1;
            String::new()
        });
        assert_eq!(printed, 0, "no line before a minute has passed");
        l.last = Instant::now().checked_sub(LOG_EVERY);
        l.tick(|| {
            printed += 1;
            "line".into()
        });
        assert_eq!(printed, 1);
    }
}
