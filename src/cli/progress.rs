//! Progress bars on stderr, drawn only when stderr is a terminal. While `detp batch` runs,
//! every bar joins its display under the overall bar.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::OnceLock;

static SHARED: OnceLock<MultiProgress> = OnceLock::new();

/// The display every later bar joins (set once, by `detp batch`).
pub fn shared() -> &'static MultiProgress {
    SHARED.get_or_init(|| {
        let target = if std::io::stderr().is_terminal() {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        };
        MultiProgress::with_draw_target(target)
    })
}

/// A bar counting `total` items of `unit` (e.g. "photons").
pub fn bar(total: u64, unit: &str) -> ProgressBar {
    let template = format!(
        "{{prefix}} [{{bar:40}}] {{human_pos}}/{{human_len}} {unit} ({{per_sec}}, eta {{eta}})"
    );
    styled(total, &template)
}

/// A bar with an indicatif template.
pub fn styled(total: u64, template: &str) -> ProgressBar {
    let bar = match SHARED.get() {
        Some(multi) => multi.add(ProgressBar::new(total)),
        None if std::io::stderr().is_terminal() => ProgressBar::new(total),
        None => ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden()),
    };
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// Draws the library pipeline's phases ([`detp::estimate::Progress`]) as one bar each.
#[derive(Default)]
pub struct PhaseBars {
    current: std::sync::Mutex<Option<ProgressBar>>,
}

impl PhaseBars {
    pub fn report(&self, event: detp::estimate::Progress) {
        use detp::estimate::Progress;
        let Ok(mut current) = self.current.lock() else {
            return;
        };
        match event {
            Progress::Begin { phase, total, unit } => {
                if let Some(old) = current.take() {
                    old.finish_and_clear();
                }
                let b = bar(total, unit);
                b.set_prefix(phase.to_string());
                *current = Some(b);
            }
            Progress::Advance(n) => {
                if let Some(b) = current.as_ref() {
                    b.inc(n);
                }
            }
            Progress::End => {
                if let Some(old) = current.take() {
                    old.finish_and_clear();
                }
            }
        }
    }
}
