//! Progress display of the commands: indicatif bars on a terminal, one line per epoch otherwise.

use bipose_app::eval::EvalEvent;
use bipose_app::run_dir::EpochRecord;
use bipose_app::train::TrainEvent;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;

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

fn epoch_line(r: &EpochRecord) -> String {
    let val = match (r.val_ad_pct, r.val_ad_mean_mm) {
        (Some(a), Some(m)) => format!(", val ADD(-S)<0.1d {a:.1} % (mean {m:.1} mm)"),
        _ => String::new(),
    };
    format!(
        "epoch {:>3}: loss {:.4} (L_d {:.4}, L_s {:.4}, L_m {:.4}, L_att {:.4}), lr {:.1e}, {:.1} samples/s, {} skipped, {:.1} s{val}",
        r.epoch, r.loss, r.loss_pose, r.loss_s2m, r.loss_m2s, r.loss_att, r.lr, r.samples_per_s, r.skipped, r.seconds
    )
}

/// Shows the events of one training run.
#[derive(Default)]
pub struct TrainDisplay {
    bar: Option<ProgressBar>,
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
            }
            TrainEvent::Step {
                done,
                samples_per_s,
                mean,
                ..
            } => {
                if let Some(pb) = &self.bar {
                    pb.set_position(*done as u64);
                    pb.set_message(format!(
                        "{samples_per_s:.1}/s loss {:.4} L_d {:.4} L_s {:.4} L_m {:.4} L_att {:.4}",
                        mean.total, mean.pose, mean.s2m, mean.m2s, mean.att
                    ));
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
                eprintln!("{}", epoch_line(r));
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
    move |e| match e {
        EvalEvent::Status(s) => eprintln!("{s}"),
        EvalEvent::Estimating(d, t) => {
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
