//! End-to-end tests: they run the built `symlight` binary on scenes rendered by the project's
//! generator and check the files it writes against ground truth composed by linearity.

mod util;

mod bad_input;
mod cli;
mod colour;
mod edit;
mod farm;
mod fidelity;
mod hostile;
mod interop;
mod ofx;
mod path_traced;
mod physics;
mod preview;
mod usd;
mod watch;
mod watch_policy;
mod webdriver;
