//! `lashctl monitor`: a live terminal dashboard of a running loop.
//!
//! The monitor is a pure observer. Its subscriptions use the loop topics' safe overflow
//! (a monitor that stalls loses its own oldest samples, never holds a publisher), it
//! reads with `try_recv` and drains every queue once per frame (25 fps), and it asks the
//! supervisor for the instance list once a second from a thread of its own, the same
//! status request `lashctl status` sends, so a slow reply never freezes the screen.
//!
//! The terminal is restored on every way out: normal quit, an error (a guard's `Drop`),
//! and a panic (ratatui's panic hook restores it before the message is printed).

pub mod view;

use std::io::IsTerminal as _;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use lashless::io::ipc;
use lashless::io::topics;
use lashless::wire::{COMMAND_STATUS, CommandReply, CommandRequest, Wire};
use lashless_process::runtime::{RunError, stopped};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

use self::view::{Model, Status};
use crate::live::source::{Feed, Source};

/// Frame period: 25 fps.
const FRAME: Duration = Duration::from_millis(40);
/// How often the instance list is refreshed.
const STATUS_PERIOD: Duration = Duration::from_secs(1);
/// How long one status request may take before the panel says so.
const STATUS_TIMEOUT: Duration = Duration::from_millis(500);
/// Queue depth per subscription: 0.5 s at 1 kHz, far more than one frame brings.
const QUEUE: usize = 512;

/// What a key press asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Freeze or unfreeze the charts.
    TogglePause,
    /// Leave.
    Quit,
}

/// The key bindings: `p`/space pause, `q`/Esc/Ctrl-C quit (raw mode delivers Ctrl-C as
/// a key, not as SIGINT).
pub fn action(key: &KeyEvent) -> Option<Action> {
    if key.kind == KeyEventKind::Release {
        return None;
    }
    match key.code {
        KeyCode::Char('c') if key.modifiers.contains(KeyModifiers::CONTROL) => Some(Action::Quit),
        KeyCode::Char('q') | KeyCode::Char('Q') | KeyCode::Esc => Some(Action::Quit),
        KeyCode::Char('p') | KeyCode::Char('P') | KeyCode::Char(' ') => Some(Action::TogglePause),
        _ => None,
    }
}

/// Runs the dashboard until a quit key or `stop` (SIGTERM, SIGHUP); then removes the
/// namespace's iceoryx2 node counter if nothing else of it runs.
/// With `zenoh`, reads a bridge instead of shared memory, the instance list from the
/// status the bridge publishes.
pub fn run(
    namespace: &str,
    window_s: f64,
    zenoh: Option<&str>,
    stop: &AtomicBool,
) -> Result<(), RunError> {
    topics::validate_namespace(namespace).map_err(RunError::BadInput)?;
    if !(window_s.is_finite() && (0.1..=3600.0).contains(&window_s)) {
        return Err(RunError::BadInput(format!(
            "--window {window_s} is invalid: use 0.1 to 3600 seconds"
        )));
    }
    if !(std::io::stdout().is_terminal() && std::io::stdin().is_terminal()) {
        return Err(RunError::BadInput(
            "lashctl monitor needs a terminal: stdin and stdout must be a TTY (use `lashctl echo` or `lashctl record` in scripts)".into(),
        ));
    }
    let source = Source::open(namespace, "lashctl-monitor", zenoh)?;
    let result = if source.is_remote() {
        source.bridge_status(4).and_then(|feed| {
            dashboard(&source, namespace, window_s, stop, &StatusFeed::Bridge(feed))
        })
    } else {
        let quit = AtomicBool::new(false);
        let (tx, rx) = mpsc::channel();
        std::thread::scope(|s| {
            s.spawn(|| poll_status(namespace, &quit, stop, tx));
            let r = dashboard(&source, namespace, window_s, stop, &StatusFeed::Local(rx));
            quit.store(true, Ordering::Relaxed);
            r
        })
    };
    source.close()?;
    result
}

/// Where the instance list comes from.
enum StatusFeed {
    /// This machine's supervisor, asked by [`poll_status`].
    Local(mpsc::Receiver<Result<Status, String>>),
    /// The replies a bridge publishes once a second.
    Bridge(Feed<CommandReply>),
}

/// How long without a status from the bridge before the panel says so.
const BRIDGE_STATUS_STALE: Duration = Duration::from_secs(3);

/// Asks the supervisor for its status every [`STATUS_PERIOD`] until `quit` or `stop`.
fn poll_status(
    namespace: &str,
    quit: &AtomicBool,
    stop: &AtomicBool,
    tx: mpsc::Sender<Result<Status, String>>,
) {
    let request = CommandRequest { kind: COMMAND_STATUS, ..CommandRequest::default() };
    while !quit.load(Ordering::Relaxed) && !stopped(stop) {
        let status = ipc::send_command(namespace, request, STATUS_TIMEOUT)
            .map(|r| Status::from_reply(&r))
            .map_err(|e| e.cause.to_string());
        if tx.send(status).is_err() {
            return;
        }
        let next = Instant::now() + STATUS_PERIOD;
        while Instant::now() < next && !quit.load(Ordering::Relaxed) && !stopped(stop) {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// Leaves raw mode and the alternate screen when dropped, whatever the way out.
struct TerminalGuard;

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        ratatui::restore();
        let _ = ratatui::crossterm::execute!(std::io::stdout(), ratatui::crossterm::cursor::Show);
    }
}

fn drain<T: Wire + Copy + 'static>(rx: &Feed<T>, mut f: impl FnMut(&T)) -> Result<(), RunError> {
    // Bounded: a queue that refills faster than we read cannot keep us from drawing.
    for _ in 0..QUEUE {
        match rx.try_recv()? {
            Some(s) => f(&s),
            None => break,
        }
    }
    Ok(())
}

fn tty(e: std::io::Error) -> RunError {
    RunError::Runtime(format!("terminal: {e}"))
}

fn dashboard(
    source: &Source,
    namespace: &str,
    window_s: f64,
    stop: &AtomicBool,
    status: &StatusFeed,
) -> Result<(), RunError> {
    let sensor = source.feed::<topics::Sensor>(QUEUE)?;
    let cycle = source.feed::<topics::Cycle>(QUEUE)?;
    let actuator = source.feed::<topics::Actuator>(QUEUE)?;
    let events = source.feed::<topics::Events>(QUEUE)?;
    let mut last_status = Instant::now();
    let mut stale = false;

    let mut model = Model::new(namespace, window_s);
    let _guard = TerminalGuard;
    let mut terminal = ratatui::try_init().map_err(tty)?;
    let mut rates_since = Instant::now();
    loop {
        let frame_start = Instant::now();
        drain(&sensor, |s| model.push_sensor(s))?;
        drain(&cycle, |c| model.push_cycle(c))?;
        drain(&actuator, |a| model.push_actuator(a))?;
        drain(&events, |e| model.push_event(e))?;
        match status {
            StatusFeed::Local(rx) => {
                while let Ok(s) = rx.try_recv() {
                    model.set_status(s);
                }
            }
            StatusFeed::Bridge(feed) => {
                while let Some(r) = feed.try_recv()? {
                    model.set_status(Ok(Status::from_reply(&r)));
                    (last_status, stale) = (Instant::now(), false);
                }
                if !stale && last_status.elapsed() >= BRIDGE_STATUS_STALE {
                    stale = true;
                    model.set_status(Err("no status from the bridge for 3 s".into()));
                }
            }
        }
        let since = rates_since.elapsed();
        if since >= Duration::from_secs(1) {
            model.roll_rates(since.as_secs_f64());
            rates_since = Instant::now();
        }
        terminal.draw(|f| view::draw(f, &model)).map_err(tty)?;
        loop {
            if stopped(stop) {
                return Ok(());
            }
            let left = FRAME.saturating_sub(frame_start.elapsed());
            match terminal_input(left) {
                Input::None => break,
                Input::HungUp => return Ok(()), // the terminal went away: nobody to show
                Input::Ready => {}
            }
            if !event::poll(Duration::ZERO).map_err(tty)? {
                continue;
            }
            if let Event::Key(key) = event::read().map_err(tty)? {
                match action(&key) {
                    Some(Action::Quit) => return Ok(()),
                    Some(Action::TogglePause) => model.paused = !model.paused,
                    None => {}
                }
            }
        }
    }
}

enum Input {
    None,
    Ready,
    HungUp,
}

/// Waits up to `timeout` for terminal input. crossterm's own `poll` spins without end
/// once the terminal has hung up (a closed tmux pane or ssh session), so the terminal
/// is watched here and a hang-up ends the monitor.
fn terminal_input(timeout: Duration) -> Input {
    let mut fds = libc::pollfd { fd: libc::STDIN_FILENO, events: libc::POLLIN, revents: 0 };
    let ms = timeout.as_millis().min(i32::MAX as u128) as i32;
    // SAFETY: one valid pollfd on our stack; stdin stays open for the process's life.
    let n = unsafe { libc::poll(&mut fds, 1, ms) };
    if n < 0 {
        return Input::None; // EINTR: a signal; the caller checks the stop flag
    }
    if fds.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0 {
        Input::HungUp
    } else if fds.revents & libc::POLLIN != 0 {
        Input::Ready
    } else {
        Input::None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(code: KeyCode, modifiers: KeyModifiers) -> KeyEvent {
        KeyEvent::new(code, modifiers)
    }

    #[test]
    fn p_and_space_pause_q_esc_and_ctrl_c_quit_other_keys_do_nothing() {
        let none = KeyModifiers::NONE;
        assert_eq!(action(&key(KeyCode::Char('p'), none)), Some(Action::TogglePause));
        assert_eq!(action(&key(KeyCode::Char(' '), none)), Some(Action::TogglePause));
        assert_eq!(action(&key(KeyCode::Char('q'), none)), Some(Action::Quit));
        assert_eq!(action(&key(KeyCode::Esc, none)), Some(Action::Quit));
        assert_eq!(action(&key(KeyCode::Char('c'), KeyModifiers::CONTROL)), Some(Action::Quit));
        assert_eq!(action(&key(KeyCode::Char('c'), none)), None);
        assert_eq!(action(&key(KeyCode::Char('x'), none)), None);
        let mut release = key(KeyCode::Char('q'), none);
        release.kind = KeyEventKind::Release;
        assert_eq!(action(&release), None);
    }
}
