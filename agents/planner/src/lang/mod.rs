//! The program language: a sandboxed Python subset.

pub mod interp;
pub mod lexer;
pub mod parser;

pub use interp::{check, Host, Interpreter, Limits, Signature, Value};

/// An error in a program, with where it is.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("line {line}, column {col}: {message}")]
pub struct LangError {
    /// Line, 1-based.
    pub line: usize,
    /// Column, 1-based.
    pub col: usize,
    /// What is wrong.
    pub message: String,
}

impl LangError {
    /// An error at a place.
    pub fn new(line: usize, col: usize, message: impl Into<String>) -> Self {
        Self {
            line,
            col,
            message: message.into(),
        }
    }
}

/// Parses a program.
pub fn parse(src: &str) -> Result<Vec<parser::Stmt>, LangError> {
    let program = parser::parse(&lexer::lex(src)?)?;
    if program.is_empty() {
        return Err(LangError::new(
            1,
            1,
            "the program is empty (no statements, only comments or blank lines)",
        ));
    }
    Ok(program)
}

/// Parses, checks and runs a program against a host.
pub fn run(src: &str, host: &mut dyn Host, limits: Limits) -> Result<u64, LangError> {
    let program = parse(src)?;
    check(&program, host)?;
    let mut interp = Interpreter::new(host, limits);
    interp.run(&program)?;
    Ok(interp.steps())
}
