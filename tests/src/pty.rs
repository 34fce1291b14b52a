//! A terminal of the test's own: a child process on the slave side of a pseudo-terminal
//! (its controlling terminal, in a session of its own), the screen kept by a vt100
//! parser fed from the master side — what a user's terminal emulator would show, with
//! nothing but the kernel's pty and no terminal multiplexer installed.

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A child process in a `rows`×`cols` pseudo-terminal. Dropping it hangs up and kills
/// the child.
pub struct Terminal {
    master: Option<Arc<File>>,
    child: Child,
    parser: Arc<Mutex<vt100::Parser>>,
    stop_reader: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
}

impl Terminal {
    /// Starts `cmd` with stdin and stdout on a new pseudo-terminal of `rows`×`cols`
    /// (`TERM=xterm-256color`); stderr goes where `cmd` says, else to the terminal too.
    pub fn spawn(cmd: &mut Command, rows: u16, cols: u16) -> Terminal {
        let (mut master, mut slave) = (-1, -1);
        let size = libc::winsize { ws_row: rows, ws_col: cols, ws_xpixel: 0, ws_ypixel: 0 };
        // SAFETY: openpty writes two descriptors it opened into the given ints; the
        // name and termios pointers may be null.
        let rc = unsafe {
            libc::openpty(&mut master, &mut slave, std::ptr::null_mut(), std::ptr::null(), &size)
        };
        assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
        // SAFETY: both descriptors were just opened by openpty and are owned here only.
        let (master, slave) =
            unsafe { (OwnedFd::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) };
        // SAFETY: fcntl on a descriptor we own; the child must not inherit the master.
        unsafe { libc::fcntl(master.as_raw_fd(), libc::F_SETFD, libc::FD_CLOEXEC) };
        let tty = |fd: &OwnedFd| Stdio::from(fd.try_clone().expect("dup of the pty slave"));
        cmd.stdin(tty(&slave)).stdout(tty(&slave)).env("TERM", "xterm-256color");
        // SAFETY: between fork and exec only async-signal-safe calls: a new session, then
        // the pty (already on stdin) as its controlling terminal.
        unsafe {
            cmd.pre_exec(|| {
                if libc::setsid() < 0 || libc::ioctl(0, libc::TIOCSCTTY, 0) < 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd.spawn().expect("spawning the terminal's program");
        drop(slave);
        let master = Arc::new(File::from(master));
        let nonzero = |n: u16| std::num::NonZeroU16::new(n).expect("a terminal of at least 1x1");
        let parser = Arc::new(Mutex::new(vt100::Parser::new(nonzero(rows), nonzero(cols), 0)));
        let stop_reader = Arc::new(AtomicBool::new(false));
        let reader = {
            let (master, parser, stop) = (master.clone(), parser.clone(), stop_reader.clone());
            std::thread::spawn(move || read_screen(&master, &parser, &stop))
        };
        Terminal { master: Some(master), child, parser, stop_reader, reader: Some(reader) }
    }

    /// The screen as text, one line per row (trailing blanks trimmed).
    pub fn screen(&self) -> String {
        self.parser.lock().map(|p| p.screen().contents()).unwrap_or_default()
    }

    /// Types `keys`.
    pub fn send(&self, keys: &str) {
        if let Some(mut m) = self.master.as_deref() {
            m.write_all(keys.as_bytes()).expect("writing to the terminal");
        }
    }

    /// Waits up to `timeout` for a screen on which `cond` holds; fails naming `what`.
    pub fn wait_screen(
        &self,
        what: &str,
        timeout: Duration,
        cond: impl Fn(&str) -> bool,
    ) -> String {
        let start = Instant::now();
        loop {
            let s = self.screen();
            if cond(&s) {
                return s;
            }
            assert!(start.elapsed() < timeout, "the screen never showed {what}:\n{s}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// The child's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Closes the terminal, as when its window is closed: the kernel hangs up the
    /// session (SIGHUP) and its reads see end of file.
    pub fn hang_up(&mut self) {
        self.stop_reader.store(true, Ordering::Relaxed);
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        self.master = None;
    }

    /// Waits up to `timeout` for the child to exit; `None` if it did not.
    pub fn wait(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if let Ok(Some(status)) = self.child.try_wait() {
                // What it printed last is on the screen once the reader has caught up.
                std::thread::sleep(Duration::from_millis(200));
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl std::fmt::Debug for Terminal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Terminal").field("pid", &self.child.id()).finish_non_exhaustive()
    }
}

impl Drop for Terminal {
    fn drop(&mut self) {
        self.hang_up();
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Feeds the parser from the master side until the terminal is closed or `stop`.
fn read_screen(master: &File, parser: &Mutex<vt100::Parser>, stop: &AtomicBool) {
    let mut buf = [0u8; 4096];
    while !stop.load(Ordering::Relaxed) {
        let mut fds = libc::pollfd { fd: master.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        // SAFETY: poll on one valid pollfd for at most 50 ms.
        let ready = unsafe { libc::poll(&mut fds, 1, 50) };
        if ready <= 0 {
            continue;
        }
        let mut reader = master;
        match reader.read(&mut buf) {
            Ok(0) | Err(_) => {
                // The slave side is closed (EIO): nothing more will come, but the
                // terminal stays up until hung up.
                std::thread::sleep(Duration::from_millis(50));
                if fds.revents & libc::POLLHUP != 0 {
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
            Ok(n) => {
                if let Ok(mut p) = parser.lock() {
                    p.process(&buf[..n]);
                }
            }
        }
    }
}

// What `lashctl monitor`'s screen shows, read off it.

/// The tick in the dashboard's header line (`… tick 12345 …`).
pub fn header_tick(screen: &str) -> Option<u64> {
    let head = screen.lines().next()?;
    let rest = head.split(" tick ").nth(1)?;
    rest.split_whitespace().next()?.parse().ok()
}

/// The sensor rate of the "loop" panel (`sen/cyc/act 1000/998/998`), Hz.
pub fn sensor_rate(screen: &str) -> Option<f64> {
    let rest = screen.split("sen/cyc/act ").nth(1)?;
    rest.split('/').next()?.trim().parse().ok()
}

/// â from the θd panel's title (`â 0.09998±3e-5`), rad.
pub fn gap_estimate(screen: &str) -> Option<f64> {
    let rest = screen.split("â ").nth(1)?;
    rest.split('±').next()?.trim().parse().ok()
}
