//! A set of child processes run as one loop: each started with default signal
//! dispositions, its output in a log file, on a CPU set and at a real-time priority
//! when asked; watched for exits (fatal roles end the run, tolerated ones are only
//! reported); stopped TERM-then-KILL. `lashctl up` runs the loop's processes with it.

use std::ffi::OsString;
use std::fs::OpenOptions;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Where the processes run: a CPU set and a `SCHED_FIFO` priority, each optional.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Placement {
    /// CPUs every process is pinned to (`sched_setaffinity`).
    pub cpus: Option<Vec<usize>>,
    /// `SCHED_FIFO` priority, 1–99 (`sched_setscheduler`).
    pub fifo: Option<i32>,
}

/// Parses a CPU list, `0`, `0-1`, `0,2-3`, and checks every CPU against the ones this
/// process may run on; the error names the value and the machine's CPUs.
pub fn parse_cpus(list: &str) -> Result<Vec<usize>, String> {
    let allowed = allowed_cpus();
    let bad = || {
        let have = ranges(&allowed);
        format!("--cpus {:?} is invalid: this machine has CPUs {have}", clip(list))
    };
    let mut cpus = Vec::new();
    for part in list.split(',') {
        let (a, b) = part.split_once('-').unwrap_or((part, part));
        let (a, b) = (a.trim().parse::<usize>(), b.trim().parse::<usize>());
        let (Ok(a), Ok(b)) = (a, b) else { return Err(bad()) };
        if a > b || b >= 1024 {
            return Err(bad());
        }
        cpus.extend(a..=b);
    }
    if cpus.is_empty() || cpus.iter().any(|c| !allowed.contains(c)) {
        return Err(bad());
    }
    cpus.sort_unstable();
    cpus.dedup();
    Ok(cpus)
}

fn clip(s: &str) -> &str {
    let mut end = s.len().min(200);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    &s[..end]
}

/// The CPUs this process may run on.
fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; sched_getaffinity writes at most
    // size_of::<cpu_set_t>() bytes into it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize).filter(|&c| libc::CPU_ISSET(c, &set)).collect()
    }
}

/// `0-1,3` for a sorted CPU list.
fn ranges(cpus: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let mut j = i;
        while j + 1 < cpus.len() && cpus[j + 1] == cpus[j] + 1 {
            j += 1;
        }
        out.push(if i == j { cpus[i].to_string() } else { format!("{}-{}", cpus[i], cpus[j]) });
        i = j + 1;
    }
    out.join(",")
}

/// Whether this process may run threads `SCHED_FIFO` at `priority` (root or
/// CAP_SYS_NICE): tried on the calling thread and undone.
pub fn fifo_permitted(priority: i32) -> bool {
    let fifo = libc::sched_param { sched_priority: priority };
    let other = libc::sched_param { sched_priority: 0 };
    // SAFETY: sched_setscheduler on the calling thread (pid 0) with valid parameters.
    unsafe {
        if libc::sched_setscheduler(0, libc::SCHED_FIFO, &fifo) != 0 {
            return false;
        }
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &other);
    }
    true
}

/// One process to start.
#[derive(Debug, Clone)]
pub struct Role {
    /// Its name in messages and its log file's (`supervisor`, `contact-a`).
    pub name: String,
    /// The program.
    pub program: PathBuf,
    /// Its arguments.
    pub args: Vec<OsString>,
    /// Environment variables it gets beside this process's own.
    pub env: Vec<(OsString, OsString)>,
    /// Whether its failure ends the run (a controller instance's does not: the supervisor
    /// fails its slot over).
    pub fatal: bool,
    /// CPUs of its own, in place of the set's [`Placement::cpus`].
    pub cpus: Option<Vec<usize>>,
}

impl Role {
    /// A role running `program` with `args`.
    pub fn new(name: &str, program: impl Into<PathBuf>, fatal: bool) -> Role {
        Role {
            name: name.into(),
            program: program.into(),
            args: Vec::new(),
            env: Vec::new(),
            fatal,
            cpus: None,
        }
    }

    /// Pins it to `cpus`, whatever the set's placement.
    pub fn pinned(mut self, cpus: Vec<usize>) -> Role {
        self.cpus = Some(cpus);
        self
    }

    /// Appends arguments.
    pub fn args<I, S>(mut self, args: I) -> Role
    where
        I: IntoIterator<Item = S>,
        S: Into<OsString>,
    {
        self.args.extend(args.into_iter().map(Into::into));
        self
    }

    /// Sets an environment variable for it.
    pub fn env(mut self, key: impl Into<OsString>, value: impl Into<OsString>) -> Role {
        self.env.push((key.into(), value.into()));
        self
    }
}

/// A process of the set that has ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ended {
    /// Its role's name.
    pub name: String,
    /// Its exit code; 128 + N when signal N ended it (as a shell reports it).
    pub code: i32,
    /// Whether its role is fatal.
    pub fatal: bool,
}

#[derive(Debug)]
struct Member {
    role: Role,
    log: Option<PathBuf>,
    child: Child,
    ended: Option<i32>,
}

/// The running processes.
#[derive(Debug, Default)]
pub struct ProcessSet {
    placement: Placement,
    members: Vec<Member>,
}

/// How long [`ProcessSet::stop`] waits after SIGTERM before SIGKILL.
pub const STOP_GRACE: Duration = Duration::from_secs(5);

fn code(status: ExitStatus) -> i32 {
    status.code().unwrap_or_else(|| 128 + status.signal().unwrap_or(0))
}

impl ProcessSet {
    /// An empty set whose processes will run with `placement`.
    pub fn new(placement: Placement) -> ProcessSet {
        ProcessSet { placement, members: Vec::new() }
    }

    /// Starts `role` with its stdout and stderr appended to `log` (or inherited).
    pub fn start(&mut self, role: Role, log: Option<&Path>) -> std::io::Result<()> {
        let child = self.spawn(&role, log)?;
        self.members.push(Member { role, log: log.map(Path::to_path_buf), child, ended: None });
        Ok(())
    }

    /// Starts `name`'s role again in its place, its output appended to the same log; a
    /// process of it that still runs is killed (SIGKILL) and reaped first.
    pub fn restart(&mut self, name: &str) -> std::io::Result<()> {
        let i = self.index(name)?;
        let m = &mut self.members[i];
        if m.ended.is_none() {
            let _ = m.child.kill();
            m.ended = Some(code(m.child.wait()?));
        }
        let (role, log) = (m.role.clone(), m.log.clone());
        let child = self.spawn(&role, log.as_deref())?;
        self.members[i] = Member { role, log, child, ended: None };
        Ok(())
    }

    /// Sends `signal` to `name` if it still runs; whether it was sent.
    pub fn signal(&mut self, name: &str, signal: i32) -> bool {
        self.reap();
        let Ok(i) = self.index(name) else { return false };
        let m = &self.members[i];
        // SAFETY: kill(2) on our own unreaped child's pid has no memory effects.
        m.ended.is_none() && unsafe { libc::kill(m.child.id() as i32, signal) } == 0
    }

    /// Waits up to `timeout` for `name` to end; its exit code, `None` if it still runs.
    pub fn wait_for(&mut self, name: &str, timeout: Duration) -> Option<i32> {
        let until = Instant::now() + timeout;
        loop {
            self.reap();
            let ended = self.ended(name);
            if ended.is_some() || Instant::now() >= until {
                return ended;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn index(&self, name: &str) -> std::io::Result<usize> {
        self.members.iter().position(|m| m.role.name == name).ok_or_else(|| {
            std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("no process {name:?} in the set"),
            )
        })
    }

    fn spawn(&self, role: &Role, log: Option<&Path>) -> std::io::Result<Child> {
        let mut cmd = Command::new(&role.program);
        cmd.args(&role.args).envs(role.env.iter().map(|(k, v)| (k, v))).stdin(Stdio::null());
        if let Some(path) = log {
            let file = OpenOptions::new().create(true).append(true).open(path)?;
            cmd.stdout(file.try_clone()?).stderr(file);
        }
        let cpus = role.cpus.clone().or_else(|| self.placement.cpus.clone());
        let fifo = self.placement.fifo;
        // SAFETY: the closure runs in the child between fork and exec and calls only
        // async-signal-safe functions (signal, sched_setaffinity, sched_setscheduler) on
        // memory it owns.
        unsafe {
            cmd.pre_exec(move || {
                // An ignored signal stays ignored across exec (a launcher started from a
                // background job has SIGINT ignored): give every child the defaults.
                for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGQUIT, libc::SIGHUP] {
                    libc::signal(sig, libc::SIG_DFL);
                }
                if let Some(cpus) = &cpus {
                    let mut set: libc::cpu_set_t = std::mem::zeroed();
                    for &c in cpus {
                        libc::CPU_SET(c, &mut set);
                    }
                    if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0
                    {
                        return Err(std::io::Error::last_os_error());
                    }
                }
                if let Some(priority) = fifo {
                    let p = libc::sched_param { sched_priority: priority };
                    if libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                }
                Ok(())
            });
        }
        cmd.spawn()
    }

    /// The processes that have ended since the last call, in start order.
    pub fn reap(&mut self) -> Vec<Ended> {
        let mut out = Vec::new();
        for m in &mut self.members {
            if m.ended.is_some() {
                continue;
            }
            if let Ok(Some(status)) = m.child.try_wait() {
                let c = code(status);
                m.ended = Some(c);
                out.push(Ended { name: m.role.name.clone(), code: c, fatal: m.role.fatal });
            }
        }
        out
    }

    /// The exit code of `name`, once it has ended and been reaped.
    pub fn ended(&self, name: &str) -> Option<i32> {
        self.members.iter().find(|m| m.role.name == name).and_then(|m| m.ended)
    }

    /// The pid of `name`.
    pub fn pid(&self, name: &str) -> Option<u32> {
        self.members.iter().find(|m| m.role.name == name).map(|m| m.child.id())
    }

    /// How many processes still run.
    pub fn running(&mut self) -> usize {
        self.reap();
        self.members.iter().filter(|m| m.ended.is_none()).count()
    }

    /// Waits up to `timeout` for every process to end by itself; true when all did.
    pub fn wait_all(&mut self, timeout: Duration) -> bool {
        let until = Instant::now() + timeout;
        while self.running() > 0 {
            if Instant::now() >= until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        true
    }

    /// Stops what still runs: SIGTERM, then SIGKILL after `grace`; reaps every process.
    pub fn stop(&mut self, grace: Duration) {
        self.reap();
        for m in self.members.iter().filter(|m| m.ended.is_none()) {
            // SAFETY: kill(2) on our own unreaped child's pid has no memory effects.
            unsafe {
                libc::kill(m.child.id() as i32, libc::SIGTERM);
            }
        }
        if !self.wait_all(grace) {
            for m in self.members.iter_mut().filter(|m| m.ended.is_none()) {
                let _ = m.child.kill();
            }
            self.wait_all(Duration::from_secs(5));
        }
    }

    /// Every process that ended with a code other than 0, in start order.
    pub fn failures(&self) -> Vec<Ended> {
        self.members
            .iter()
            .filter_map(|m| {
                m.ended.filter(|&c| c != 0).map(|code| Ended {
                    name: m.role.name.clone(),
                    code,
                    fatal: m.role.fatal,
                })
            })
            .collect()
    }
}

impl Drop for ProcessSet {
    /// Leaves nothing running.
    fn drop(&mut self) {
        self.stop(STOP_GRACE);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn a_cpu_list_parses_ranges_and_names_the_machine_on_a_bad_one() {
        let allowed = allowed_cpus();
        assert!(!allowed.is_empty());
        assert_eq!(parse_cpus(&allowed[0].to_string()).unwrap(), vec![allowed[0]]);
        for bad in ["", "x", "3-1", "0-", "99999", "1023"] {
            let e = parse_cpus(bad).unwrap_err();
            assert!(e.contains("--cpus") && e.contains("this machine has CPUs"), "{bad}: {e}");
        }
        assert_eq!(ranges(&[0, 1, 2, 5, 7, 8]), "0-2,5,7-8");
    }

    #[test]
    fn a_set_reports_each_exit_once_with_its_code_and_stops_the_rest() {
        let mut set = ProcessSet::new(Placement::default());
        set.start(Role::new("fails", "sh", true).args(["-c", "exit 3"]), None).unwrap();
        set.start(Role::new("sleeps", "sleep", false).args(["30"]), None).unwrap();
        let until = Instant::now() + Duration::from_secs(10);
        let mut ended = Vec::new();
        while ended.is_empty() && Instant::now() < until {
            ended = set.reap();
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(ended, vec![Ended { name: "fails".into(), code: 3, fatal: true }]);
        assert!(set.reap().is_empty(), "an exit is reported once");
        assert_eq!(set.running(), 1);
        set.stop(Duration::from_secs(5));
        assert_eq!(set.ended("sleeps"), Some(128 + libc::SIGTERM));
        assert_eq!(set.failures().len(), 2);
    }
}
