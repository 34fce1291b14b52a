//! The live commands: monitors of a running loop (`record`, `echo`, `monitor`,
//! `foxglove`) and the zenoh `bridge`, reading through [`source::Source`]. A monitor never
//! holds the loop: it polls safe-overflow queues, with no listener the loop would wake.

pub mod bridge;
pub mod echo;
pub mod foxglove;
pub mod monitor;
pub mod origin;
pub mod record;
pub mod source;
