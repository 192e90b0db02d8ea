//! Skill selection: the geometric-prior rules (the default), the paper's second VLM call, and
//! the names-only baseline, behind one [`SkillSelector`] trait.
//!
//! A rules file is TOML with `[[rule]]` tables, each a `name`, a condition `when` over the
//! cues, a `skill` and a `reason`. Rules are tested top to bottom and the first whose condition
//! holds fires; the trace records every rule tested, the cue values it read and its result.
//! rgmp ships `rules.toml` (about twenty rules, compiled in); `--rules FILE` replaces it.
//!
//! Conditions: comparisons `<  <=  >  >=  ==  !=` between a cue and a number, a quoted string
//! or `true`/`false`, combined with `and`, `or`, `not` and parentheses. A comparison with a cue
//! that has no value (e.g. `clearance_m` when the approach corridor is empty, metric cues when
//! the camera misses the table) is false. Unknown cues, type mismatches and syntax errors are
//! reported when the file is loaded, naming the rule.

use super::grounder::{lex_entry, parse_instruction, Target};
use super::shape::Cues;
use super::vlm::{parse_skill_reply, png_data_url, VlmClient, VlmError};
use crate::types::Skill;
use image::RgbImage;
use serde::Serialize;
use serde_json::{json, Value as Json};
use std::collections::BTreeMap;
use std::path::Path;

/// The rules rgmp ships.
pub const BUILTIN_RULES: &str = include_str!("rules.toml");

/// Why a rules file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum RulesError {
    #[error("reading rules file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("rules file {source_name} is not valid TOML: {message}")]
    Toml {
        source_name: String,
        message: String,
    },
    #[error("rules file {source_name}, rule {rule:?}: {message}")]
    Invalid {
        source_name: String,
        rule: String,
        message: String,
    },
    #[error("rules file {source_name} has no rules")]
    Empty { source_name: String },
}

/// Why no skill could be chosen.
#[derive(Debug, thiserror::Error)]
pub enum SelectError {
    #[error(
        "no rule of {source_name} fired for the target (add a catch-all rule with when = \"true\")"
    )]
    NoRuleFired { source_name: String },
    #[error("names-only selector: the label {label:?} names no object it knows")]
    UnknownName { label: String },
    #[error(transparent)]
    Vlm(#[from] VlmError),
}

/// The type of a cue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ty {
    Num,
    Str,
    Bool,
}

/// Cues a rule may read, with their types and meaning (also the `rgmp gss` documentation).
pub const CUE_NAMES: [(&str, &str); 21] = [
    ("area_px", "mask area, pixels"),
    ("perimeter_px", "outer contour length, pixels"),
    ("circularity", "4πA/P² (1 = disc)"),
    (
        "aspect_ratio",
        "long/short side of the minimum-area rectangle",
    ),
    ("solidity", "area / convex-hull area"),
    ("extent", "area / box area"),
    ("width_m", "footprint across the line of sight, m"),
    ("depth_m", "footprint along the line of sight, m"),
    ("height_m", "height above the table, m"),
    ("footprint_m", "max(width_m, depth_m)"),
    ("height_ratio", "height_m / footprint_m"),
    ("distance_m", "horizontal distance from the robot base, m"),
    (
        "clearance_m",
        "free gap on the robot-facing side, m (none: a way in is clear)",
    ),
    (
        "shading_variation",
        "relief in the shading (about 0 for a sheet lying face up)",
    ),
    ("posture", "'upright', 'lying', 'flat' or 'unknown'"),
    (
        "occluded",
        "the lower edge is hidden by the arm or another object",
    ),
    ("metric", "metric cues are available"),
    ("depth_sensed", "the metric cues come from a depth image"),
    ("label", "the grounder's label (e.g. 'fanta')"),
    (
        "category",
        "the label's kind: 'can', 'sheet', 'bottle', 'hand', 'cup', 'box'",
    ),
    ("grounding_score", "the grounder's score, 0..1"),
];

fn cue_type(name: &str) -> Option<Ty> {
    Some(match name {
        "posture" | "label" | "category" => Ty::Str,
        "occluded" | "metric" | "depth_sensed" => Ty::Bool,
        n if CUE_NAMES.iter().any(|(c, _)| *c == n) => Ty::Num,
        _ => return None,
    })
}

/// A cue's value for one target.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum CueValue {
    Num(f64),
    Str(String),
    Bool(bool),
    /// No value (serialised as `null`).
    Missing,
}

impl CueValue {
    fn to_json(&self) -> Json {
        serde_json::to_value(self).unwrap_or(Json::Null)
    }
}

/// The values rules read, by cue name.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CueValues(pub BTreeMap<&'static str, CueValue>);

impl CueValues {
    /// From the shape cues and the grounder's label and score.
    pub fn new(c: &Cues, label: &str, grounding_score: f32) -> Self {
        let num = |v: Option<f64>| v.map(CueValue::Num).unwrap_or(CueValue::Missing);
        let mut m = BTreeMap::new();
        m.insert("area_px", CueValue::Num(c.area_px));
        m.insert("perimeter_px", CueValue::Num(c.perimeter_px));
        m.insert("circularity", CueValue::Num(c.circularity));
        m.insert("aspect_ratio", CueValue::Num(c.aspect_ratio));
        m.insert("solidity", CueValue::Num(c.solidity));
        m.insert("extent", CueValue::Num(c.extent));
        m.insert("width_m", num(c.width_m));
        m.insert("depth_m", num(c.depth_m));
        m.insert("height_m", num(c.height_m));
        m.insert("footprint_m", num(c.footprint_m));
        m.insert(
            "height_ratio",
            num(c.height_m.zip(c.footprint_m).map(|(h, f)| h / f.max(1e-6))),
        );
        m.insert("distance_m", num(c.distance_m));
        m.insert("clearance_m", num(c.clearance_m));
        m.insert("posture", CueValue::Str(c.posture.as_str().into()));
        m.insert("occluded", CueValue::Bool(c.occluded));
        m.insert("metric", CueValue::Bool(c.height_m.is_some()));
        m.insert(
            "depth_sensed",
            CueValue::Bool(c.metric_source == super::shape::MetricSource::Depth),
        );
        m.insert("shading_variation", CueValue::Num(c.shading_variation));
        m.insert("label", CueValue::Str(label.to_string()));
        let category = lex_entry(label)
            .map(|e| serde_json::to_value(e.category).ok())
            .and_then(|v| v.and_then(|v| v.as_str().map(str::to_string)))
            .map(CueValue::Str)
            .unwrap_or(CueValue::Missing);
        m.insert("category", category);
        m.insert("grounding_score", CueValue::Num(grounding_score as f64));
        CueValues(m)
    }

    fn get(&self, name: &str) -> &CueValue {
        self.0.get(name).unwrap_or(&CueValue::Missing)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Op {
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    Ne,
}

#[derive(Debug, Clone, PartialEq)]
enum Lit {
    Num(f64),
    Str(String),
    Bool(bool),
}

#[derive(Debug, Clone, PartialEq)]
enum Expr {
    Const(bool),
    /// A boolean cue on its own (`occluded`).
    Flag(String),
    Cmp(String, Op, Lit),
    Not(Box<Expr>),
    And(Box<Expr>, Box<Expr>),
    Or(Box<Expr>, Box<Expr>),
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    Num(f64),
    Str(String),
    Op(Op),
    And,
    Or,
    Not,
    LParen,
    RParen,
}

fn lex(src: &str) -> Result<Vec<Tok>, String> {
    let c: Vec<char> = src.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < c.len() {
        let ch = c[i];
        if ch.is_whitespace() {
            i += 1;
        } else if ch == '(' {
            out.push(Tok::LParen);
            i += 1;
        } else if ch == ')' {
            out.push(Tok::RParen);
            i += 1;
        } else if ch == '\'' || ch == '"' {
            let end = c[i + 1..]
                .iter()
                .position(|&x| x == ch)
                .ok_or_else(|| format!("unterminated string starting at column {}", i + 1))?;
            out.push(Tok::Str(c[i + 1..i + 1 + end].iter().collect()));
            i += end + 2;
        } else if ch.is_ascii_digit()
            || ch == '.'
            || (ch == '-'
                && c.get(i + 1)
                    .is_some_and(|d| d.is_ascii_digit() || *d == '.'))
        {
            let start = i;
            i += 1;
            while i < c.len()
                && (c[i].is_ascii_digit() || c[i] == '.' || c[i] == 'e' || c[i] == 'E')
            {
                i += 1;
            }
            let s: String = c[start..i].iter().collect();
            out.push(Tok::Num(
                s.parse().map_err(|_| format!("bad number {s:?}"))?,
            ));
        } else if ch.is_alphabetic() || ch == '_' {
            let start = i;
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            let w: String = c[start..i].iter().collect();
            out.push(match w.as_str() {
                "and" => Tok::And,
                "or" => Tok::Or,
                "not" => Tok::Not,
                _ => Tok::Ident(w),
            });
        } else {
            let two: String = c[i..(i + 2).min(c.len())].iter().collect();
            let (tok, n) = match two.as_str() {
                "<=" => (Tok::Op(Op::Le), 2),
                ">=" => (Tok::Op(Op::Ge), 2),
                "==" => (Tok::Op(Op::Eq), 2),
                "!=" => (Tok::Op(Op::Ne), 2),
                "&&" => (Tok::And, 2),
                "||" => (Tok::Or, 2),
                _ => match ch {
                    '<' => (Tok::Op(Op::Lt), 1),
                    '>' => (Tok::Op(Op::Gt), 1),
                    '!' => (Tok::Not, 1),
                    _ => return Err(format!("unexpected character {ch:?} at column {}", i + 1)),
                },
            };
            out.push(tok);
            i += n;
        }
    }
    Ok(out)
}

/// Most tokens a `when` condition may have: conditions are a line or two, and the parse tree
/// (evaluated and dropped recursively) stays shallow.
const MAX_CONDITION_TOKENS: usize = 1000;
/// Most nested `not` / parentheses in a condition (the parser recurses on them).
const MAX_CONDITION_NESTING: usize = 32;

struct Parser {
    toks: Vec<Tok>,
    pos: usize,
    depth: usize,
}

impl Parser {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos)
    }

    fn next(&mut self) -> Option<Tok> {
        let t = self.toks.get(self.pos).cloned();
        self.pos += 1;
        t
    }

    fn or(&mut self) -> Result<Expr, String> {
        let mut e = self.and()?;
        while self.peek() == Some(&Tok::Or) {
            self.pos += 1;
            e = Expr::Or(Box::new(e), Box::new(self.and()?));
        }
        Ok(e)
    }

    fn and(&mut self) -> Result<Expr, String> {
        let mut e = self.not()?;
        while self.peek() == Some(&Tok::And) {
            self.pos += 1;
            e = Expr::And(Box::new(e), Box::new(self.not()?));
        }
        Ok(e)
    }

    /// Counts one more level of nesting; errors past [`MAX_CONDITION_NESTING`].
    fn nest(&mut self) -> Result<(), String> {
        self.depth += 1;
        if self.depth > MAX_CONDITION_NESTING {
            return Err(format!(
                "more than {MAX_CONDITION_NESTING} nested `not`s or parentheses"
            ));
        }
        Ok(())
    }

    fn not(&mut self) -> Result<Expr, String> {
        if self.peek() == Some(&Tok::Not) {
            self.pos += 1;
            self.nest()?;
            let e = self.not()?;
            self.depth -= 1;
            return Ok(Expr::Not(Box::new(e)));
        }
        self.atom()
    }

    fn atom(&mut self) -> Result<Expr, String> {
        match self.next() {
            Some(Tok::LParen) => {
                self.nest()?;
                let e = self.or()?;
                self.depth -= 1;
                match self.next() {
                    Some(Tok::RParen) => Ok(e),
                    _ => Err("missing ')'".into()),
                }
            }
            Some(Tok::Ident(name)) if name == "true" || name == "false" => {
                Ok(Expr::Const(name == "true"))
            }
            Some(Tok::Ident(name)) => {
                let ty = cue_type(&name).ok_or_else(|| {
                    format!(
                        "unknown cue {name:?} (known: {})",
                        CUE_NAMES.map(|c| c.0).join(", ")
                    )
                })?;
                let Some(Tok::Op(op)) = self.peek().cloned() else {
                    if ty == Ty::Bool {
                        return Ok(Expr::Flag(name));
                    }
                    return Err(format!("cue {name:?} must be compared with something"));
                };
                self.pos += 1;
                let lit = match self.next() {
                    Some(Tok::Num(v)) => Lit::Num(v),
                    Some(Tok::Str(s)) => Lit::Str(s),
                    Some(Tok::Ident(b)) if b == "true" || b == "false" => Lit::Bool(b == "true"),
                    other => {
                        return Err(format!(
                            "expected a number, a quoted string or true/false after {name:?}, found {other:?}"
                        ))
                    }
                };
                let lit_ty = match lit {
                    Lit::Num(_) => Ty::Num,
                    Lit::Str(_) => Ty::Str,
                    Lit::Bool(_) => Ty::Bool,
                };
                if lit_ty != ty {
                    return Err(format!(
                        "cue {name:?} is a {ty:?} and cannot be compared with {lit:?}"
                    ));
                }
                if ty != Ty::Num && !matches!(op, Op::Eq | Op::Ne) {
                    return Err(format!("cue {name:?} only supports == and !="));
                }
                Ok(Expr::Cmp(name, op, lit))
            }
            other => Err(format!("expected a comparison, found {other:?}")),
        }
    }
}

fn parse_condition(src: &str) -> Result<Expr, String> {
    let toks = lex(src)?;
    if toks.is_empty() {
        return Err("empty condition".into());
    }
    if toks.len() > MAX_CONDITION_TOKENS {
        return Err(format!(
            "{} tokens; a condition has at most {MAX_CONDITION_TOKENS}",
            toks.len()
        ));
    }
    let mut p = Parser {
        toks,
        pos: 0,
        depth: 0,
    };
    let e = p.or()?;
    if p.pos < p.toks.len() {
        return Err(format!(
            "unexpected {:?} after the condition",
            p.toks[p.pos]
        ));
    }
    Ok(e)
}

impl Expr {
    fn eval(&self, v: &CueValues, inputs: &mut BTreeMap<String, Json>) -> bool {
        match self {
            Expr::Const(b) => *b,
            Expr::Flag(name) => {
                let x = v.get(name);
                inputs.insert(name.clone(), x.to_json());
                matches!(x, CueValue::Bool(true))
            }
            Expr::Cmp(name, op, lit) => {
                let x = v.get(name);
                inputs.insert(name.clone(), x.to_json());
                match (x, lit) {
                    (CueValue::Num(a), Lit::Num(b)) => match op {
                        Op::Lt => a < b,
                        Op::Le => a <= b,
                        Op::Gt => a > b,
                        Op::Ge => a >= b,
                        Op::Eq => a == b,
                        Op::Ne => a != b,
                    },
                    (CueValue::Str(a), Lit::Str(b)) => (op == &Op::Eq) == (a == b),
                    (CueValue::Bool(a), Lit::Bool(b)) => (op == &Op::Eq) == (a == b),
                    _ => false, // missing
                }
            }
            Expr::Not(e) => !e.eval(v, inputs),
            // Both sides are evaluated so the trace shows every input the rule reads.
            Expr::And(a, b) => {
                let x = a.eval(v, inputs);
                let y = b.eval(v, inputs);
                x && y
            }
            Expr::Or(a, b) => {
                let x = a.eval(v, inputs);
                let y = b.eval(v, inputs);
                x || y
            }
        }
    }
}

/// One rule.
#[derive(Debug, Clone, PartialEq)]
pub struct Rule {
    pub name: String,
    /// The condition as written.
    pub when: String,
    pub skill: Skill,
    pub reason: String,
    expr: Expr,
}

/// One rule as tested for a target.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct RuleEval {
    pub rule: String,
    pub when: String,
    /// Cue values the condition read (`null`: no value).
    pub inputs: BTreeMap<String, Json>,
    pub result: bool,
    pub skill: Skill,
}

/// An ordered list of rules.
#[derive(Debug, Clone, PartialEq)]
pub struct RuleSet {
    /// Where the rules came from (a path, or `built-in`).
    pub source_name: String,
    pub rules: Vec<Rule>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRule {
    name: String,
    when: String,
    skill: String,
    reason: String,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RulesFile {
    #[serde(default)]
    rule: Vec<FileRule>,
}

impl RuleSet {
    /// The rules rgmp ships ([`BUILTIN_RULES`]).
    ///
    /// ```
    /// let rules = rgmp::gss::RuleSet::builtin();
    /// assert!(rules.rules.len() >= 18);
    /// assert_eq!(rules.rules.last().unwrap().when, "true");
    /// ```
    pub fn builtin() -> RuleSet {
        RuleSet::from_toml(BUILTIN_RULES, "built-in")
            .expect("the shipped rules.toml is valid (tested)")
    }

    /// Read a rules file.
    pub fn load(path: &Path) -> Result<RuleSet, RulesError> {
        let text = std::fs::read_to_string(path).map_err(|source| RulesError::Read {
            path: path.display().to_string(),
            source,
        })?;
        RuleSet::from_toml(&text, &path.display().to_string())
    }

    /// Parse rules from TOML text; `source_name` names it in errors.
    pub fn from_toml(text: &str, source_name: &str) -> Result<RuleSet, RulesError> {
        let file: RulesFile = toml::from_str(text).map_err(|e| RulesError::Toml {
            source_name: source_name.to_string(),
            message: e.to_string(),
        })?;
        if file.rule.is_empty() {
            return Err(RulesError::Empty {
                source_name: source_name.to_string(),
            });
        }
        let mut rules = Vec::with_capacity(file.rule.len());
        for r in file.rule {
            let invalid = |message: String| RulesError::Invalid {
                source_name: source_name.to_string(),
                rule: r.name.clone(),
                message,
            };
            if r.name.trim().is_empty() {
                return Err(invalid("empty name".into()));
            }
            if rules.iter().any(|x: &Rule| x.name == r.name) {
                return Err(invalid("duplicate name".into()));
            }
            let skill = r
                .skill
                .parse::<Skill>()
                .map_err(|e| invalid(e.to_string()))?;
            let expr = parse_condition(&r.when)
                .map_err(|m| invalid(format!("when = {:?}: {m}", r.when)))?;
            rules.push(Rule {
                name: r.name,
                when: r.when,
                skill,
                reason: r.reason,
                expr,
            });
        }
        Ok(RuleSet {
            source_name: source_name.to_string(),
            rules,
        })
    }

    /// Test the rules in order until one fires. Returns the index of the rule that fired (if
    /// any) and the trace of every rule tested.
    pub fn evaluate(&self, values: &CueValues) -> (Option<usize>, Vec<RuleEval>) {
        let mut trace = Vec::new();
        for (i, r) in self.rules.iter().enumerate() {
            let mut inputs = BTreeMap::new();
            let result = r.expr.eval(values, &mut inputs);
            trace.push(RuleEval {
                rule: r.name.clone(),
                when: r.when.clone(),
                inputs,
                result,
                skill: r.skill,
            });
            if result {
                return (Some(i), trace);
            }
        }
        (None, trace)
    }
}

/// What a selector sees.
#[derive(Debug, Clone, Copy)]
pub struct SelectionInput<'a> {
    pub instruction: &'a str,
    pub image: &'a RgbImage,
    pub target: &'a Target,
    pub cues: &'a Cues,
}

/// A selector's choice.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Selection {
    pub skill: Skill,
    /// The rule that fired (rule selector).
    pub fired_rule: Option<String>,
    pub reason: String,
    /// Every rule tested (rule selector).
    pub rule_trace: Vec<RuleEval>,
    /// The model's reply, verbatim (VLM selector).
    pub raw_reply: Option<String>,
}

/// Target + cues → skill.
pub trait SkillSelector: Send + Sync {
    /// Short name for traces (`rules`, `vlm`, `names-only`).
    fn name(&self) -> &str;
    fn select(&self, input: &SelectionInput) -> Result<Selection, SelectError>;
}

/// The geometric-prior rules.
#[derive(Debug, Clone, PartialEq)]
pub struct RuleSelector {
    pub rules: RuleSet,
}

impl Default for RuleSelector {
    fn default() -> Self {
        RuleSelector {
            rules: RuleSet::builtin(),
        }
    }
}

impl SkillSelector for RuleSelector {
    fn name(&self) -> &str {
        "rules"
    }

    fn select(&self, input: &SelectionInput) -> Result<Selection, SelectError> {
        let values = CueValues::new(input.cues, &input.target.label, input.target.score);
        let (fired, trace) = self.rules.evaluate(&values);
        let Some(i) = fired else {
            return Err(SelectError::NoRuleFired {
                source_name: self.rules.source_name.clone(),
            });
        };
        let r = &self.rules.rules[i];
        Ok(Selection {
            skill: r.skill,
            fired_rule: Some(r.name.clone()),
            reason: r.reason.clone(),
            rule_trace: trace,
            raw_reply: None,
        })
    }
}

/// The paper's Qwen-VL baseline: the skill follows from the object's name alone (a can is
/// side-grasped, crushed or not; a tissue is pinched). No geometry.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NamesOnlySelector;

impl SkillSelector for NamesOnlySelector {
    fn name(&self) -> &str {
        "names-only"
    }

    fn select(&self, input: &SelectionInput) -> Result<Selection, SelectError> {
        let label = &input.target.label;
        let category = lex_entry(label).map(|e| e.category).or_else(|| {
            let q = parse_instruction(label);
            q.entry
                .and_then(lex_entry)
                .map(|e| e.category)
                .or(q.category)
        });
        let Some(category) = category else {
            return Err(SelectError::UnknownName {
                label: label.clone(),
            });
        };
        let skill = category.name_skill();
        Ok(Selection {
            skill,
            fired_rule: None,
            reason: format!("names only: a {category:?} is handled with {skill}"),
            rule_trace: Vec::new(),
            raw_reply: None,
        })
    }
}

/// The paper's second VLM call: the box and the shape cues go into the prompt, the model
/// names the skill. The reply is parsed loudly ([`parse_skill_reply`]).
#[derive(Debug, Clone)]
pub struct VlmSkillSelector {
    pub client: VlmClient,
}

impl VlmSkillSelector {
    /// The text prompt of the second call.
    pub fn prompt(input: &SelectionInput) -> String {
        let c = input.cues;
        let f = |v: Option<f64>| {
            v.map(|x| format!("{x:.3} m"))
                .unwrap_or_else(|| "unknown".into())
        };
        let b = input.target.bbox_px;
        format!(
            "Instruction: \"{}\". The target \"{}\" is in the box [{:.0}, {:.0}, {:.0}, {:.0}] \
             (pixels). Shape: posture {}, width {}, depth {}, height {}, aspect ratio {:.2}, \
             circularity {:.2}, free space on the robot-facing side {}. Choose the skill that \
             picks it up without collision: side_grasp (horizontal approach at mid-height around \
             an upright object), lift_up (overhead grasp of an object lying flat, then lift) or \
             top_pinch (overhead pinch of a thin, soft object). Reply with JSON only: \
             {{\"skill\": \"...\", \"reason\": \"...\"}}.",
            input.instruction,
            input.target.label,
            b[0],
            b[1],
            b[2],
            b[3],
            c.posture.as_str(),
            f(c.width_m),
            f(c.depth_m),
            f(c.height_m),
            c.aspect_ratio,
            c.circularity,
            c.clearance_m
                .map(|x| format!("{x:.3} m"))
                .unwrap_or_else(|| "clear".into()),
        )
    }
}

impl SkillSelector for VlmSkillSelector {
    fn name(&self) -> &str {
        "vlm"
    }

    fn select(&self, input: &SelectionInput) -> Result<Selection, SelectError> {
        let url = png_data_url(input.image)?;
        let messages = json!([{
            "role": "user",
            "content": [
                {"type": "image_url", "image_url": {"url": url}},
                {"type": "text", "text": Self::prompt(input)},
            ]
        }]);
        let reply = self.client.chat(messages)?;
        let (skill, reason) = parse_skill_reply(&reply.content)?;
        Ok(Selection {
            skill,
            fired_rule: None,
            reason: reason.unwrap_or_else(|| "chosen by the VLM".into()),
            rule_trace: Vec::new(),
            raw_reply: Some(reply.content),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gss::shape::{MetricSource, Posture};

    fn cues(posture: Posture, height: f64, width: f64, clearance: Option<f64>) -> Cues {
        Cues {
            area_px: 2000.0,
            perimeter_px: 180.0,
            circularity: 0.7,
            aspect_ratio: 1.5,
            solidity: 0.95,
            extent: 0.8,
            width_m: Some(width),
            depth_m: Some(width),
            height_m: Some(height),
            edge_heights_m: None,
            far_height_m: None,
            shading_variation: 0.3,
            footprint_m: Some(width),
            center_world: Some([0.4, 0.0, 0.0]),
            axis_world: None,
            body_center_world: None,
            distance_m: Some(0.4),
            posture,
            clearance_m: clearance,
            blocker: clearance.map(|_| 1),
            approach_turn_deg: None,
            grasp_anchor_world: None,
            approach_pitch_deg: None,
            occluded: false,
            metric_source: MetricSource::TablePlane,
        }
    }

    fn values(c: &Cues) -> CueValues {
        CueValues::new(c, "coke", 0.9)
    }

    #[test]
    fn conditions_parse_evaluate_and_record_inputs() {
        let rs = RuleSet::from_toml(
            r#"
[[rule]]
name = "blocked"
when = "posture == 'upright' and clearance_m < 0.03"
skill = "lift_up"
reason = "r1"
[[rule]]
name = "tall"
when = "not (height_m < 0.05) && !occluded"
skill = "side_grasp"
reason = "r2"
[[rule]]
name = "else"
when = "true"
skill = "top_pinch"
reason = "r3"
"#,
            "test",
        )
        .unwrap();
        let c = cues(Posture::Upright, 0.12, 0.066, Some(0.01));
        let (fired, trace) = rs.evaluate(&values(&c));
        assert_eq!(fired, Some(0));
        assert_eq!(trace.len(), 1);
        assert_eq!(trace[0].inputs["clearance_m"], json!(0.01));
        assert_eq!(trace[0].inputs["posture"], json!("upright"));
        // empty corridor: the comparison is false, the next rule fires
        let c = cues(Posture::Upright, 0.12, 0.066, None);
        let (fired, trace) = rs.evaluate(&values(&c));
        assert_eq!(fired, Some(1));
        assert_eq!(trace[0].inputs["clearance_m"], Json::Null);
        assert!(!trace[0].result && trace[1].result);
        let c = cues(Posture::Flat, 0.003, 0.15, None);
        assert_eq!(rs.evaluate(&values(&c)).0, Some(2));
    }

    #[test]
    fn bad_rules_are_clear_errors() {
        let one = |when: &str| {
            RuleSet::from_toml(
                &format!("[[rule]]\nname = \"r\"\nwhen = {when:?}\nskill = \"lift_up\"\nreason = \"x\"\n"),
                "f.toml",
            )
            .unwrap_err()
            .to_string()
        };
        assert!(
            one("hieght_m < 1").contains("unknown cue \"hieght_m\""),
            "{}",
            one("hieght_m < 1")
        );
        assert!(one("posture < 'flat'").contains("only supports =="));
        assert!(one("height_m < 'x'").contains("cannot be compared"));
        assert!(one("(height_m < 1").contains("missing ')'"));
        assert!(one("height_m").contains("must be compared"));
        assert!(one("height_m < 1 height_m").contains("after the condition"));
        let e = RuleSet::from_toml(
            "[[rule]]\nname = \"r\"\nwhen = \"true\"\nskill = \"grab\"\nreason = \"x\"\n",
            "f.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("f.toml") && e.contains("\"r\"") && e.contains("unknown skill"),
            "{e}"
        );
        assert!(matches!(
            RuleSet::from_toml("x = 1", "f"),
            Err(RulesError::Toml { .. })
        ));
        assert!(matches!(
            RuleSet::from_toml("", "f"),
            Err(RulesError::Empty { .. })
        ));
    }

    #[test]
    fn deeply_nested_or_huge_conditions_are_errors_not_stack_overflows() {
        let one = |when: &str| {
            RuleSet::from_toml(
                &format!("[[rule]]\nname = \"r\"\nwhen = {when:?}\nskill = \"lift_up\"\nreason = \"r\"\n"),
                "deep.toml",
            )
            .map(|_| ())
            .map_err(|e| e.to_string())
        };
        // The parser recursed once per `not` or parenthesis and the tree (evaluated and dropped
        // recursively) was as deep as the condition was long: without the limits, 100 000
        // `not`s overflowed the stack (an abort, no error line).
        let e = one(&("not ".repeat(100_000) + "occluded")).unwrap_err();
        assert!(e.contains("deep.toml") && e.contains("tokens"), "{e}");
        let e = one(&("not ".repeat(400) + "occluded")).unwrap_err();
        assert!(e.contains("deep.toml") && e.contains("nested"), "{e}");
        let parens = "(".repeat(400) + "occluded" + &")".repeat(400);
        assert!(one(&parens).unwrap_err().contains("nested"));
        let ands = vec!["occluded"; 50_000].join(" and ");
        assert!(one(&ands).unwrap_err().contains("tokens"));
        // Within the limits, nesting still parses.
        one(&("not ".repeat(30) + "occluded")).unwrap();
        one(&("(".repeat(30) + "occluded" + &")".repeat(30))).unwrap();
    }

    #[test]
    fn shipped_rules_cover_the_skills_and_end_with_a_catch_all() {
        let rs = RuleSet::builtin();
        assert!((18..=24).contains(&rs.rules.len()), "{}", rs.rules.len());
        for s in Skill::ALL {
            assert!(rs.rules.iter().any(|r| r.skill == s), "{s}");
        }
        let pick = |c: Cues| {
            let (i, _) = rs.evaluate(&values(&c));
            rs.rules[i.unwrap()].skill
        };
        assert_eq!(
            pick(cues(Posture::Upright, 0.122, 0.066, None)),
            Skill::SideGrasp
        );
        assert_eq!(
            pick(cues(Posture::Upright, 0.122, 0.066, Some(0.005))),
            Skill::LiftUp
        );
        assert_eq!(pick(cues(Posture::Lying, 0.03, 0.09, None)), Skill::LiftUp);
        assert_eq!(
            pick(cues(Posture::Flat, 0.004, 0.14, None)),
            Skill::TopPinch
        );
    }

    #[test]
    fn names_only_ignores_geometry() {
        let img = RgbImage::new(4, 4);
        let target = |label: &str| Target {
            bbox_px: [0.0, 0.0, 1.0, 1.0],
            label: label.into(),
            score: 1.0,
            raw_reply: None,
            instance: Some(0),
        };
        let c = cues(Posture::Lying, 0.03, 0.09, None);
        for (label, want) in [
            ("squashed_coke", Skill::SideGrasp),
            ("tissue", Skill::TopPinch),
            ("Fanta can", Skill::SideGrasp),
        ] {
            let t = target(label);
            let s = NamesOnlySelector
                .select(&SelectionInput {
                    instruction: "x",
                    image: &img,
                    target: &t,
                    cues: &c,
                })
                .unwrap();
            assert_eq!(s.skill, want, "{label}");
        }
        let t = target("teapot");
        assert!(NamesOnlySelector
            .select(&SelectionInput {
                instruction: "x",
                image: &img,
                target: &t,
                cues: &c
            })
            .is_err());
    }
}
