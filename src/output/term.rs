//! Lines for the terminal from code that holds no progress bar (the Slurm executor's
//! submissions and waits): printed above the bar being drawn, if any, so that they do not
//! break it; on stderr otherwise.

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use indicatif::ProgressBar;

/// The bars drawn now, innermost last, each with the id of its guard.
static DRAWN: Mutex<Vec<(u64, ProgressBar)>> = Mutex::new(Vec::new());
static NEXT: AtomicU64 = AtomicU64::new(0);

/// While it lives, [`line`] prints above its bar (a hidden bar is not registered).
#[must_use = "the bar is registered only while the guard lives"]
pub struct Drawn(Option<u64>);

/// Registers `pb` as the bar that [`line`] prints above, until the guard is dropped.
pub fn drawn(pb: &ProgressBar) -> Drawn {
    if pb.is_hidden() {
        return Drawn(None);
    }
    let id = NEXT.fetch_add(1, Ordering::Relaxed);
    DRAWN
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .push((id, pb.clone()));
    Drawn(Some(id))
}

impl Drop for Drawn {
    fn drop(&mut self) {
        if let Some(id) = self.0 {
            DRAWN
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .retain(|(i, _)| *i != id);
        }
    }
}

/// The bar a line is printed above: the innermost one drawn and not finished.
fn active() -> Option<ProgressBar> {
    let drawn = DRAWN.lock().unwrap_or_else(|p| p.into_inner());
    drawn
        .iter()
        .rev()
        .find(|(_, pb)| !pb.is_finished())
        .map(|(_, pb)| pb.clone())
}

/// Prints `msg` above the bar being drawn, or on stderr when none is.
pub fn line(msg: &str) {
    match active() {
        Some(pb) => pb.println(msg),
        None => eprintln!("{msg}"),
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use indicatif::{ProgressDrawTarget, TermLike};

    use super::*;

    /// A terminal that records the text written to it.
    #[derive(Debug, Default, Clone)]
    struct Screen(Arc<Mutex<String>>);

    impl TermLike for Screen {
        fn width(&self) -> u16 {
            80
        }
        fn move_cursor_up(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_down(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_right(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_left(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn write_line(&self, s: &str) -> std::io::Result<()> {
            self.write_str(&format!("{s}\n"))
        }
        fn write_str(&self, s: &str) -> std::io::Result<()> {
            self.0.lock().unwrap().push_str(s);
            Ok(())
        }
        fn clear_line(&self) -> std::io::Result<()> {
            Ok(())
        }
        fn flush(&self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn shown(screen: &Screen) -> ProgressBar {
        ProgressBar::with_draw_target(
            Some(3),
            ProgressDrawTarget::term_like(Box::new(screen.clone())),
        )
    }

    fn wrote(screen: &Screen, msg: &str) -> bool {
        screen.0.lock().unwrap().contains(msg)
    }

    // The only test that registers bars (the registry is the process's).
    #[test]
    fn lines_go_above_the_innermost_live_bar_and_to_stderr_without_one() {
        let hidden = ProgressBar::hidden();
        let _h = drawn(&hidden);
        assert!(active().is_none(), "a hidden bar is not registered");
        let (outer_screen, inner_screen) = (Screen::default(), Screen::default());
        let outer = shown(&outer_screen);
        let g_outer = drawn(&outer);
        {
            let inner = shown(&inner_screen);
            let _g = drawn(&inner);
            line("while the inner bar is drawn");
            assert!(wrote(&inner_screen, "while the inner bar is drawn"));
            assert!(!wrote(&outer_screen, "while the inner bar is drawn"));
            inner.finish_and_clear();
            line("the inner bar finished");
            assert!(wrote(&outer_screen, "the inner bar finished"));
        }
        line("the inner guard dropped");
        assert!(wrote(&outer_screen, "the inner guard dropped"));
        drop(g_outer);
        assert!(active().is_none());
        line("no bar drawn: on stderr");
        assert!(!wrote(&outer_screen, "no bar drawn: on stderr"));
    }
}
