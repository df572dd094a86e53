//! Progress bars on standard error (indicatif): hidden where standard error is not a terminal,
//! where the lines they would print above themselves are written plainly instead.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar of `len` steps, `what` before it: `what [=====>    ] pos/len per_sec eta`.
pub fn bar(len: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} {per_sec} eta {eta}")
            .expect("template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

/// Prints `line` above the progress bar, or plainly where the bar is hidden (not a terminal).
pub fn say(bar: &ProgressBar, line: String) {
    if bar.is_hidden() { radar_ism::note!("{line}") } else { bar.println(line) }
}
