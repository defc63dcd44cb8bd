//! The interpreter. Its only effects are calls to the host's allow-listed API; everything
//! else is arithmetic on values. Steps, list sizes and string sizes are limited, so a program
//! that loops forever or builds huge lists stops with an error naming where.

use std::collections::BTreeMap;

use super::parser::{Expr, Pos, Stmt, Target};
use super::LangError;

/// A value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// `None`.
    None,
    /// A boolean.
    Bool(bool),
    /// An integer.
    Int(i64),
    /// A float.
    Float(f64),
    /// A string.
    Str(String),
    /// A list.
    List(Vec<Value>),
    /// A tuple.
    Tuple(Vec<Value>),
    /// A 3D position or direction (what the perception API returns); arithmetic is
    /// element-wise, as with numpy arrays.
    Vec3([f64; 3]),
}

impl Value {
    /// The type's name, for errors.
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::None => "None",
            Self::Bool(_) => "bool",
            Self::Int(_) => "int",
            Self::Float(_) => "float",
            Self::Str(_) => "str",
            Self::List(_) => "list",
            Self::Tuple(_) => "tuple",
            Self::Vec3(_) => "position",
        }
    }

    /// A number as f64.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Self::Int(v) => Some(*v as f64),
            Self::Float(v) => Some(*v),
            Self::Bool(b) => Some(f64::from(u8::from(*b))),
            _ => None,
        }
    }

    /// A position: a `Vec3`, or a list or tuple of three numbers.
    pub fn as_vec3(&self) -> Option<[f64; 3]> {
        match self {
            Self::Vec3(v) => Some(*v),
            Self::List(items) | Self::Tuple(items) if items.len() == 3 => {
                let mut out = [0.0; 3];
                for (o, i) in out.iter_mut().zip(items) {
                    *o = i.as_f64()?;
                }
                Some(out)
            }
            _ => None,
        }
    }

    fn truthy(&self) -> bool {
        match self {
            Self::None => false,
            Self::Bool(b) => *b,
            Self::Int(v) => *v != 0,
            Self::Float(v) => *v != 0.0,
            Self::Str(s) => !s.is_empty(),
            Self::List(v) | Self::Tuple(v) => !v.is_empty(),
            Self::Vec3(_) => true,
        }
    }
}

/// How an API function may be called.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Signature {
    /// Fewest positional arguments.
    pub min_args: usize,
    /// Most positional arguments.
    pub max_args: usize,
    /// Keyword arguments it takes.
    pub keywords: Vec<&'static str>,
}

/// What a program may call.
pub trait Host {
    /// The signature of an allow-listed function; `None` for anything else.
    fn signature(&self, name: &str) -> Option<Signature>;
    /// Calls it. An `Err` stops the program with that reason.
    fn call(
        &mut self,
        name: &str,
        args: &[Value],
        kwargs: &[(String, Value)],
    ) -> Result<Value, String>;
}

/// Resource limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Statements and expressions evaluated, at most.
    pub max_steps: u64,
    /// Elements of any list, at most.
    pub max_list: usize,
    /// Characters of any string, at most.
    pub max_string: usize,
    /// API calls, at most.
    pub max_calls: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_steps: 100_000,
            max_list: 10_000,
            max_string: 10_000,
            max_calls: 200,
        }
    }
}

const BUILTINS: [(&str, usize, usize); 8] = [
    ("len", 1, 1),
    ("range", 1, 3),
    ("abs", 1, 1),
    ("min", 1, 16),
    ("max", 1, 16),
    ("round", 1, 2),
    ("float", 1, 1),
    ("int", 1, 1),
];

/// Checks a program before it runs: every called function exists and gets a possible number
/// of arguments and only keywords it knows. Nothing runs if this fails.
pub fn check(program: &[Stmt], host: &dyn Host) -> Result<(), LangError> {
    fn expr(e: &Expr, host: &dyn Host) -> Result<(), LangError> {
        match e {
            Expr::Call {
                name,
                args,
                kwargs,
                pos,
            } => {
                let (min, max, keywords) =
                    if let Some(&(_, min, max)) = BUILTINS.iter().find(|(n, ..)| n == name) {
                        (min, max, Vec::new())
                    } else if let Some(sig) = host.signature(name) {
                        (sig.min_args, sig.max_args, sig.keywords)
                    } else {
                        return Err(LangError::new(
                            pos.line,
                            pos.col,
                            format!("unknown function `{name}`"),
                        ));
                    };
                let given = args.len() + kwargs.len();
                if args.len() > max || given < min {
                    let range = if min == max {
                        min.to_string()
                    } else {
                        format!("{min} to {max}")
                    };
                    return Err(LangError::new(
                        pos.line,
                        pos.col,
                        format!("`{name}` takes {range} arguments, {given} given"),
                    ));
                }
                if let Some((k, _)) = kwargs.iter().find(|(k, _)| !keywords.contains(&k.as_str())) {
                    return Err(LangError::new(
                        pos.line,
                        pos.col,
                        format!("`{name}` has no argument `{k}`"),
                    ));
                }
                args.iter()
                    .chain(kwargs.iter().map(|(_, v)| v))
                    .try_for_each(|a| expr(a, host))
            }
            Expr::List(items) | Expr::Tuple(items) => items.iter().try_for_each(|a| expr(a, host)),
            Expr::Index(a, b, _) | Expr::Binary(_, a, b, _) => {
                expr(a, host).and_then(|()| expr(b, host))
            }
            Expr::Unary(_, a, _) => expr(a, host),
            _ => Ok(()),
        }
    }
    fn stmts(s: &[Stmt], host: &dyn Host) -> Result<(), LangError> {
        for st in s {
            match st {
                Stmt::Assign(target, _, value, _) => {
                    if let Target::Index(_, i) = target {
                        expr(i, host)?;
                    }
                    expr(value, host)?;
                }
                Stmt::Expr(e, _) => expr(e, host)?,
                Stmt::For(_, iter, body, _) => {
                    expr(iter, host)?;
                    stmts(body, host)?;
                }
                Stmt::If(arms, otherwise, _) => {
                    for (c, body) in arms {
                        expr(c, host)?;
                        stmts(body, host)?;
                    }
                    stmts(otherwise, host)?;
                }
                Stmt::Pass => {}
            }
        }
        Ok(())
    }
    stmts(program, host)
}

/// Runs a checked program.
pub struct Interpreter<'h> {
    host: &'h mut dyn Host,
    limits: Limits,
    vars: BTreeMap<String, Value>,
    steps: u64,
    calls: usize,
}

fn at(pos: Pos, msg: impl Into<String>) -> LangError {
    LangError::new(pos.line, pos.col, msg)
}

impl<'h> Interpreter<'h> {
    /// An interpreter over a host.
    pub fn new(host: &'h mut dyn Host, limits: Limits) -> Self {
        Self {
            host,
            limits,
            vars: BTreeMap::new(),
            steps: 0,
            calls: 0,
        }
    }

    /// Steps used so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// A variable's value after the run.
    pub fn var(&self, name: &str) -> Option<&Value> {
        self.vars.get(name)
    }

    fn step(&mut self, pos: Pos) -> Result<(), LangError> {
        self.steps += 1;
        if self.steps > self.limits.max_steps {
            return Err(at(
                pos,
                format!(
                    "the program ran more than {} steps (a loop that does not end?)",
                    self.limits.max_steps
                ),
            ));
        }
        Ok(())
    }

    /// Lists are charged whole: every element at every level counts against `max_list`
    /// (`b = [a] * 10000` with a list `a` of 10,000 is 10^8 cells, not 10,000), and lists
    /// nest at most [`MAX_NESTING`] deep (cloning and dropping recurse on small stacks).
    fn check_cells(&self, v: &Value, pos: Pos) -> Result<(), LangError> {
        let (cells, depth) = cells(v, 0, self.limits.max_list);
        if depth > MAX_NESTING {
            return Err(at(
                pos,
                format!("lists are nested more than {MAX_NESTING} deep"),
            ));
        }
        if cells > self.limits.max_list {
            return Err(at(
                pos,
                format!(
                    "a list of {cells} elements (nested lists counted whole) is more than the {} allowed",
                    self.limits.max_list
                ),
            ));
        }
        Ok(())
    }

    fn sized(&self, v: Value, pos: Pos) -> Result<Value, LangError> {
        self.check_cells(&v, pos)?;
        match &v {
            Value::Str(s) if s.len() > self.limits.max_string => Err(at(
                pos,
                format!(
                    "a string of {} characters is more than the {} allowed",
                    s.len(),
                    self.limits.max_string
                ),
            )),
            _ => Ok(v),
        }
    }

    /// Runs statements.
    pub fn run(&mut self, program: &[Stmt]) -> Result<(), LangError> {
        for st in program {
            self.stmt(st)?;
        }
        Ok(())
    }

    fn stmt(&mut self, st: &Stmt) -> Result<(), LangError> {
        match st {
            Stmt::Pass => Ok(()),
            Stmt::Expr(e, pos) => {
                self.step(*pos)?;
                self.eval(e).map(|_| ())
            }
            Stmt::Assign(target, op, value, pos) => {
                self.step(*pos)?;
                let v = self.eval(value)?;
                self.check_cells(&v, *pos)?;
                match target {
                    Target::Name(n) => {
                        let v = if op.is_empty() {
                            v
                        } else {
                            let old = self
                                .vars
                                .get(n)
                                .cloned()
                                .ok_or_else(|| at(*pos, format!("`{n}` is not defined")))?;
                            self.binary(op, old, v, *pos)?
                        };
                        self.vars.insert(n.clone(), v);
                    }
                    Target::Names(names) => {
                        let items = match v {
                            Value::List(i) | Value::Tuple(i) => i,
                            Value::Vec3(p) => p.iter().map(|x| Value::Float(*x)).collect(),
                            other => {
                                return Err(at(
                                    *pos,
                                    format!(
                                        "cannot unpack a {} into {} names",
                                        other.type_name(),
                                        names.len()
                                    ),
                                ))
                            }
                        };
                        if items.len() != names.len() {
                            return Err(at(
                                *pos,
                                format!(
                                    "cannot unpack {} values into {} names",
                                    items.len(),
                                    names.len()
                                ),
                            ));
                        }
                        for (n, v) in names.iter().zip(items) {
                            self.vars.insert(n.clone(), v);
                        }
                    }
                    Target::Index(n, index) => {
                        let i = self.eval(index)?;
                        let old = self
                            .vars
                            .get(n)
                            .cloned()
                            .ok_or_else(|| at(*pos, format!("`{n}` is not defined")))?;
                        let current = Self::index(&old, &i, *pos)?;
                        let new = if op.is_empty() {
                            v
                        } else {
                            self.binary(op, current, v, *pos)?
                        };
                        let k = Self::index_of(&old, &i, *pos)?;
                        let updated = match old {
                            Value::List(mut items) => {
                                items[k] = new;
                                Value::List(items)
                            }
                            Value::Vec3(mut p) => {
                                p[k] = new
                                    .as_f64()
                                    .ok_or_else(|| at(*pos, "a position holds numbers"))?;
                                Value::Vec3(p)
                            }
                            other => {
                                return Err(at(
                                    *pos,
                                    format!("a {} cannot be changed in place", other.type_name()),
                                ))
                            }
                        };
                        self.vars.insert(n.clone(), updated);
                    }
                }
                Ok(())
            }
            Stmt::For(names, iter, body, pos) => {
                self.step(*pos)?;
                let items = match self.eval(iter)? {
                    Value::List(i) | Value::Tuple(i) => i,
                    Value::Vec3(p) => p.iter().map(|x| Value::Float(*x)).collect(),
                    other => {
                        return Err(at(
                            *pos,
                            format!("cannot loop over a {}", other.type_name()),
                        ))
                    }
                };
                for item in items {
                    self.step(*pos)?;
                    if names.len() == 1 {
                        self.vars.insert(names[0].clone(), item);
                    } else {
                        let parts = match item {
                            Value::List(i) | Value::Tuple(i) if i.len() == names.len() => i,
                            _ => {
                                return Err(at(
                                    *pos,
                                    format!("each item must unpack into {} names", names.len()),
                                ))
                            }
                        };
                        for (n, v) in names.iter().zip(parts) {
                            self.vars.insert(n.clone(), v);
                        }
                    }
                    self.run(body)?;
                }
                Ok(())
            }
            Stmt::If(arms, otherwise, pos) => {
                self.step(*pos)?;
                for (cond, body) in arms {
                    if self.eval(cond)?.truthy() {
                        return self.run(body);
                    }
                }
                self.run(otherwise)
            }
        }
    }

    fn index_of(base: &Value, i: &Value, pos: Pos) -> Result<usize, LangError> {
        let len = match base {
            Value::List(v) | Value::Tuple(v) => v.len(),
            Value::Vec3(_) => 3,
            Value::Str(s) => s.chars().count(),
            other => {
                return Err(at(
                    pos,
                    format!("a {} cannot be indexed", other.type_name()),
                ))
            }
        };
        let Value::Int(k) = i else {
            return Err(at(
                pos,
                format!("an index must be an int, not a {}", i.type_name()),
            ));
        };
        let k = if *k < 0 { *k + len as i64 } else { *k };
        if k < 0 || k >= len as i64 {
            return Err(at(
                pos,
                format!("index {i:?} is out of range for length {len}"),
            ));
        }
        Ok(k as usize)
    }

    fn index(base: &Value, i: &Value, pos: Pos) -> Result<Value, LangError> {
        let k = Self::index_of(base, i, pos)?;
        Ok(match base {
            Value::List(v) | Value::Tuple(v) => v[k].clone(),
            Value::Vec3(p) => Value::Float(p[k]),
            Value::Str(s) => Value::Str(s.chars().nth(k).map(String::from).unwrap_or_default()),
            _ => Value::None,
        })
    }

    fn eval(&mut self, e: &Expr) -> Result<Value, LangError> {
        match e {
            Expr::Int(v) => Ok(Value::Int(*v)),
            Expr::Float(v) => Ok(Value::Float(*v)),
            Expr::Str(s) => Ok(Value::Str(s.clone())),
            Expr::Bool(b) => Ok(Value::Bool(*b)),
            Expr::None => Ok(Value::None),
            Expr::Name(n, pos) => self
                .vars
                .get(n)
                .cloned()
                .ok_or_else(|| at(*pos, format!("`{n}` is not defined"))),
            Expr::List(items) | Expr::Tuple(items) => {
                let mut out = Vec::with_capacity(items.len());
                for i in items {
                    out.push(self.eval(i)?);
                }
                Ok(if matches!(e, Expr::List(_)) {
                    Value::List(out)
                } else {
                    Value::Tuple(out)
                })
            }
            Expr::Index(base, index, pos) => {
                self.step(*pos)?;
                let b = self.eval(base)?;
                let i = self.eval(index)?;
                Self::index(&b, &i, *pos)
            }
            Expr::Unary(op, inner, pos) => {
                self.step(*pos)?;
                let v = self.eval(inner)?;
                match (*op, v) {
                    ("not", v) => Ok(Value::Bool(!v.truthy())),
                    ("-", Value::Int(i)) => i
                        .checked_neg()
                        .map(Value::Int)
                        .ok_or_else(|| at(*pos, "integer overflow")),
                    ("-", Value::Float(f)) => Ok(Value::Float(-f)),
                    ("-", Value::Vec3(p)) => Ok(Value::Vec3(p.map(|x| -x))),
                    (_, v) => Err(at(*pos, format!("cannot negate a {}", v.type_name()))),
                }
            }
            Expr::Binary(op, a, b, pos) => {
                self.step(*pos)?;
                if *op == "and" {
                    let l = self.eval(a)?;
                    return if l.truthy() { self.eval(b) } else { Ok(l) };
                }
                if *op == "or" {
                    let l = self.eval(a)?;
                    return if l.truthy() { Ok(l) } else { self.eval(b) };
                }
                let l = self.eval(a)?;
                let r = self.eval(b)?;
                self.binary(op, l, r, *pos)
            }
            Expr::Call {
                name,
                args,
                kwargs,
                pos,
            } => {
                self.step(*pos)?;
                let mut values = Vec::with_capacity(args.len());
                for a in args {
                    values.push(self.eval(a)?);
                }
                let mut kw = Vec::with_capacity(kwargs.len());
                for (k, v) in kwargs {
                    kw.push((k.clone(), self.eval(v)?));
                }
                if let Some(v) = self.builtin(name, &values, *pos)? {
                    return self.sized(v, *pos);
                }
                self.calls += 1;
                if self.calls > self.limits.max_calls {
                    return Err(at(
                        *pos,
                        format!("more than {} API calls", self.limits.max_calls),
                    ));
                }
                let v = self
                    .host
                    .call(name, &values, &kw)
                    .map_err(|reason| at(*pos, format!("{name}: {reason}")))?;
                self.sized(v, *pos)
            }
        }
    }

    fn builtin(
        &mut self,
        name: &str,
        args: &[Value],
        pos: Pos,
    ) -> Result<Option<Value>, LangError> {
        let num = |v: &Value| {
            v.as_f64().ok_or_else(|| {
                at(
                    pos,
                    format!("`{name}` needs numbers, not a {}", v.type_name()),
                )
            })
        };
        let int = |v: &Value| match v {
            Value::Int(i) => Ok(*i),
            other => Err(at(
                pos,
                format!("`{name}` needs ints, not a {}", other.type_name()),
            )),
        };
        Ok(Some(match name {
            "len" => Value::Int(match &args[0] {
                Value::List(v) | Value::Tuple(v) => v.len() as i64,
                Value::Str(s) => s.chars().count() as i64,
                Value::Vec3(_) => 3,
                other => return Err(at(pos, format!("a {} has no length", other.type_name()))),
            }),
            "range" => {
                let (start, stop, step) = match args.len() {
                    1 => (0, int(&args[0])?, 1),
                    2 => (int(&args[0])?, int(&args[1])?, 1),
                    _ => (int(&args[0])?, int(&args[1])?, int(&args[2])?),
                };
                if step == 0 {
                    return Err(at(pos, "range step must not be zero"));
                }
                let n = if (step > 0 && stop > start) || (step < 0 && stop < start) {
                    ((stop - start).abs() + step.abs() - 1) / step.abs()
                } else {
                    0
                };
                if n as u64 > self.limits.max_list as u64 {
                    return Err(at(
                        pos,
                        format!(
                            "range of {n} elements is more than the {} allowed",
                            self.limits.max_list
                        ),
                    ));
                }
                Value::List((0..n).map(|k| Value::Int(start + k * step)).collect())
            }
            "abs" => match &args[0] {
                Value::Int(i) => {
                    Value::Int(i.checked_abs().ok_or_else(|| at(pos, "integer overflow"))?)
                }
                v => Value::Float(num(v)?.abs()),
            },
            "min" | "max" => {
                let items: Vec<Value> = if args.len() == 1 {
                    match &args[0] {
                        Value::List(v) | Value::Tuple(v) => v.clone(),
                        Value::Vec3(p) => p.iter().map(|x| Value::Float(*x)).collect(),
                        other => {
                            return Err(at(pos, format!("`{name}` of a {}", other.type_name())))
                        }
                    }
                } else {
                    args.to_vec()
                };
                let mut best: Option<(f64, Value)> = None;
                for v in items {
                    let x = num(&v)?;
                    if best
                        .as_ref()
                        .is_none_or(|(b, _)| if name == "min" { x < *b } else { x > *b })
                    {
                        best = Some((x, v));
                    }
                }
                best.map(|(_, v)| v)
                    .ok_or_else(|| at(pos, format!("`{name}` of an empty list")))?
            }
            "round" => {
                let x = num(&args[0])?;
                match args.get(1) {
                    Some(d) => {
                        let p = 10_f64.powi(int(d)?.clamp(-15, 15) as i32);
                        Value::Float((x * p).round() / p)
                    }
                    None => Value::Int(x.round() as i64),
                }
            }
            "float" => Value::Float(num(&args[0])?),
            "int" => Value::Int(num(&args[0])?.trunc() as i64),
            _ => return Ok(None),
        }))
    }

    // Operands are taken by value: most arms build the result from them.
    #[allow(clippy::needless_pass_by_value)]
    fn binary(&self, op: &str, l: Value, r: Value, pos: Pos) -> Result<Value, LangError> {
        use Value::{Bool, Float, Int, List, Str, Tuple, Vec3};
        let type_error = |l: &Value, r: &Value| {
            at(
                pos,
                format!(
                    "cannot apply `{op}` to a {} and a {}",
                    l.type_name(),
                    r.type_name()
                ),
            )
        };
        match op {
            "==" => return Ok(Bool(equal(&l, &r))),
            "!=" => return Ok(Bool(!equal(&l, &r))),
            "in" => {
                return match &r {
                    List(v) | Tuple(v) => Ok(Bool(v.iter().any(|x| equal(x, &l)))),
                    Str(s) => match &l {
                        Str(needle) => Ok(Bool(s.contains(needle.as_str()))),
                        _ => Err(type_error(&l, &r)),
                    },
                    _ => Err(type_error(&l, &r)),
                };
            }
            "<" | "<=" | ">" | ">=" => {
                let (a, b) = match (&l, &r) {
                    (Str(a), Str(b)) => return Ok(Bool(compare(op, a.cmp(b)))),
                    _ => (
                        l.as_f64().ok_or_else(|| type_error(&l, &r))?,
                        r.as_f64().ok_or_else(|| type_error(&l, &r))?,
                    ),
                };
                return Ok(Bool(compare(
                    op,
                    a.partial_cmp(&b).unwrap_or(std::cmp::Ordering::Equal),
                )));
            }
            _ => {}
        }
        // Positions: element-wise with positions, 3-number lists and scalars.
        if matches!(l, Vec3(_)) || matches!(r, Vec3(_)) {
            let f = |a: f64, b: f64| -> Option<f64> {
                match op {
                    "+" => Some(a + b),
                    "-" => Some(a - b),
                    "*" => Some(a * b),
                    "/" if b != 0.0 => Some(a / b),
                    _ => None,
                }
            };
            let (lv, rv) = (
                l.as_vec3().map(Ok).or_else(|| l.as_f64().map(Err)),
                r.as_vec3().map(Ok).or_else(|| r.as_f64().map(Err)),
            );
            let (Some(lv), Some(rv)) = (lv, rv) else {
                return Err(type_error(&l, &r));
            };
            let mut out = [0.0; 3];
            for (k, o) in out.iter_mut().enumerate() {
                let a = match lv {
                    Ok(v) => v[k],
                    Err(s) => s,
                };
                let b = match rv {
                    Ok(v) => v[k],
                    Err(s) => s,
                };
                *o = f(a, b).ok_or_else(|| {
                    if op == "/" {
                        at(pos, "division by zero")
                    } else {
                        type_error(&l, &r)
                    }
                })?;
            }
            return Ok(Vec3(out));
        }
        match (op, &l, &r) {
            ("+", List(a), List(b)) => {
                return self.sized(List(a.iter().chain(b).cloned().collect()), pos)
            }
            ("+", Tuple(a), Tuple(b)) => {
                return self.sized(Tuple(a.iter().chain(b).cloned().collect()), pos)
            }
            ("+", Str(a), Str(b)) => return self.sized(Str(format!("{a}{b}")), pos),
            ("*", List(a), Int(n)) | ("*", Int(n), List(a)) => {
                let n = (*n).max(0) as usize;
                // Charged before anything is built: the cells of every copy, nested lists whole.
                let per_copy = a.iter().fold(a.len(), |sum, item| {
                    sum.saturating_add(cells(item, 1, self.limits.max_list).0)
                });
                if per_copy.saturating_mul(n) > self.limits.max_list {
                    return Err(at(
                        pos,
                        format!(
                            "a list of {} elements (nested lists counted whole) is more than the {} allowed",
                            per_copy.saturating_mul(n),
                            self.limits.max_list
                        ),
                    ));
                }
                return Ok(List(a.iter().cloned().cycle().take(a.len() * n).collect()));
            }
            ("*", Str(s), Int(n)) => {
                let n = (*n).max(0) as usize;
                if s.len().saturating_mul(n) > self.limits.max_string {
                    return Err(at(
                        pos,
                        format!(
                            "a string of {} characters is more than the {} allowed",
                            s.len().saturating_mul(n),
                            self.limits.max_string
                        ),
                    ));
                }
                return Ok(Str(s.repeat(n)));
            }
            _ => {}
        }
        if let (Int(a), Int(b)) = (&l, &r) {
            let (a, b) = (*a, *b);
            if b == 0 && matches!(op, "//" | "%" | "/") {
                return Err(at(pos, "division by zero"));
            }
            return match op {
                "+" => a.checked_add(b).map(Int),
                "-" => a.checked_sub(b).map(Int),
                "*" => a.checked_mul(b).map(Int),
                "//" => Some(Int(a.div_euclid(b))),
                "%" => Some(Int(a.rem_euclid(b))),
                "/" => Some(Float(a as f64 / b as f64)),
                "**" if (0..=64).contains(&b) => a.checked_pow(b as u32).map(Int),
                "**" => Some(Float((a as f64).powf(b as f64))),
                _ => None,
            }
            .ok_or_else(|| at(pos, "integer overflow"));
        }
        let (Some(a), Some(b)) = (l.as_f64(), r.as_f64()) else {
            return Err(type_error(&l, &r));
        };
        if matches!(op, "/" | "//" | "%") && b == 0.0 {
            return Err(at(pos, "division by zero"));
        }
        Ok(Float(match op {
            "+" => a + b,
            "-" => a - b,
            "*" => a * b,
            "/" => a / b,
            "//" => (a / b).floor(),
            "%" => a.rem_euclid(b),
            "**" => a.powf(b),
            _ => return Err(type_error(&l, &r)),
        }))
    }
}

fn compare(op: &str, o: std::cmp::Ordering) -> bool {
    use std::cmp::Ordering::{Equal, Greater, Less};
    matches!(
        (op, o),
        ("<", Less) | ("<=", Less | Equal) | (">", Greater) | (">=", Greater | Equal)
    )
}

fn equal(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::List(x) | Value::Tuple(x), Value::List(y) | Value::Tuple(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| equal(p, q))
        }
        _ => match (a.as_f64(), b.as_f64()) {
            (Some(x), Some(y)) => (x - y).abs() == 0.0,
            _ => a == b,
        },
    }
}

/// How deep lists may nest inside each other.
pub const MAX_NESTING: usize = 32;

/// Elements of `v` at every level of nesting, and how deep its lists nest; counting stops
/// once past `cap` (or past [`MAX_NESTING`] levels), so charging a huge value costs little.
fn cells(v: &Value, depth: usize, cap: usize) -> (usize, usize) {
    match v {
        Value::List(items) | Value::Tuple(items) => {
            let mut total = items.len();
            let mut deepest = depth + 1;
            for item in items {
                if total > cap || deepest > MAX_NESTING {
                    break;
                }
                let (n, d) = cells(item, depth + 1, cap);
                total = total.saturating_add(n);
                deepest = deepest.max(d);
            }
            (total, deepest)
        }
        _ => (0, depth),
    }
}
