//! The command examples of the README and the guides, run and compared with what they
//! show. An example is a fenced block whose first line is a `$ ` command; each `$ ` line is
//! run in a shell at the workspace root (the release binaries first on `PATH`, results
//! under the test's scratch folder), and the lines under it are what it must print,
//! stdout and stderr together. A command ending in `&` runs in the background while the
//! rest of the block goes on; a loop launched so is waited for until every instance is
//! warm, as a reader would wait before the next command, and once the block is done
//! whatever still runs gets the reader's Ctrl-C (its process group's SIGINT), which it
//! must answer by stopping cleanly (exit 0, or 130 for a launch cut short). A file a page
//! writes under `out/` (`--out out/model.toml`) goes under the test's scratch folder.
//!
//! What depends on the run is masked before the comparison, on both sides: every
//! number, every `key=value` value, every path, and the values of a JSON line (its keys
//! are compared); runs of spaces count as one; of the words a run chooses between
//! (`exactly` or `unlike` the project's watchdog, an instance `warm` or `cold`) either
//! stands. A line `...` stands for
//! any further output. A namespace a block names (`--namespace demo`) is run as the test's own, and
//! shown back under the block's name; a launch without one gets one too.

#![allow(clippy::unwrap_used)] // test support: a failed step is a failed test

use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

use crate::{Proc, bin, bin_dir, code, eventually, namespace, processes_mentioning, root, run};

/// One `$ ` command of an example and what it shows.
#[derive(Debug, Clone)]
pub struct Step {
    /// The command line as the page shows it (without `$ ` and a trailing comment).
    pub command: String,
    /// Whether it runs in the background (`&`).
    pub background: bool,
    /// The lines it shows.
    pub shows: Vec<String>,
}

/// One example: where it is and its commands.
#[derive(Debug, Clone)]
pub struct Example {
    /// `docs/operating.md:150`: the page and the line of its first command.
    pub at: String,
    pub steps: Vec<Step>,
}

/// The pages whose examples are checked.
pub const PAGES: [&str; 8] = [
    "README.md",
    "docs/operating.md",
    "docs/monitoring.md",
    "docs/results.md",
    "docs/driver-guide.md",
    "docs/commissioning.md",
    "docs/benchmarks.md",
    "docs/architecture.md",
];

/// Every example of `page` (relative to the workspace root).
pub fn examples(page: &str) -> Vec<Example> {
    let text = std::fs::read_to_string(root().join(page)).unwrap();
    let mut out = Vec::new();
    let mut block: Option<(usize, Vec<&str>)> = None;
    for (i, line) in text.lines().enumerate() {
        match (&mut block, line.trim_start().starts_with("```")) {
            (None, true) => block = Some((i + 2, Vec::new())),
            (Some((first, lines)), true) => {
                if lines.first().is_some_and(|l| l.starts_with("$ ")) {
                    out.push(parse(format!("{page}:{first}"), lines));
                }
                block = None;
            }
            (Some((_, lines)), false) => lines.push(line),
            (None, false) => {}
        }
    }
    out
}

fn parse(at: String, lines: &[&str]) -> Example {
    let mut steps: Vec<Step> = Vec::new();
    for line in lines {
        if let Some(cmd) = line.strip_prefix("$ ") {
            // A trailing `# comment` is the page talking to the reader.
            let cmd = cmd.split("  #").next().unwrap_or(cmd).trim();
            let (command, background) = match cmd.strip_suffix('&') {
                Some(c) => (c.trim().to_string(), true),
                None => (cmd.to_string(), false),
            };
            steps.push(Step { command, background, shows: Vec::new() });
        } else if let Some(step) = steps.last_mut() {
            step.shows.push(line.to_string());
        }
    }
    Example { at, steps }
}

/// The namespaces of one example run: the page's name for each, and the test's.
#[derive(Debug, Default)]
struct Names(Vec<(String, String)>);

impl Names {
    /// The command with its namespaces made the test's own (a launch without one gets
    /// the test's `default`).
    fn rewrite(&mut self, command: &str, tag: &str) -> String {
        let mut words: Vec<String> = command.split(' ').map(str::to_string).collect();
        let mut named = false;
        for i in 1..words.len() {
            if words[i - 1] == "--namespace" {
                words[i] = self.own(&words[i], tag);
                named = true;
            }
        }
        let mut out = words.join(" ");
        if !named && command.starts_with("scripts/launch.sh") {
            out += &format!(" --namespace {}", self.own("default", tag));
        }
        out
    }

    fn own(&mut self, page: &str, tag: &str) -> String {
        if let Some((_, ours)) = self.0.iter().find(|(p, _)| p == page) {
            return ours.clone();
        }
        let ours = namespace(&format!("{tag}{}", self.0.len()));
        self.0.push((page.to_string(), ours.clone()));
        ours
    }

    /// Output with the test's namespaces shown under the page's names.
    fn back(&self, text: &str) -> String {
        self.0.iter().fold(text.to_string(), |t, (page, ours)| t.replace(ours, page))
    }

    fn all(&self) -> Vec<String> {
        self.0.iter().map(|(_, ours)| ours.clone()).collect()
    }
}

/// Runs `example` and compares each command's output with what the page shows; `Err`
/// says where they part. Its namespaces are named after `tag`, unique to the test, and
/// `scratch` gets the results (`LASHLESS_OUT`).
pub fn check(example: &Example, tag: &str, scratch: &Path) -> Result<(), String> {
    let mut names = Names::default();
    let mut background = Vec::new();
    let result = (|| {
        for step in &example.steps {
            let command = names.rewrite(&step.command, tag);
            // Files a page writes to `out/` go to the test's own `out/`.
            let command = command.replace(" out/", " \"$LASHLESS_OUT\"/");
            std::fs::create_dir_all(scratch.join("out")).map_err(|e| e.to_string())?;
            let mut shell = shell(&command, scratch);
            if step.background {
                let p = Proc::spawn(&step.command, shell.process_group(0));
                if command.starts_with("scripts/launch.sh") {
                    let ns = names.all().pop().unwrap_or_default();
                    wait_warm(&ns)
                        .map_err(|e| format!("{}: `{}`: {e}", example.at, step.command))?;
                }
                background.push(p);
                continue;
            }
            let out = run(&step.command, &mut shell, Duration::from_secs(120));
            let said = names.back(&String::from_utf8_lossy(&out.stdout));
            compare(&step.shows, &said).map_err(|e| {
                format!(
                    "{}: `{}` (exit {}): {e}\n--- it printed:\n{said}",
                    example.at,
                    step.command,
                    code(&out.status)
                )
            })?;
        }
        Ok(())
    })();
    // What still runs in the background is stopped as a reader would: Ctrl-C.
    for mut p in background {
        if p.running() {
            p.signal_group(libc::SIGINT);
        }
        let out = p.wait(Duration::from_secs(60));
        if result.is_ok() && !matches!(code(&out.status), 0 | 130) {
            return Err(format!(
                "{}: a background command exited {}: {}",
                example.at,
                code(&out.status),
                String::from_utf8_lossy(&out.stderr)
            ));
        }
    }
    for ns in names.all() {
        let _ = Command::new(bin("lashctl")).args(["cleanup", "--namespace", &ns]).output();
        if !eventually(Duration::from_secs(5), || processes_mentioning(&ns).is_empty()) {
            return Err(format!("{}: processes of {ns} left", example.at));
        }
    }
    result
}

fn shell(command: &str, scratch: &Path) -> Command {
    let path = format!("{}:{}", bin_dir().display(), std::env::var("PATH").unwrap_or_default());
    let mut c = Command::new("bash");
    c.arg("-c")
        .arg(format!("{{ {command}\n}} 2>&1"))
        .current_dir(root())
        .env("PATH", path)
        .env("LASHLESS_BIN_DIR", bin_dir())
        .env("LASHLESS_OUT", scratch.join("out"));
    // Only a Python command waits for the packages (a fresh clone installs them first).
    if command.contains("python3") {
        c.env("PYTHONPATH", crate::python::python_path(&[]));
    }
    c
}

/// Waits until the supervisor in `ns` reports every instance warm and its rate.
fn wait_warm(ns: &str) -> Result<(), String> {
    let status = || {
        let out =
            Command::new(bin("lashctl")).args(["status", "--json", "--namespace", ns]).output();
        out.ok()
            .and_then(|o| serde_json::from_slice::<serde_json::Value>(&o.stdout).ok())
            .unwrap_or_default()
    };
    let warm = eventually(Duration::from_secs(60), || {
        let s = status();
        // Past its first second: the rate is measured.
        s["rate_hz"].as_f64().is_some_and(|hz| hz > 0.0)
            && s["instances"].as_array().is_some_and(|i| i.iter().all(|i| i["warm"] == true))
    });
    if warm { Ok(()) } else { Err(format!("the loop did not come up: {}", status())) }
}

/// `shows` against `said`, line by line, masked.
fn compare(shows: &[String], said: &str) -> Result<(), String> {
    let said: Vec<&str> = said.lines().collect();
    for (i, want) in shows.iter().enumerate() {
        if want.trim() == "..." {
            return Ok(());
        }
        let Some(got) = said.get(i) else {
            return Err(format!("line {} missing: {want:?}", i + 1));
        };
        if mask(want) != mask(got) {
            return Err(format!("line {} differs:\n  page: {want}\n  run:  {got}", i + 1));
        }
    }
    if said.len() > shows.len() {
        return Err(format!("{} more lines than the page shows", said.len() - shows.len()));
    }
    Ok(())
}

/// Words a run chooses between: shown as one (the first as the second). A busy machine
/// can cool an instance for a moment (`cold`, until its outputs are finite for
/// `warm_ticks` again), and a watchdog can end a tick off the project's schedule.
const EITHER: [(&str, &str); 3] = [("unlike", "exactly"), ("cold", "warm"), ("cold,", "warm,")];

/// A line with what depends on the run taken out.
pub fn mask(line: &str) -> String {
    let line = line.trim_end();
    if line.starts_with('{')
        && let Ok(serde_json::Value::Object(m)) = serde_json::from_str(line)
    {
        return format!("json {:?}", m.keys().collect::<Vec<_>>());
    }
    let mut out = String::new();
    for word in line.split_whitespace() {
        if !out.is_empty() {
            out.push(' ');
        }
        let word = match word.split_once('=') {
            Some((key, _))
                if !key.is_empty() && key.chars().all(|c| c.is_alphanumeric() || c == '_') =>
            {
                format!("{key}=V")
            }
            _ => word.to_string(),
        };
        if word.contains('/')
            && (word.starts_with('/') || word.contains("/out") || word.starts_with("out/"))
        {
            out.push_str("PATH");
            continue;
        }
        let word = EITHER.iter().fold(word, |w, (a, b)| if w == *a { b.to_string() } else { w });
        out.push_str(&numbers(&word));
    }
    out
}

/// Every number in `word` as `N`.
fn numbers(word: &str) -> String {
    let mut out = String::new();
    let chars: Vec<char> = word.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let signed = (c == '-' || c == '+' || c == '−')
            && chars.get(i + 1).is_some_and(char::is_ascii_digit)
            && (i == 0 || !chars[i - 1].is_alphanumeric());
        if c.is_ascii_digit() || signed {
            i += 1;
            while i < chars.len()
                && (chars[i].is_ascii_digit()
                    || (chars[i] == '.' && chars.get(i + 1).is_some_and(char::is_ascii_digit))
                    || ((chars[i] == 'e' || chars[i] == 'E')
                        && chars.get(i + 1).is_some_and(|n| n.is_ascii_digit() || *n == '-')))
            {
                i += if chars[i] == 'e' || chars[i] == 'E' { 2 } else { 1 };
            }
            out.push('N');
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masking_keeps_the_words_and_drops_numbers_values_paths_and_json_values() {
        assert_eq!(mask("  impacts = 14"), "impacts = N");
        assert_eq!(mask("tick=2393 torque=-13.5 mode=accelerate"), "tick=V torque=V mode=V");
        assert_eq!(mask("period p50 1.000 ms, max 2.0e-3 s"), "period pN N ms, max N s");
        assert_eq!(mask("in 12.53s wall"), "in Ns wall");
        assert_eq!(mask("trace: /work/main/out/latest/trace.csv  x"), "trace: PATH x");
        assert_eq!(mask(r#"{"tick":2500,"kind":"mode"}"#), r#"json ["kind", "tick"]"#);
        assert_ne!(mask("PASS  ticks"), mask("FAIL  ticks"));
        assert_ne!(mask("contact-a"), mask("contact-b"));
        assert_eq!(mask("linear   cold, active"), mask("linear warm, active"));
        assert_eq!(mask("linear cold"), mask("linear warm"));
    }

    #[test]
    fn a_block_parses_into_commands_background_ones_and_what_each_shows() {
        let lines = ["$ a --x 1 &      # or yours", "$ b", "out 1", "out 2", "$ c"];
        let e = parse("p:1".into(), &lines);
        assert_eq!(e.steps.len(), 3);
        assert_eq!((e.steps[0].command.as_str(), e.steps[0].background), ("a --x 1", true));
        assert_eq!(e.steps[1].shows, ["out 1", "out 2"]);
        assert!(e.steps[2].shows.is_empty());
        assert!(compare(&e.steps[1].shows, "out 7\nout 8\n").is_ok());
        assert!(compare(&e.steps[1].shows, "out 7\n").is_err());
        assert!(compare(&["x".into(), "...".into()], "x\ny\nz").is_ok());
    }
}
