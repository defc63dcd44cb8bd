//! The planner. For now: the sandboxed interpreter for the Python subset that LLM-written
//! robot programs use ([`lang`]).

pub mod lang;
