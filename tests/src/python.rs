//! The Python interpreter for the tests that run Python clients (`monitors/python/`, the
//! MCAP reader), with the packages pinned in `tests/python-requirements.txt` (the
//! client's `iceoryx2` and `eclipse-zenoh` of `monitors/python/requirements.txt`, the
//! plant driver's `numpy` of `drivers/python/requirements.txt`, and `mcap`): used from the
//! interpreter when it has them, else installed once into `target/py-iceoryx2`
//! (`pip install --target`, which a distribution's "externally managed" Python allows)
//! and put on `PYTHONPATH`. What cannot be provisioned fails the test saying what is
//! missing; nothing is skipped.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::root;

/// The interpreter: `$PYTHON` if set, else `python3` from `PATH`.
pub fn python() -> String {
    std::env::var("PYTHON").unwrap_or_else(|_| "python3".into())
}

/// The pinned package version.
pub const PINNED: &str = "0.10.0";

/// The pinned `mcap` package (the MCAP recording test reads recordings with it).
pub const PINNED_MCAP: &str = "1.6.0";

/// The pinned `eclipse-zenoh` package (the zenoh client `monitors/python/zenoh_echo.py`).
pub const PINNED_ZENOH: &str = "1.10.2";

/// The pinned `numpy` package (the Python plant driver `drivers/python/plant.py`).
pub const PINNED_NUMPY: &str = "2.2.6";

/// Whether `python()` imports the pinned packages, with `dir` on its path if given.
pub fn has_pinned(dir: Option<&Path>) -> bool {
    let mut cmd = Command::new(python());
    cmd.args([
        "-c",
        "import importlib.metadata as m, iceoryx2, mcap, zenoh, numpy; \
         print(m.version('iceoryx2'), m.version('mcap'), m.version('eclipse-zenoh'), \
         m.version('numpy'))",
    ]);
    if let Some(d) = dir {
        cmd.env("PYTHONPATH", d);
    }
    cmd.output().is_ok_and(|o| {
        o.status.success()
            && String::from_utf8_lossy(&o.stdout).trim()
                == format!("{PINNED} {PINNED_MCAP} {PINNED_ZENOH} {PINNED_NUMPY}")
    })
}

/// Where the harness put the pinned package (`None`: the interpreter has it itself).
/// Provisioned once per test run; fails (never skips) naming what is missing.
pub fn site() -> Option<PathBuf> {
    static SITE: std::sync::OnceLock<Option<PathBuf>> = std::sync::OnceLock::new();
    SITE.get_or_init(|| {
        if let Err(e) = Command::new(python()).arg("--version").output() {
            panic!(
                "cannot run {} ({e}): the Python client's tests need Python 3 with pip",
                python()
            );
        }
        if has_pinned(None) {
            return None;
        }
        let dir = root().join("target/py-iceoryx2");
        if has_pinned(Some(&dir)) {
            return Some(dir);
        }
        let out = Command::new(python())
            .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--upgrade"])
            .arg("--target")
            .arg(&dir)
            .arg("-r")
            .arg(root().join("tests/python-requirements.txt"))
            .env("PIP_BREAK_SYSTEM_PACKAGES", "1")
            .output()
            .unwrap_or_else(|e| panic!("cannot run {} -m pip ({e}): install pip", python()));
        assert!(
            out.status.success(),
            "installing iceoryx2=={PINNED}, mcap=={PINNED_MCAP}, eclipse-zenoh=={PINNED_ZENOH} and numpy=={PINNED_NUMPY} into {} failed (pip needs the package registry):\n{}",
            dir.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            has_pinned(Some(&dir)),
            "iceoryx2=={PINNED}, mcap=={PINNED_MCAP}, eclipse-zenoh=={PINNED_ZENOH} or numpy=={PINNED_NUMPY} in {} does not import",
            dir.display()
        );
        Some(dir)
    })
    .clone()
}

/// `PYTHONPATH` for a client command: `dirs`, then the provisioned package if any.
pub fn python_path(dirs: &[PathBuf]) -> std::ffi::OsString {
    let all: Vec<PathBuf> = dirs.iter().cloned().chain(site()).collect();
    std::env::join_paths(all).unwrap_or_default()
}

/// Fails (never skips) unless the Python client can run: Python 3, and the pinned
/// iceoryx2 package, provisioned if need be.
pub fn require_python_client() {
    let site = site();
    assert!(
        has_pinned(site.as_deref()),
        "iceoryx2=={PINNED}, mcap=={PINNED_MCAP}, eclipse-zenoh=={PINNED_ZENOH} or numpy=={PINNED_NUMPY} is not importable"
    );
}
