//! The physical model: the two-mass drive with a dead zone ([`plant`], eqs. (1)–(2)), its
//! parameters and their checks ([`params`]), and the reference signals the load follows
//! ([`mod@reference`]). Depends on nothing else in the crate.

pub mod params;
pub mod plant;
pub mod reference;
