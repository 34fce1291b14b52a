//! The lower layer of lashctl: what the offline, live and operations commands share.
//! Nothing here imports from those folders.

pub mod mcap;
pub mod output;
pub mod plot;
pub mod scenario;
