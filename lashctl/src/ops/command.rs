//! `lashctl swap` and `lashctl status`: the supervisor's command channel.

use crate::common::output::out;
use std::time::Duration;

use lashless::config::LawKind;
use lashless::io::ipc::send_command;
use lashless::io::topics::validate_namespace;
use lashless::wire::{
    COMMAND_STATUS, COMMAND_SWAP, CommandReply, CommandRequest, INSTANCE_ACTIVE, INSTANCE_BACKLASH,
    INSTANCE_WARM, Slot, decode_name, encode_name,
};
use lashless_process::runtime::RunError;

const TIMEOUT: Duration = Duration::from_secs(3);

/// The name of a law code (`?` for a code this build does not know).
fn law_name(code: u8) -> &'static str {
    LawKind::name_of(code)
}

/// Asks for a swap; exit 1 (a runtime outcome) when refused.
pub fn swap(namespace: &str, slot: &str, to: &str, json: bool) -> Result<(), RunError> {
    validate_namespace(namespace).map_err(RunError::BadInput)?;
    let slot = Slot::parse(slot)
        .ok_or_else(|| RunError::BadInput(format!("--slot {slot:?} is invalid")))?;
    if to.is_empty() || to.len() > lashless::wire::NAME_LEN {
        return Err(RunError::BadInput(format!("--to {to:?} is invalid: use 1-32 bytes")));
    }
    let req = CommandRequest { kind: COMMAND_SWAP, slot: slot as u32, target: encode_name(to) };
    let r = send_command(namespace, req, TIMEOUT)?;
    let accepted = r.accepted == 1;
    if json {
        let v = serde_json::json!({
            "accepted": accepted,
            "tick": r.tick,
            "slot": slot.name(),
            "from": decode_name(&r.from),
            "to": decode_name(&r.to),
            "du": r.du,
            "reason": decode_name(&r.reason),
        });
        out!("{v}");
    } else if accepted {
        out!(
            "swapped {}: {} -> {} at tick {} (du {:+.6} N*m)",
            slot.name(),
            decode_name(&r.from),
            decode_name(&r.to),
            r.tick,
            r.du
        );
    } else {
        out!(
            "refused {}: {} -> {}: {}",
            slot.name(),
            decode_name(&r.from),
            to,
            decode_name(&r.reason)
        );
    }
    if accepted {
        Ok(())
    } else {
        Err(RunError::Runtime(format!("swap refused: {}", decode_name(&r.reason))))
    }
}

/// The instances the reply lists, the contact slot's first, each slot's by name (the
/// supervisor lists them in the order they joined, which varies from run to run).
fn instances(r: &CommandReply) -> Vec<serde_json::Value> {
    let mut list: Vec<serde_json::Value> = r
        .instances
        .iter()
        .zip(r.instance_flags.iter().zip(&r.instance_law))
        .filter(|(n, _)| n[0] != 0)
        .map(|(n, (f, l))| {
            serde_json::json!({
                "name": decode_name(n),
                "slot": if f & INSTANCE_BACKLASH != 0 { "backlash" } else { "contact" },
                "law": law_name(*l),
                "warm": f & INSTANCE_WARM != 0,
                "active": f & INSTANCE_ACTIVE != 0,
            })
        })
        .collect();
    let key = |v: &serde_json::Value| (v["slot"] != "contact", v["name"].to_string());
    list.sort_by_key(key);
    list
}

/// A float for JSON: `null` when not finite (a supervisor that reports no estimate).
fn json_f64(v: f64) -> serde_json::Value {
    if v.is_finite() { v.into() } else { serde_json::Value::Null }
}

/// The gap-estimate line of the text status: `â = 0.07998 ± 0.00004 rad (nominal 0.1)`.
pub(crate) fn gap_text(a_estimate: f64, a_sigma: f64, a_nominal: f64) -> String {
    let estimate = if a_estimate.is_finite() {
        // σ falls to micro-radians on a clean encoder: keep its digits rather than 0.00000.
        let sigma = match a_sigma {
            s if !s.is_finite() => String::new(),
            s if s != 0.0 && s < 1e-5 => format!(" ± {s:.1e}"),
            s => format!(" ± {s:.5}"),
        };
        format!("â = {a_estimate:.5}{sigma} rad")
    } else {
        "â unknown".into()
    };
    if a_nominal.is_finite() { format!("{estimate} (nominal {a_nominal})") } else { estimate }
}

/// Prints the loop's status.
pub fn status(namespace: &str, json: bool) -> Result<(), RunError> {
    validate_namespace(namespace).map_err(RunError::BadInput)?;
    let r = send_command(
        namespace,
        CommandRequest { kind: COMMAND_STATUS, ..CommandRequest::default() },
        TIMEOUT,
    )?;
    let list = instances(&r);
    if json {
        let v = serde_json::json!({
            "namespace": namespace,
            "tick": r.tick,
            "rate_hz": r.rate_hz,
            "uptime_s": r.uptime_s,
            "deadline_misses": r.deadline_misses,
            "failovers": r.failovers,
            "swaps": r.swaps,
            "a_estimate": json_f64(r.a_estimate),
            "a_sigma": json_f64(r.a_sigma),
            "a_nominal": json_f64(r.a_nominal),
            "active": { "contact": decode_name(&r.active[0]), "backlash": decode_name(&r.active[1]) },
            "instances": list,
        });
        out!("{v}");
        return Ok(());
    }
    out!(
        "namespace {namespace}: tick {}, {:.1} Hz, up {:.1} s, {} deadline misses, {} failovers, {} swaps",
        r.tick,
        r.rate_hz,
        r.uptime_s,
        r.deadline_misses,
        r.failovers,
        r.swaps
    );
    out!("  gap estimate: {}", gap_text(r.a_estimate, r.a_sigma, r.a_nominal));
    for (i, slot) in Slot::ALL.iter().enumerate() {
        out!("  {:<8} active {}", slot.name(), decode_name(&r.active[i]));
    }
    for v in list {
        out!(
            "    {:<8} {:<16} {:<8} {}{}",
            v["slot"].as_str().unwrap_or(""),
            v["name"].as_str().unwrap_or(""),
            v["law"].as_str().unwrap_or(""),
            if v["warm"].as_bool() == Some(true) { "warm" } else { "cold" },
            if v["active"].as_bool() == Some(true) { ", active" } else { "" }
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_law_code_is_named_and_an_unknown_one_is_a_question_mark() {
        for law in LawKind::ALL {
            assert_eq!(law_name(law.code()), law.name());
        }
        assert_eq!(law_name(5), "adaptive");
        assert_eq!(law_name(0), "?");
        assert_eq!(law_name(99), "?");
    }

    #[test]
    fn the_gap_line_shows_the_estimate_its_sigma_and_the_nominal() {
        assert_eq!(gap_text(0.079_98, 4.2e-5, 0.1), "â = 0.07998 ± 0.00004 rad (nominal 0.1)");
        assert_eq!(gap_text(f64::NAN, f64::NAN, 0.1), "â unknown (nominal 0.1)");
        assert_eq!(gap_text(0.1, 3.4e-7, 0.1), "â = 0.10000 ± 3.4e-7 rad (nominal 0.1)");
        assert_eq!(gap_text(0.1, f64::INFINITY, f64::NAN), "â = 0.10000 rad");
    }
}
