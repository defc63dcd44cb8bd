//! The parser: tokens to statements. The language is the Python subset robot programs use:
//! comments, assignments (also to an index and to a tuple of names, and `+=`), calls with
//! positional and keyword arguments, numbers, strings, lists, tuples, indexing, arithmetic,
//! comparisons, `and`/`or`/`not`, `for` over lists, `if`/`elif`/`else` and `pass`.

use super::lexer::{Tok, Token};
use super::LangError;

/// Where a node starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pos {
    /// Line, 1-based.
    pub line: usize,
    /// Column, 1-based.
    pub col: usize,
}

/// An expression.
#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    /// An integer.
    Int(i64),
    /// A float.
    Float(f64),
    /// A string.
    Str(String),
    /// `True` / `False`.
    Bool(bool),
    /// `None`.
    None,
    /// A variable.
    Name(String, Pos),
    /// `[a, b]`.
    List(Vec<Expr>),
    /// `(a, b)`.
    Tuple(Vec<Expr>),
    /// `f(a, k=b)`.
    Call {
        /// Function name.
        name: String,
        /// Positional arguments.
        args: Vec<Expr>,
        /// Keyword arguments.
        kwargs: Vec<(String, Expr)>,
        /// Where.
        pos: Pos,
    },
    /// `a[i]`.
    Index(Box<Expr>, Box<Expr>, Pos),
    /// `a op b`.
    Binary(&'static str, Box<Expr>, Box<Expr>, Pos),
    /// `-a`, `not a`.
    Unary(&'static str, Box<Expr>, Pos),
}

/// What an assignment writes to.
#[derive(Clone, Debug, PartialEq)]
pub enum Target {
    /// A variable.
    Name(String),
    /// Several variables (`a, b = ...`).
    Names(Vec<String>),
    /// `a[i] = ...`.
    Index(String, Expr),
}

/// A statement.
#[derive(Clone, Debug, PartialEq)]
pub enum Stmt {
    /// `target = value` or `target op= value` (`op` is `+`, `-`, `*`, `/` or empty).
    Assign(Target, &'static str, Expr, Pos),
    /// An expression for its effect (a call).
    Expr(Expr, Pos),
    /// `for name in iter: body`.
    For(Vec<String>, Expr, Vec<Stmt>, Pos),
    /// `if c: a elif d: b else: c`.
    If(Vec<(Expr, Vec<Stmt>)>, Vec<Stmt>, Pos),
    /// `pass`.
    Pass,
}

const MAX_NESTING: usize = 48;
const FORBIDDEN: [&str; 18] = [
    "import",
    "from",
    "def",
    "class",
    "while",
    "lambda",
    "exec",
    "eval",
    "open",
    "global",
    "nonlocal",
    "with",
    "try",
    "raise",
    "yield",
    "return",
    "del",
    "__import__",
];

struct Parser<'a> {
    toks: &'a [Token],
    at: usize,
    nesting: usize,
}

fn err<T>(t: &Token, msg: impl Into<String>) -> Result<T, LangError> {
    Err(LangError::new(t.line, t.col, msg))
}

impl Parser<'_> {
    fn peek(&self) -> &Token {
        &self.toks[self.at.min(self.toks.len() - 1)]
    }
    fn next(&mut self) -> Token {
        let t = self.peek().clone();
        self.at += 1;
        t
    }
    fn is_op(&self, op: &str) -> bool {
        matches!(&self.peek().tok, Tok::Op(o) if *o == op)
    }
    fn is_name(&self, name: &str) -> bool {
        matches!(&self.peek().tok, Tok::Name(n) if n == name)
    }
    fn expect_op(&mut self, op: &str) -> Result<Token, LangError> {
        if self.is_op(op) {
            Ok(self.next())
        } else {
            let t = self.peek().clone();
            err(&t, format!("expected `{op}`, found {}", describe(&t.tok)))
        }
    }
    fn pos(&self) -> Pos {
        Pos {
            line: self.peek().line,
            col: self.peek().col,
        }
    }

    fn block(&mut self) -> Result<Vec<Stmt>, LangError> {
        self.expect_op(":")?;
        if !matches!(self.peek().tok, Tok::Newline) {
            // `if x: f()` on one line.
            return Ok(vec![self.simple()?]);
        }
        self.next();
        if !matches!(self.peek().tok, Tok::Indent) {
            let t = self.peek().clone();
            return err(&t, "expected an indented block");
        }
        self.next();
        self.nesting += 1;
        if self.nesting > MAX_NESTING {
            let t = self.peek().clone();
            return err(&t, "blocks nested too deeply");
        }
        let mut body = Vec::new();
        while !matches!(self.peek().tok, Tok::Dedent | Tok::End) {
            body.push(self.statement()?);
        }
        if matches!(self.peek().tok, Tok::Dedent) {
            self.next();
        }
        self.nesting -= 1;
        Ok(body)
    }

    fn statement(&mut self) -> Result<Stmt, LangError> {
        let t = self.peek().clone();
        if let Tok::Name(n) = &t.tok {
            if FORBIDDEN.contains(&n.as_str()) {
                return err(&t, format!("`{n}` is not allowed in robot programs"));
            }
            let pos = self.pos();
            if n == "for" {
                self.next();
                let mut names = vec![self.name()?];
                while self.is_op(",") {
                    self.next();
                    names.push(self.name()?);
                }
                if !self.is_name("in") {
                    let t = self.peek().clone();
                    return err(&t, "expected `in`");
                }
                self.next();
                let iter = self.expr()?;
                let body = self.block()?;
                return Ok(Stmt::For(names, iter, body, pos));
            }
            if n == "if" {
                self.next();
                let mut arms = vec![(self.expr()?, self.block()?)];
                let mut otherwise = Vec::new();
                loop {
                    if self.is_name("elif") {
                        self.next();
                        arms.push((self.expr()?, self.block()?));
                    } else if self.is_name("else") {
                        self.next();
                        otherwise = self.block()?;
                        break;
                    } else {
                        break;
                    }
                }
                return Ok(Stmt::If(arms, otherwise, pos));
            }
        }
        self.simple()
    }

    fn name(&mut self) -> Result<String, LangError> {
        let t = self.next();
        match t.tok.clone() {
            Tok::Name(n) => Ok(n),
            other => err(&t, format!("expected a name, found {}", describe(&other))),
        }
    }

    fn simple(&mut self) -> Result<Stmt, LangError> {
        let pos = self.pos();
        if self.is_name("pass") {
            self.next();
            self.end_line()?;
            return Ok(Stmt::Pass);
        }
        let first = self.expr()?;
        // Tuple targets: `a, b = ...`
        let mut targets = vec![first];
        while self.is_op(",") {
            self.next();
            targets.push(self.expr()?);
        }
        for op in ["=", "+=", "-=", "*=", "/="] {
            if self.is_op(op) {
                let t = self.next();
                let value = self.tuple_or_expr()?;
                let target = match (targets.len(), &targets[0]) {
                    (1, Expr::Name(n, _)) => Target::Name(n.clone()),
                    (1, Expr::Index(base, index, _)) => match base.as_ref() {
                        Expr::Name(n, _) => Target::Index(n.clone(), (**index).clone()),
                        _ => return err(&t, "only `name[index] = ...` can be assigned to"),
                    },
                    (_, _) if op == "=" && targets.iter().all(|e| matches!(e, Expr::Name(..))) => {
                        Target::Names(
                            targets
                                .iter()
                                .map(|e| {
                                    if let Expr::Name(n, _) = e {
                                        n.clone()
                                    } else {
                                        String::new()
                                    }
                                })
                                .collect(),
                        )
                    }
                    _ => return err(&t, "cannot assign to this"),
                };
                self.end_line()?;
                let kind = match op {
                    "+=" => "+",
                    "-=" => "-",
                    "*=" => "*",
                    "/=" => "/",
                    _ => "",
                };
                return Ok(Stmt::Assign(target, kind, value, pos));
            }
        }
        if targets.len() > 1 {
            let t = self.peek().clone();
            return err(&t, "expected `=` after a list of names");
        }
        self.end_line()?;
        Ok(Stmt::Expr(targets.remove(0), pos))
    }

    fn tuple_or_expr(&mut self) -> Result<Expr, LangError> {
        let first = self.expr()?;
        if !self.is_op(",") {
            return Ok(first);
        }
        let mut items = vec![first];
        while self.is_op(",") {
            self.next();
            if matches!(self.peek().tok, Tok::Newline | Tok::End) {
                break;
            }
            items.push(self.expr()?);
        }
        Ok(Expr::Tuple(items))
    }

    fn end_line(&mut self) -> Result<(), LangError> {
        match self.peek().tok {
            Tok::Newline => {
                self.next();
                Ok(())
            }
            Tok::End | Tok::Dedent => Ok(()),
            _ => {
                let t = self.peek().clone();
                err(
                    &t,
                    format!("unexpected {} at the end of a statement", describe(&t.tok)),
                )
            }
        }
    }

    fn expr(&mut self) -> Result<Expr, LangError> {
        self.nesting += 1;
        if self.nesting > MAX_NESTING {
            let t = self.peek().clone();
            return err(&t, "expression nested too deeply");
        }
        let e = self.or();
        self.nesting -= 1;
        e
    }

    fn or(&mut self) -> Result<Expr, LangError> {
        let mut left = self.and()?;
        while self.is_name("or") {
            let pos = self.pos();
            self.next();
            left = Expr::Binary("or", Box::new(left), Box::new(self.and()?), pos);
        }
        Ok(left)
    }

    fn and(&mut self) -> Result<Expr, LangError> {
        let mut left = self.not()?;
        while self.is_name("and") {
            let pos = self.pos();
            self.next();
            left = Expr::Binary("and", Box::new(left), Box::new(self.not()?), pos);
        }
        Ok(left)
    }

    fn not(&mut self) -> Result<Expr, LangError> {
        if self.is_name("not") {
            let pos = self.pos();
            self.next();
            return Ok(Expr::Unary("not", Box::new(self.not()?), pos));
        }
        self.comparison()
    }

    fn comparison(&mut self) -> Result<Expr, LangError> {
        let left = self.sum()?;
        for op in ["==", "!=", "<=", ">=", "<", ">"] {
            if self.is_op(op) {
                let pos = self.pos();
                self.next();
                return Ok(Expr::Binary(op, Box::new(left), Box::new(self.sum()?), pos));
            }
        }
        if self.is_name("in") {
            let pos = self.pos();
            self.next();
            return Ok(Expr::Binary(
                "in",
                Box::new(left),
                Box::new(self.sum()?),
                pos,
            ));
        }
        Ok(left)
    }

    fn sum(&mut self) -> Result<Expr, LangError> {
        let mut left = self.term()?;
        loop {
            let op = if self.is_op("+") {
                "+"
            } else if self.is_op("-") {
                "-"
            } else {
                break;
            };
            let pos = self.pos();
            self.next();
            left = Expr::Binary(op, Box::new(left), Box::new(self.term()?), pos);
        }
        Ok(left)
    }

    fn term(&mut self) -> Result<Expr, LangError> {
        let mut left = self.unary()?;
        loop {
            let op = ["*", "/", "//", "%"].into_iter().find(|op| self.is_op(op));
            let Some(op) = op else { break };
            let pos = self.pos();
            self.next();
            left = Expr::Binary(op, Box::new(left), Box::new(self.unary()?), pos);
        }
        Ok(left)
    }

    fn unary(&mut self) -> Result<Expr, LangError> {
        if self.is_op("-") || self.is_op("+") {
            let pos = self.pos();
            let t = self.next();
            let inner = self.unary()?;
            return Ok(if matches!(t.tok, Tok::Op("-")) {
                Expr::Unary("-", Box::new(inner), pos)
            } else {
                inner
            });
        }
        self.power()
    }

    fn power(&mut self) -> Result<Expr, LangError> {
        let base = self.postfix()?;
        if self.is_op("**") {
            let pos = self.pos();
            self.next();
            return Ok(Expr::Binary(
                "**",
                Box::new(base),
                Box::new(self.unary()?),
                pos,
            ));
        }
        Ok(base)
    }

    fn postfix(&mut self) -> Result<Expr, LangError> {
        let mut e = self.atom()?;
        loop {
            if self.is_op("[") {
                let pos = self.pos();
                self.next();
                let index = self.expr()?;
                self.expect_op("]")?;
                e = Expr::Index(Box::new(e), Box::new(index), pos);
            } else if self.is_op(".") {
                let t = self.peek().clone();
                return err(
                    &t,
                    "attribute access (`.`) is not allowed; call the API functions directly",
                );
            } else if self.is_op("(") {
                let t = self.peek().clone();
                return err(&t, "only named API functions can be called");
            } else {
                return Ok(e);
            }
        }
    }

    fn atom(&mut self) -> Result<Expr, LangError> {
        let t = self.next();
        match t.tok.clone() {
            Tok::Int(v) => Ok(Expr::Int(v)),
            Tok::Float(v) => Ok(Expr::Float(v)),
            Tok::Str(s) => Ok(Expr::Str(s)),
            Tok::Name(n) => {
                let pos = Pos {
                    line: t.line,
                    col: t.col,
                };
                match n.as_str() {
                    "True" => return Ok(Expr::Bool(true)),
                    "False" => return Ok(Expr::Bool(false)),
                    "None" => return Ok(Expr::None),
                    _ => {}
                }
                if FORBIDDEN.contains(&n.as_str()) || n.starts_with("__") {
                    return err(&t, format!("`{n}` is not allowed in robot programs"));
                }
                if !self.is_op("(") {
                    return Ok(Expr::Name(n, pos));
                }
                self.next();
                let (mut args, mut kwargs) = (Vec::new(), Vec::new());
                while !self.is_op(")") {
                    let is_kw = matches!(&self.peek().tok, Tok::Name(_))
                        && matches!(
                            self.toks.get(self.at + 1).map(|t| &t.tok),
                            Some(Tok::Op("="))
                        );
                    if is_kw {
                        let key = self.name()?;
                        self.next();
                        kwargs.push((key, self.expr()?));
                    } else {
                        if !kwargs.is_empty() {
                            let t = self.peek().clone();
                            return err(&t, "a positional argument follows a keyword argument");
                        }
                        args.push(self.expr()?);
                    }
                    if !self.is_op(",") {
                        break;
                    }
                    self.next();
                }
                self.expect_op(")")?;
                Ok(Expr::Call {
                    name: n,
                    args,
                    kwargs,
                    pos,
                })
            }
            Tok::Op("[") => {
                let mut items = Vec::new();
                while !self.is_op("]") {
                    items.push(self.expr()?);
                    if !self.is_op(",") {
                        break;
                    }
                    self.next();
                }
                self.expect_op("]")?;
                Ok(Expr::List(items))
            }
            Tok::Op("(") => {
                if self.is_op(")") {
                    self.next();
                    return Ok(Expr::Tuple(Vec::new()));
                }
                let first = self.expr()?;
                if self.is_op(")") {
                    self.next();
                    return Ok(first);
                }
                let mut items = vec![first];
                while self.is_op(",") {
                    self.next();
                    if self.is_op(")") {
                        break;
                    }
                    items.push(self.expr()?);
                }
                self.expect_op(")")?;
                Ok(Expr::Tuple(items))
            }
            other => err(&t, format!("unexpected {}", describe(&other))),
        }
    }
}

fn describe(t: &Tok) -> String {
    match t {
        Tok::Name(n) => format!("`{n}`"),
        Tok::Int(v) => format!("`{v}`"),
        Tok::Float(v) => format!("`{v}`"),
        Tok::Str(_) => "a string".into(),
        Tok::Op(o) => format!("`{o}`"),
        Tok::Newline => "the end of the line".into(),
        Tok::Indent => "an indented block".into(),
        Tok::Dedent => "the end of a block".into(),
        Tok::End => "the end of the program".into(),
    }
}

/// Parses tokens into statements.
pub fn parse(toks: &[Token]) -> Result<Vec<Stmt>, LangError> {
    let mut p = Parser {
        toks,
        at: 0,
        nesting: 0,
    };
    let mut out = Vec::new();
    while !matches!(p.peek().tok, Tok::End) {
        if matches!(p.peek().tok, Tok::Newline) {
            p.next();
            continue;
        }
        if matches!(p.peek().tok, Tok::Indent) {
            let t = p.peek().clone();
            return err(&t, "unexpected indentation");
        }
        out.push(p.statement()?);
    }
    Ok(out)
}
