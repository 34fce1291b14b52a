//! The physical model: the two-mass drive with a dead zone ([`plant`], eqs. (1)–(2)), its
//! parameters and their checks ([`params`]), and the reference signals the load follows
//! ([`mod@reference`]), and what the encoders report of it ([`sensing`]: counts, noise,
//! delay). Depends on nothing else in the crate.

pub mod params;
pub mod plant;
pub mod reference;
pub mod sensing;
