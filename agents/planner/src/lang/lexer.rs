//! Tokens of the program language, with line and column, and Python's indentation as
//! INDENT / DEDENT tokens.

use super::LangError;

/// A token.
#[derive(Clone, Debug, PartialEq)]
pub enum Tok {
    /// A name.
    Name(String),
    /// An integer literal.
    Int(i64),
    /// A float literal.
    Float(f64),
    /// A string literal.
    Str(String),
    /// An operator or punctuation (`+`, `==`, `(`, ...).
    Op(&'static str),
    /// End of a logical line.
    Newline,
    /// The block got deeper.
    Indent,
    /// The block ended.
    Dedent,
    /// End of input.
    End,
}

/// A token and where it starts (1-based).
#[derive(Clone, Debug, PartialEq)]
pub struct Token {
    /// The token.
    pub tok: Tok,
    /// Line.
    pub line: usize,
    /// Column.
    pub col: usize,
}

const OPS: [&str; 27] = [
    "**", "//", "==", "!=", "<=", ">=", "+=", "-=", "*=", "/=", "+", "-", "*", "/", "%", "(", ")",
    "[", "]", "{", "}", ",", ":", "=", "<", ">", ".",
];

/// Longest source the lexer accepts, bytes.
pub const MAX_SOURCE: usize = 64 * 1024;

/// Splits a program into tokens.
pub fn lex(src: &str) -> Result<Vec<Token>, LangError> {
    if src.len() > MAX_SOURCE {
        return Err(LangError::new(
            1,
            1,
            format!(
                "program is {} bytes, more than the {MAX_SOURCE} allowed",
                src.len()
            ),
        ));
    }
    let mut out = Vec::new();
    let mut indents = vec![0_usize];
    let mut depth = 0_usize; // open brackets: newlines inside them are ignored
    for (n, raw) in src.lines().enumerate() {
        let line = n + 1;
        let chars: Vec<char> = raw.chars().collect();
        let mut i = 0;
        // Indentation (only at the start of a logical line).
        if depth == 0 {
            let mut width = 0;
            while i < chars.len() && (chars[i] == ' ' || chars[i] == '\t') {
                width += if chars[i] == '\t' { 8 - width % 8 } else { 1 };
                i += 1;
            }
            if i >= chars.len() || chars[i] == '#' {
                continue; // blank or comment-only line
            }
            let current = *indents.last().unwrap_or(&0);
            if width > current {
                indents.push(width);
                out.push(Token {
                    tok: Tok::Indent,
                    line,
                    col: 1,
                });
            } else {
                while width < *indents.last().unwrap_or(&0) {
                    indents.pop();
                    out.push(Token {
                        tok: Tok::Dedent,
                        line,
                        col: 1,
                    });
                }
                if width != *indents.last().unwrap_or(&0) {
                    return Err(LangError::new(
                        line,
                        1,
                        "indentation does not match any outer block",
                    ));
                }
            }
        }
        while i < chars.len() {
            let c = chars[i];
            let col = i + 1;
            if c == ' ' || c == '\t' || c == '\r' {
                i += 1;
            } else if c == '#' {
                break;
            } else if c.is_ascii_digit()
                || (c == '.' && chars.get(i + 1).is_some_and(char::is_ascii_digit))
            {
                let start = i;
                while i < chars.len()
                    && (chars[i].is_ascii_alphanumeric()
                        || chars[i] == '.'
                        || chars[i] == '_'
                        || ((chars[i] == '-' || chars[i] == '+')
                            && matches!(chars[i - 1], 'e' | 'E')))
                {
                    i += 1;
                }
                let text: String = chars[start..i].iter().filter(|c| **c != '_').collect();
                let tok = if text.contains(['.', 'e', 'E']) {
                    text.parse::<f64>()
                        .map(Tok::Float)
                        .map_err(|_| LangError::new(line, col, format!("bad number `{text}`")))?
                } else {
                    text.parse::<i64>()
                        .map(Tok::Int)
                        .map_err(|_| LangError::new(line, col, format!("bad number `{text}`")))?
                };
                out.push(Token { tok, line, col });
            } else if c.is_alphabetic() || c == '_' {
                let start = i;
                while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                    i += 1;
                }
                out.push(Token {
                    tok: Tok::Name(chars[start..i].iter().collect()),
                    line,
                    col,
                });
            } else if c == '"' || c == '\'' {
                let quote = c;
                i += 1;
                let mut s = String::new();
                loop {
                    let Some(&ch) = chars.get(i) else {
                        return Err(LangError::new(
                            line,
                            col,
                            "string is not closed on its line",
                        ));
                    };
                    i += 1;
                    if ch == quote {
                        break;
                    }
                    if ch == '\\' {
                        let Some(&e) = chars.get(i) else {
                            return Err(LangError::new(
                                line,
                                col,
                                "string is not closed on its line",
                            ));
                        };
                        i += 1;
                        s.push(match e {
                            'n' => '\n',
                            't' => '\t',
                            other => other,
                        });
                    } else {
                        s.push(ch);
                    }
                }
                out.push(Token {
                    tok: Tok::Str(s),
                    line,
                    col,
                });
            } else {
                let rest: String = chars[i..chars.len().min(i + 2)].iter().collect();
                let Some(op) = OPS.iter().find(|op| rest.starts_with(**op)) else {
                    return Err(LangError::new(
                        line,
                        col,
                        format!("unexpected character `{c}`"),
                    ));
                };
                match *op {
                    "(" | "[" | "{" => depth += 1,
                    ")" | "]" | "}" => depth = depth.saturating_sub(1),
                    _ => {}
                }
                i += op.len();
                out.push(Token {
                    tok: Tok::Op(op),
                    line,
                    col,
                });
            }
        }
        if depth == 0
            && !matches!(
                out.last().map(|t| &t.tok),
                Some(Tok::Newline | Tok::Indent | Tok::Dedent) | None
            )
        {
            out.push(Token {
                tok: Tok::Newline,
                line,
                col: chars.len() + 1,
            });
        }
    }
    let last_line = src.lines().count().max(1);
    if depth > 0 {
        return Err(LangError::new(last_line, 1, "a bracket is not closed"));
    }
    while indents.len() > 1 {
        indents.pop();
        out.push(Token {
            tok: Tok::Dedent,
            line: last_line + 1,
            col: 1,
        });
    }
    out.push(Token {
        tok: Tok::End,
        line: last_line + 1,
        col: 1,
    });
    Ok(out)
}
