//! `ballbotd`, the controller daemon (SPEC.md §4 executive, §7, §9): the supervised executive
//! over a transport, paced by a clock, logging every tick off the control thread.

pub mod core;
pub mod rt;
