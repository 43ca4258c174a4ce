//! The subcommands of the `skelfilt` program, one module each, plus helpers they share.

pub mod demo;
pub mod eval;
pub mod info;
pub mod refine;
pub mod train;

use std::time::Duration;

use indicatif::{ProgressBar, ProgressStyle};

/// A spinner on standard error for a step of unknown length (hidden when stderr is not a terminal).
pub fn spinner(message: impl Into<std::borrow::Cow<'static, str>>) -> ProgressBar {
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg} [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.set_message(message);
    bar.enable_steady_tick(Duration::from_millis(100));
    bar
}

/// A bar on standard error counting `len` steps (hidden when stderr is not a terminal).
pub fn bar(len: u64, message: impl Into<std::borrow::Cow<'static, str>>) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(message);
    bar
}
