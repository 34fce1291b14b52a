//! `lashctl cleanup` and the tidying every command against a namespace does.

use lashless_process::runtime::RunError;

use crate::common::output::out;

/// `result`, after removing the namespace's iceoryx2 node counter when nothing of it
/// runs (a command against no loop must leave no file).
pub fn tidy<T>(namespace: &str, result: Result<T, RunError>) -> Result<T, RunError> {
    if lashless::io::topics::validate_namespace(namespace).is_ok() {
        let _ = lashless::io::ipc::cleanup_namespace(namespace);
    }
    result
}

/// `lashctl cleanup`: removes what crashed processes of a namespace left behind.
pub fn cleanup(namespace: &str) -> Result<(), RunError> {
    lashless::io::topics::validate_namespace(namespace).map_err(RunError::BadInput)?;
    if let Some(owner) = lashless::io::ipc::remove_foreign_node_counter(namespace)? {
        out!("namespace {namespace}: removed a node counter that uid {owner} had made");
    }
    let r = lashless::io::ipc::cleanup_namespace(namespace)?;
    out!(
        "namespace {namespace}: removed {} dead node(s); {} alive; node counter {}",
        r.dead_removed,
        r.alive,
        if r.counter_removed { "removed" } else { "kept" }
    );
    Ok(())
}
