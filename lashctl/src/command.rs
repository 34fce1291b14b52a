//! `lashctl swap` and `lashctl status`: the supervisor's command channel.

use std::time::Duration;

use lashless::config::LawKind;
use lashless::ipc::send_command;
use lashless::runtime::RunError;
use lashless::topics::validate_namespace;
use lashless::wire::{
    COMMAND_STATUS, COMMAND_SWAP, CommandReply, CommandRequest, INSTANCE_ACTIVE, INSTANCE_BACKLASH,
    INSTANCE_WARM, Slot, decode_name, encode_name,
};

const TIMEOUT: Duration = Duration::from_secs(3);

/// The name of a law code (`?` for a code this build does not know).
pub(crate) fn law_name(code: u8) -> &'static str {
    [LawKind::Linear, LawKind::Paper, LawKind::PiP, LawKind::None]
        .into_iter()
        .find(|l| l.code() == code)
        .map_or("?", |l| l.name())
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
        println!("{v}");
    } else if accepted {
        println!(
            "swapped {}: {} -> {} at tick {} (du {:+.6} N*m)",
            slot.name(),
            decode_name(&r.from),
            decode_name(&r.to),
            r.tick,
            r.du
        );
    } else {
        println!(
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

fn instances(r: &CommandReply) -> Vec<serde_json::Value> {
    r.instances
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
        .collect()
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
            "active": { "contact": decode_name(&r.active[0]), "backlash": decode_name(&r.active[1]) },
            "instances": list,
        });
        println!("{v}");
        return Ok(());
    }
    println!(
        "namespace {namespace}: tick {}, {:.1} Hz, up {:.1} s, {} deadline misses, {} failovers, {} swaps",
        r.tick, r.rate_hz, r.uptime_s, r.deadline_misses, r.failovers, r.swaps
    );
    for (i, slot) in Slot::ALL.iter().enumerate() {
        println!("  {:<8} active {}", slot.name(), decode_name(&r.active[i]));
    }
    for v in list {
        println!(
            "    {:<8} {:<16} {:<7} {}{}",
            v["slot"].as_str().unwrap_or(""),
            v["name"].as_str().unwrap_or(""),
            v["law"].as_str().unwrap_or(""),
            if v["warm"].as_bool() == Some(true) { "warm" } else { "cold" },
            if v["active"].as_bool() == Some(true) { ", active" } else { "" }
        );
    }
    Ok(())
}
