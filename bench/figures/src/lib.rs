//! Every measured figure the documents quote, made from bench/results: `just figures` rewrites
//! them, and a test fails when a document and its results disagree.
//!
//! A figure is written in place, inside an HTML comment pair that Markdown does not show:
//!
//! ```text
//! deixis records <!--f peers.json:loads.small.sinks.deixis.zero_loss_msgs_per_s | ,0-->700,000<!--/f--> small events/s
//! ```
//!
//! The comment holds an expression and a format. The expression is a results file and a dotted
//! path into its JSON (`file:a.b.0."key with spaces"`), a number, a function of one of those
//! (`median`, `min`, `max`, `sum`, `len` over a list), or two or more of those joined by
//! `+ - * /`, taken left to right. The format is `.N` (N decimals), `,N` (N decimals with
//! thousands separators), `%N` (a hundred times the value, N decimals) or `sN` (N significant
//! figures, with separators). The text between the comments is whatever the expression gives;
//! nothing else in a document is touched. A document may name a prefix once,
//! `<!-- figures: let S = peers.json:loads.small.sinks -->`, and its figures below use it as
//! `$S.deixis.zero_loss_msgs_per_s` (a name for a whole file, `let K = panda.json:`, as
//! `$K.ik.targets`). A sources block:
//!
//! ```text
//! <!-- figures: sources begin -->
//! <!-- figures: sources end -->
//! ```
//!
//! which is filled with one row per results file the document cites: how many of its figures
//! come from it and the command that made it (the file's `command`; a results file without one
//! is refused, as is a path that is not there or a value that is not a number).

use std::collections::BTreeMap;
use std::fmt::{self, Write as _};
use std::path::{Path, PathBuf};

use serde_json::Value;

const OPEN: &str = "<!--f ";
const OPEN_END: &str = "-->";
const CLOSE: &str = "<!--/f-->";
const LET: &str = "<!-- figures: let ";
const SOURCES_BEGIN: &str = "<!-- figures: sources begin -->";
const SOURCES_END: &str = "<!-- figures: sources end -->";

/// The documents whose figures come from bench/results, relative to the repository.
pub const DOCUMENTS: &[&str] = &[
    "README.md",
    "bench/README.md",
    "ARCHITECTURE.md",
    "RELIABILITY.md",
    "SECURITY.md",
];

/// Why a document's figures could not be made: the document, its line, what.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FigureError {
    /// The document, relative to the repository.
    pub document: String,
    /// Its line, from 1, where the figure or block starts.
    pub line: usize,
    /// What is wrong.
    pub what: String,
}

impl fmt::Display for FigureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}: {}", self.document, self.line, self.what)
    }
}

impl std::error::Error for FigureError {}

/// Where results files are read from: bench/results, each file parsed once.
pub struct Results {
    dir: PathBuf,
    files: BTreeMap<String, Result<Value, String>>,
    /// The Justfile's recipes, when known: a `just NAME` command must name one of them.
    recipes: Option<Vec<String>>,
}

impl Results {
    /// Results read from `dir`, each file when a figure first cites it.
    #[must_use]
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
            files: BTreeMap::new(),
            recipes: None,
        }
    }

    /// The same, with `just NAME` commands checked against the recipes of `justfile` (its
    /// text).
    #[must_use]
    pub fn with_justfile(dir: &Path, justfile: &str) -> Self {
        let recipes = justfile
            .lines()
            .filter(|l| l.starts_with(|c: char| c.is_ascii_lowercase()))
            .filter_map(|l| l.split_once(':').map(|(head, _)| head))
            .filter(|head| {
                !head.contains(":=") && !head.starts_with("set ") && !head.starts_with("export ")
            })
            .filter_map(|head| head.split_whitespace().next())
            .map(str::to_string)
            .collect();
        Self {
            recipes: Some(recipes),
            ..Self::new(dir)
        }
    }

    fn file(&mut self, name: &str) -> Result<&Value, String> {
        if name.is_empty()
            || name.contains(['/', '\\'])
            || name.starts_with('.')
            || Path::new(name).extension().and_then(|e| e.to_str()) != Some("json")
        {
            return Err(format!(
                "`{name}` is not a results file name (a .json file in bench/results, no folders)"
            ));
        }
        let dir = &self.dir;
        self.files
            .entry(name.to_string())
            .or_insert_with(|| {
                let path = dir.join(name);
                let text = std::fs::read_to_string(&path)
                    .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
                serde_json::from_str(&text).map_err(|e| format!("{name} is not JSON: {e}"))
            })
            .as_ref()
            .map_err(Clone::clone)
    }

    fn command(&mut self, name: &str) -> Result<String, String> {
        let command = self.file(name)?.get("command").cloned();
        match command {
            Some(Value::String(c)) if !c.trim().is_empty() => {
                if let (Some(recipe), Some(recipes)) = (
                    c.strip_prefix("just ")
                        .and_then(|r| r.split_whitespace().next()),
                    &self.recipes,
                ) {
                    if !recipes.iter().any(|r| r == recipe) {
                        return Err(format!(
                            "{name} says it was made by `just {recipe}`, which the Justfile has no recipe for"
                        ));
                    }
                }
                Ok(c)
            }
            _ => Err(format!(
                "{name} has no `command`: a figure must say the command that made it"
            )),
        }
    }
}

/// `text` with every figure made again from `results`, and its sources block filled.
///
/// # Errors
/// The first figure that cannot be made, with the document's name and line.
pub fn render(document: &str, text: &str, results: &mut Results) -> Result<String, FigureError> {
    let mut out = String::with_capacity(text.len());
    let mut cited: BTreeMap<String, usize> = BTreeMap::new();
    let mut rest = text;
    let mut consumed = 0usize;
    let err = |at: usize, what: String| FigureError {
        document: document.to_string(),
        line: text[..at].matches('\n').count() + 1,
        what,
    };
    let mut names: BTreeMap<String, String> = BTreeMap::new();
    loop {
        let next_let = rest.find(LET);
        let Some(start) = rest.find(OPEN) else {
            break;
        };
        if let Some(l) = next_let.filter(|l| *l < start) {
            let body = &rest[l + LET.len()..];
            let end = body
                .find(OPEN_END)
                .ok_or_else(|| err(consumed + l, format!("`{LET}` has no `-->`")))?;
            let (name, value) = body[..end].split_once(" = ").ok_or_else(|| {
                err(
                    consumed + l,
                    format!(
                        "`{}` is not `{LET}NAME = FILE:PATH -->`",
                        body[..end].trim()
                    ),
                )
            })?;
            let name = name.trim();
            if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(err(
                    consumed + l,
                    format!("`{name}` is not a name (letters, digits, _)"),
                ));
            }
            names.insert(name.to_string(), value.trim().to_string());
            let used = l + LET.len() + end + OPEN_END.len();
            out.push_str(&rest[..used]);
            rest = &rest[used..];
            consumed += used;
            continue;
        }
        let at = consumed + start;
        out.push_str(&rest[..start]);
        let after_open = &rest[start + OPEN.len()..];
        let Some(spec_end) = after_open.find(OPEN_END) else {
            return Err(err(at, "a figure's `<!--f` has no `-->`".into()));
        };
        let spec = &after_open[..spec_end];
        let body = &after_open[spec_end + OPEN_END.len()..];
        let Some(close) = body.find(CLOSE) else {
            return Err(err(at, format!("the figure `{spec}` has no `{CLOSE}`")));
        };
        let old = &body[..close];
        if old.contains('\n') || spec.contains('\n') || old.contains("<!--") {
            return Err(err(
                at,
                format!("the figure `{spec}` does not close on its own line"),
            ));
        }
        let (value, files) = figure(spec, &names, results).map_err(|w| err(at, w))?;
        for f in files {
            *cited.entry(f).or_default() += 1;
        }
        out.push_str(OPEN);
        out.push_str(spec);
        out.push_str(OPEN_END);
        out.push_str(&value);
        out.push_str(CLOSE);
        let used = start + OPEN.len() + spec_end + OPEN_END.len() + close + CLOSE.len();
        rest = &rest[used..];
        consumed += used;
    }
    out.push_str(rest);
    fill_sources(document, &out, &cited, results)
}

fn fill_sources(
    document: &str,
    text: &str,
    cited: &BTreeMap<String, usize>,
    results: &mut Results,
) -> Result<String, FigureError> {
    let Some(begin) = text.find(SOURCES_BEGIN) else {
        return Ok(text.to_string());
    };
    let line = text[..begin].matches('\n').count() + 1;
    let err = |what: String| FigureError {
        document: document.to_string(),
        line,
        what,
    };
    let from = begin + SOURCES_BEGIN.len();
    let Some(end) = text[from..].find(SOURCES_END) else {
        return Err(err(format!("`{SOURCES_BEGIN}` has no `{SOURCES_END}`")));
    };
    let link = match Path::new(document).parent().and_then(Path::to_str) {
        Some("") => "bench/results/",
        Some("bench") => "results/",
        _ => {
            return Err(err(format!(
                "{document} is not where a sources block can link from"
            )))
        }
    };
    let mut table =
        String::from("\n| results file | figures here | made by |\n| --- | ---: | --- |\n");
    for (file, count) in cited {
        let command = results.command(file).map_err(err)?;
        // Writing into a String cannot fail.
        let _ = writeln!(
            table,
            "| [{file}]({link}{file}) | {count} | `{}` |",
            command.replace('|', "\\|").replace('`', "'")
        );
    }
    Ok(format!("{}{table}{}", &text[..from], &text[from + end..]))
}

/// One figure's text and the results files it read.
fn figure(
    spec: &str,
    names: &BTreeMap<String, String>,
    results: &mut Results,
) -> Result<(String, Vec<String>), String> {
    let (expr, format) = spec
        .rsplit_once(" | ")
        .ok_or_else(|| format!("the figure `{spec}` has no ` | FORMAT`"))?;
    let format = Format::parse(format.trim())?;
    let mut files = Vec::new();
    let value = evaluate(expr.trim(), names, results, &mut files)?;
    if !value.is_finite() {
        return Err(format!("`{expr}` is {value}, not a figure"));
    }
    Ok((format.apply(value), files))
}

fn evaluate(
    expr: &str,
    names: &BTreeMap<String, String>,
    results: &mut Results,
    files: &mut Vec<String>,
) -> Result<f64, String> {
    let tokens = split_terms(expr)?
        .into_iter()
        .map(|t| expand(&t, names))
        .collect::<Result<Vec<_>, _>>()?;
    let mut value = term(&tokens[0], results, files)?;
    for pair in tokens[1..].chunks(2) {
        let [op, operand] = pair else {
            return Err(format!("`{expr}` ends with an operator"));
        };
        let b = term(operand, results, files)?;
        value = match op.as_str() {
            "+" => value + b,
            "-" => value - b,
            "*" => value * b,
            "/" if b == 0.0 => return Err(format!("`{expr}` divides by zero")),
            "/" => value / b,
            other => return Err(format!("`{other}` in `{expr}` is not + - * /")),
        };
    }
    Ok(value)
}

/// A term with its `$NAME` (at its start or inside a function's parentheses) replaced by what
/// the document's `let` gave it.
fn expand(token: &str, names: &BTreeMap<String, String>) -> Result<String, String> {
    let Some(dollar) = token.find('$') else {
        return Ok(token.to_string());
    };
    let after = &token[dollar + 1..];
    let end = after
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(after.len());
    let name = &after[..end];
    let value = names
        .get(name)
        .ok_or_else(|| format!("`${name}` has no `{LET}{name} = ... -->` above it"))?;
    // A name for a whole file (`panda.json:`) takes its path after a dot: `$K.ik.targets`.
    let tail = &after[end..];
    let tail = if value.ends_with(':') {
        tail.strip_prefix('.').unwrap_or(tail)
    } else {
        tail
    };
    Ok(format!("{}{value}{tail}", &token[..dollar]))
}

/// The expression's terms and operators, split on spaces outside quotes.
fn split_terms(expr: &str) -> Result<Vec<String>, String> {
    let mut tokens = Vec::new();
    let mut current = String::new();
    let mut quoted = false;
    for c in expr.chars() {
        match c {
            '"' => {
                quoted = !quoted;
                current.push(c);
            }
            ' ' if !quoted => {
                if !current.is_empty() {
                    tokens.push(std::mem::take(&mut current));
                }
            }
            _ => current.push(c),
        }
    }
    if quoted {
        return Err(format!("`{expr}` has an unclosed quote"));
    }
    if !current.is_empty() {
        tokens.push(current);
    }
    if tokens.is_empty() {
        return Err("a figure with no expression".into());
    }
    Ok(tokens)
}

fn term(token: &str, results: &mut Results, files: &mut Vec<String>) -> Result<f64, String> {
    if let Ok(n) = token.parse::<f64>() {
        return Ok(n);
    }
    for (name, reduce) in REDUCERS {
        if let Some(inner) = token
            .strip_prefix(name)
            .and_then(|t| t.strip_prefix('('))
            .and_then(|t| t.strip_suffix(')'))
        {
            let value = lookup(inner, results, files)?;
            let Value::Array(items) = value else {
                return Err(format!("{name}({inner}): not a list"));
            };
            let numbers: Vec<f64> = items
                .iter()
                .map(|v| {
                    v.as_f64()
                        .ok_or_else(|| format!("{inner} holds {v}, not a number"))
                })
                .collect::<Result<_, _>>()?;
            if numbers.is_empty() {
                return Err(format!("{name}({inner}): the list is empty"));
            }
            return Ok(reduce(&numbers));
        }
    }
    match lookup(token, results, files)? {
        Value::Number(n) => n.as_f64().ok_or_else(|| format!("{token} is not a number")),
        other => Err(format!("{token} is {other}, not a number")),
    }
}

type Reducer = fn(&[f64]) -> f64;

const REDUCERS: &[(&str, Reducer)] = &[
    ("median", median),
    ("min", |v| v.iter().copied().fold(f64::INFINITY, f64::min)),
    ("max", |v| {
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }),
    ("sum", |v| v.iter().sum()),
    // A list's length is a count well within f64's exact integers.
    #[allow(clippy::cast_precision_loss)]
    ("len", |v| v.len() as f64),
];

fn median(v: &[f64]) -> f64 {
    let mut sorted = v.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mid = sorted.len() / 2;
    if sorted.len() % 2 == 1 {
        sorted[mid]
    } else {
        f64::midpoint(sorted[mid - 1], sorted[mid])
    }
}

fn lookup(
    reference: &str,
    results: &mut Results,
    files: &mut Vec<String>,
) -> Result<Value, String> {
    let (file, path) = reference
        .split_once(':')
        .ok_or_else(|| format!("`{reference}` is not FILE:PATH"))?;
    // The file must say how it was made before any of its figures is used.
    results.command(file)?;
    let mut value = results.file(file)?;
    let mut walked = String::new();
    for segment in path_segments(path)? {
        let next = match value {
            Value::Object(map) => map.get(&segment),
            Value::Array(items) => segment.parse::<usize>().ok().and_then(|i| items.get(i)),
            _ => None,
        };
        let Some(next) = next else {
            let at = if walked.is_empty() {
                "its top"
            } else {
                &walked
            };
            return Err(format!("{file} has no `{segment}` at {at}"));
        };
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(&segment);
        value = next;
    }
    if !files.iter().any(|f| f == file) {
        files.push(file.to_string());
    }
    Ok(value.clone())
}

fn path_segments(path: &str) -> Result<Vec<String>, String> {
    let mut segments = Vec::new();
    let mut current = String::new();
    let mut quoted = false;
    for c in path.chars() {
        match c {
            '"' => quoted = !quoted,
            '.' if !quoted => segments.push(std::mem::take(&mut current)),
            _ => current.push(c),
        }
    }
    segments.push(current);
    if quoted || segments.iter().any(String::is_empty) {
        return Err(format!("`{path}` is not a dotted path"));
    }
    Ok(segments)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Fixed { decimals: usize, separators: bool },
    Percent { decimals: usize },
    Significant { digits: u32 },
}

impl Format {
    fn parse(spec: &str) -> Result<Self, String> {
        let bad = || format!("`{spec}` is not a format (.N, ,N, %N or sN)");
        let mut chars = spec.chars();
        let kind = chars.next().ok_or_else(bad)?;
        let n: usize = chars.as_str().parse().map_err(|_| bad())?;
        if n > 9 {
            return Err(bad());
        }
        match kind {
            '.' => Ok(Self::Fixed {
                decimals: n,
                separators: false,
            }),
            ',' => Ok(Self::Fixed {
                decimals: n,
                separators: true,
            }),
            '%' => Ok(Self::Percent { decimals: n }),
            's' if n > 0 => Ok(Self::Significant {
                digits: u32::try_from(n).map_err(|_| bad())?,
            }),
            _ => Err(bad()),
        }
    }

    fn apply(self, value: f64) -> String {
        match self {
            Self::Fixed {
                decimals,
                separators,
            } => {
                let text = format!("{value:.decimals$}");
                if separators {
                    thousands(&text)
                } else {
                    text
                }
            }
            Self::Percent { decimals } => format!("{:.decimals$}", value * 100.0),
            Self::Significant { digits } => {
                if value == 0.0 {
                    return "0".into();
                }
                // The exponent of a finite non-zero f64 lies within ±400.
                #[allow(clippy::cast_possible_truncation)]
                let magnitude = value.abs().log10().floor() as i32;
                let digits = i32::try_from(digits).unwrap_or(1);
                let decimals = usize::try_from(digits - 1 - magnitude).unwrap_or(0);
                let scale = 10f64.powi(magnitude + 1 - digits);
                let rounded = if decimals == 0 {
                    (value / scale).round() * scale
                } else {
                    value
                };
                thousands(&format!("{rounded:.decimals$}"))
            }
        }
    }
}

/// `1234567.5` as `1,234,567.5`.
fn thousands(text: &str) -> String {
    let (sign, digits) = text
        .strip_prefix('-')
        .map_or(("", text), |rest| ("-", rest));
    let (whole, fraction) = digits
        .split_once('.')
        .map_or((digits, None), |(w, f)| (w, Some(f)));
    let mut grouped = String::new();
    for (i, c) in whole.chars().enumerate() {
        if i > 0 && (whole.len() - i) % 3 == 0 {
            grouped.push(',');
        }
        grouped.push(c);
    }
    match fraction {
        Some(f) => format!("{sign}{grouped}.{f}"),
        None => format!("{sign}{grouped}"),
    }
}

/// Make every document's figures again; with `check`, change nothing and name the documents
/// whose figures are not their results'.
///
/// # Errors
/// A figure that cannot be made, a document that cannot be read or written, or (with `check`)
/// the documents that are stale.
pub fn run(root: &Path, check: bool) -> Result<Vec<String>, String> {
    let justfile = std::fs::read_to_string(root.join("Justfile"))
        .map_err(|e| format!("cannot read the Justfile: {e}"))?;
    let mut results = Results::with_justfile(&root.join("bench/results"), &justfile);
    let mut changed = Vec::new();
    for document in DOCUMENTS {
        let path = root.join(document);
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        let made = render(document, &text, &mut results).map_err(|e| e.to_string())?;
        if made != text {
            changed.push((*document).to_string());
            if !check {
                std::fs::write(&path, made)
                    .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            }
        }
    }
    if check && !changed.is_empty() {
        return Err(format!(
            "figures differ from bench/results in {}: run `just figures`",
            changed.join(", ")
        ));
    }
    Ok(changed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn results(files: &[(&str, &str)]) -> (tempfile::TempDir, Results) {
        let dir = tempfile::tempdir().unwrap();
        for (name, text) in files {
            std::fs::write(dir.path().join(name), text).unwrap();
        }
        let r = Results::new(dir.path());
        (dir, r)
    }

    const PEERS: &str = r#"{"command": "just bench-peers", "loads": {"small": {"rate": 700000.0, "by_round": [5, 1, 3, 9], "x y": {"a": 2}}}, "base": 10000}"#;

    #[test]
    fn a_figure_is_made_from_its_results_and_nothing_else_changes() {
        let (_d, mut r) = results(&[("peers.json", PEERS)]);
        let doc = "deixis records <!--f peers.json:loads.small.rate | ,0-->1<!--/f--> events/s, \
                   <!--f peers.json:loads.small.rate / peers.json:base | .1-->old<!--/f--> times.\n";
        let made = render("README.md", doc, &mut r).unwrap();
        assert_eq!(
            made,
            "deixis records <!--f peers.json:loads.small.rate | ,0-->700,000<!--/f--> events/s, \
             <!--f peers.json:loads.small.rate / peers.json:base | .1-->70.0<!--/f--> times.\n"
        );
        // Made again, it is what it was: the documents are a fixed point of the script.
        assert_eq!(render("README.md", &made, &mut r).unwrap(), made);
    }

    #[test]
    fn lists_quoted_keys_and_formats() {
        let (_d, mut r) = results(&[("peers.json", PEERS)]);
        let names = BTreeMap::from([
            ("S".to_string(), "peers.json:loads.small".to_string()),
            ("P".to_string(), "peers.json:".to_string()),
        ]);
        let mut one = |spec: &str| figure(spec, &names, &mut r).map(|(v, _)| v);
        assert_eq!(
            one("median(peers.json:loads.small.by_round) | .1").unwrap(),
            "4.0"
        );
        assert_eq!(
            one("max(peers.json:loads.small.by_round) | .0").unwrap(),
            "9"
        );
        assert_eq!(
            one("len(peers.json:loads.small.by_round) | .0").unwrap(),
            "4"
        );
        assert_eq!(one("peers.json:loads.small.by_round.3 | .0").unwrap(), "9");
        assert_eq!(
            one(r#"peers.json:loads.small."x y".a | .2"#).unwrap(),
            "2.00"
        );
        assert_eq!(one("peers.json:base / 40000 | %1").unwrap(), "25.0");
        assert_eq!(one("123456.7 | s3").unwrap(), "123,000");
        assert_eq!(one("0.0012345 | s2").unwrap(), "0.0012");
        assert_eq!(one("-1234567.25 | ,2").unwrap(), "-1,234,567.25");
        assert_eq!(one("median($S.by_round) * 2 | .0").unwrap(), "8");
        assert_eq!(one("$S.rate / 1000 | .0").unwrap(), "700");
        assert_eq!(one("$P.base | ,0").unwrap(), "10,000");
        assert!(one("$T.rate | .0").unwrap_err().contains("`$T` has no"));
    }

    #[test]
    fn a_figure_that_cannot_be_made_names_its_document_line_and_why() {
        let (_d, mut r) = results(&[
            ("peers.json", PEERS),
            ("bare.json", r#"{"rate": 3}"#),
            ("broken.json", "{not json"),
        ]);
        let cases = [
            (
                "peers.json:loads.big.rate | .0",
                "peers.json has no `big` at loads",
            ),
            ("bare.json:rate | .0", "bare.json has no `command`"),
            ("broken.json:rate | .0", "broken.json is not JSON"),
            ("gone.json:rate | .0", "cannot read"),
            ("../peers.json:rate | .0", "not a results file name"),
            ("peers.json:loads | .0", "not a number"),
            ("peers.json:base / 0 | .0", "divides by zero"),
            ("peers.json:base | e3", "not a format"),
            ("peers.json:base", "has no ` | FORMAT`"),
            ("peers.json:base + | .0", "ends with an operator"),
        ];
        for (spec, why) in cases {
            let doc = format!("a\nb <!--f {spec}-->1<!--/f-->\n");
            let e = render("bench/README.md", &doc, &mut r).unwrap_err();
            assert_eq!(
                (e.document.as_str(), e.line),
                ("bench/README.md", 2),
                "{spec}"
            );
            assert!(e.to_string().contains(why), "{spec}: {e}");
        }
        for doc in [
            "<!--f peers.json:base | .0-->1",
            "<!--f peers.json:base | .0-->1\n<!--/f-->",
            "<!-- figures: let S peers.json:base --> <!--f $S | .0-->1<!--/f-->",
            "<!-- figures: let S-1 = peers.json:base --> <!--f $S | .0-->1<!--/f-->",
        ] {
            assert!(render("README.md", doc, &mut r).is_err(), "{doc}");
        }
    }

    #[test]
    fn a_just_command_must_name_a_recipe() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("a.json"),
            r#"{"command": "just bench-a", "x": 1}"#,
        )
        .unwrap();
        std::fs::write(
            dir.path().join("b.json"),
            r#"{"command": "just bench-gone", "x": 1}"#,
        )
        .unwrap();
        let justfile = "set shell := [\"bash\"]\nexport X := \"1\"\n# a\nbench-a: setup\n    echo\nfuzz seconds=\"60\": setup\n";
        let mut r = Results::with_justfile(dir.path(), justfile);
        assert_eq!(
            figure("a.json:x | .0", &BTreeMap::new(), &mut r).unwrap().0,
            "1"
        );
        let e = figure("b.json:x | .0", &BTreeMap::new(), &mut r).unwrap_err();
        assert!(e.contains("no recipe for"), "{e}");
        assert_eq!(r.recipes.as_deref().unwrap(), ["bench-a", "fuzz"]);
    }

    #[test]
    fn the_sources_block_lists_each_cited_file_with_its_command() {
        let (_d, mut r) = results(&[
            ("peers.json", PEERS),
            (
                "study.json",
                r#"{"command": "just bench-study", "s": 91.5}"#,
            ),
        ]);
        let doc = "<!--f study.json:s | .1-->0<!--/f--> <!--f peers.json:base | .0-->0<!--/f--> \
                   <!--f study.json:s | .0-->0<!--/f-->\n\
                   <!-- figures: sources begin -->\nstale\n<!-- figures: sources end -->\n";
        let made = render("README.md", doc, &mut r).unwrap();
        assert!(
            made.contains(
                "| [peers.json](bench/results/peers.json) | 1 | `just bench-peers` |\n\
             | [study.json](bench/results/study.json) | 2 | `just bench-study` |\n"
            ),
            "{made}"
        );
        assert!(!made.contains("stale"));
    }
}
