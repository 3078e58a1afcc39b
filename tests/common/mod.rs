//! Helpers shared by the integration tests (and, through `#[path]`, the benches).

pub mod tick;
