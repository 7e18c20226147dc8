//! Every setting of the engine, written once: its key in the parameter file,
//! default, meaning and bounds. The settings types ([`crate::sim::Config`],
//! and each scheme's own, [`crate::scheme::PaSettings`] and
//! [`crate::scheme::VolumeSettings`]) implement [`Settings`] over their
//! table. Their `Default` is the table's defaults, validation checks the
//! table's rules, and the Python package reads the same tables
//! (`vesph._engine.settings()`, `vesph._engine.schemes()`) to build its
//! parameter schema and the parameter reference.

use crate::error::{Error, Result};

/// A setting's value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// a number
    Float(f64),
    /// a non-negative integer
    Int(u64),
    /// true or false
    Bool(bool),
    /// a word
    Text(String),
}

/// A default in a table (a [`Value`] that can be written in a `const`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Default {
    /// a number
    Float(f64),
    /// a non-negative integer
    Int(u64),
    /// true or false
    Bool(bool),
    /// a word
    Text(&'static str),
    /// a number, or the word `auto` (the default): the scheme's own value, from its
    /// catalogue entry ([`crate::scheme::SchemeInfo`])
    SchemeOwn,
}

impl Default {
    /// As a [`Value`].
    pub fn value(&self) -> Value {
        match *self {
            Default::Float(x) => Value::Float(x),
            Default::Int(x) => Value::Int(x),
            Default::Bool(x) => Value::Bool(x),
            Default::Text(x) => Value::Text(x.to_string()),
            Default::SchemeOwn => Value::Text(AUTO.to_string()),
        }
    }
}

/// The word a [`Default::SchemeOwn`] setting takes for the scheme's own value.
pub const AUTO: &str = "auto";

/// Which values a setting accepts, besides having its default's type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rule {
    /// any value of the type
    Any,
    /// `lo < v` (`lo <= v` when `lo_closed`) and `v < hi` (`v <= hi` when `hi_closed`)
    Range {
        /// lower bound
        lo: f64,
        /// whether `lo` itself is accepted
        lo_closed: bool,
        /// upper bound (`f64::INFINITY` for none)
        hi: f64,
        /// whether `hi` itself is accepted
        hi_closed: bool,
    },
    /// one of these words
    OneOf(&'static [&'static str]),
}

impl Rule {
    /// `lo < v` (or `lo <= v` when `closed`), no upper bound.
    pub const fn above(lo: f64, closed: bool) -> Rule {
        Rule::Range {
            lo,
            lo_closed: closed,
            hi: f64::INFINITY,
            hi_closed: true,
        }
    }
    /// `lo < v <= hi`.
    pub const fn within(lo: f64, hi: f64) -> Rule {
        Rule::Range {
            lo,
            lo_closed: false,
            hi,
            hi_closed: true,
        }
    }
}

/// One setting.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    /// `section.key` for the engine's settings, `key` (under `scheme.`) for a scheme's
    pub name: &'static str,
    /// the value when the parameter file does not set it; its type is the setting's type
    pub default: Default,
    /// the meaning, as the parameter reference prints it
    pub doc: &'static str,
    /// which values of the type are accepted
    pub rule: Rule,
    /// float settings: whether ±inf is accepted (NaN never is)
    pub allow_inf: bool,
    /// a word setting that YAML booleans may give: (the word for false, the word for true)
    pub bool_words: Option<(&'static str, &'static str)>,
    /// whether the parameter file has it (others are for tests and programs only)
    pub public: bool,
}

impl Key {
    /// A public setting with no infinity and no boolean words.
    pub const fn new(name: &'static str, default: Default, rule: Rule, doc: &'static str) -> Key {
        Key {
            name,
            default,
            doc,
            rule,
            allow_inf: false,
            bool_words: None,
            public: true,
        }
    }

    /// Checks `v` against the key's type and rule; the error names the key as `prefix` + name.
    pub fn check(&self, prefix: &str, v: &Value) -> Result<()> {
        let name = format!("{prefix}{}", self.name);
        let bad = |what: String| Err(Error::invalid(format!("{name} {what}")));
        let number = match (self.default, v) {
            (Default::Float(_), Value::Float(x)) => {
                if x.is_nan() || (x.is_infinite() && !self.allow_inf) {
                    return bad(format!("must be a finite number, got {x}"));
                }
                Some(*x)
            }
            (Default::Float(_) | Default::SchemeOwn, Value::Int(x))
            | (Default::Int(_), Value::Int(x)) => Some(*x as f64),
            (Default::SchemeOwn, Value::Float(x)) => {
                if !x.is_finite() {
                    return bad(format!("must be a finite number or {AUTO}, got {x}"));
                }
                Some(*x)
            }
            (Default::SchemeOwn, Value::Text(t)) if t == AUTO => None,
            (Default::SchemeOwn, Value::Text(t)) => {
                return bad(format!("must be a number or {AUTO}, got '{t}'"))
            }
            (Default::Bool(_), Value::Bool(_)) => None,
            (Default::Text(_), Value::Text(_)) => None,
            _ => return bad(format!("must be {}, got {v:?}", self.kind())),
        };
        match (self.rule, number, v) {
            (
                Rule::Range {
                    lo,
                    lo_closed,
                    hi,
                    hi_closed,
                },
                Some(x),
                _,
            ) => {
                let low_ok = if lo_closed { x >= lo } else { x > lo };
                let high_ok = if hi_closed { x <= hi } else { x < hi };
                if !(low_ok && high_ok) {
                    return bad(format!("must be {}, got {x}", self.rule_text()));
                }
            }
            (Rule::OneOf(words), _, Value::Text(t)) if !words.contains(&t.as_str()) => {
                return bad(format!("must be one of {}, got '{t}'", words.join(", ")));
            }
            _ => {}
        }
        Ok(())
    }

    /// "a number", "an integer", "true or false", "a word".
    pub fn kind(&self) -> &'static str {
        match self.default {
            Default::Float(_) => "a number",
            Default::Int(_) => "an integer",
            Default::Bool(_) => "true or false",
            Default::Text(_) => "a word",
            Default::SchemeOwn => "a number or auto",
        }
    }

    /// The rule in words: "> 0", "in (0, 1]", "one of a, b".
    pub fn rule_text(&self) -> String {
        match self.rule {
            Rule::Any => String::new(),
            Rule::Range {
                lo,
                lo_closed,
                hi,
                hi_closed,
            } => {
                if hi.is_infinite() {
                    format!("{} {lo}", if lo_closed { ">=" } else { ">" })
                } else {
                    format!(
                        "in {}{lo}, {hi}{}",
                        if lo_closed { "[" } else { "(" },
                        if hi_closed { "]" } else { ")" }
                    )
                }
            }
            Rule::OneOf(words) => format!("one of {}", words.join(", ")),
        }
    }
}

impl Value {
    /// A number (an integer converted); NaN for a flag or a word.
    pub fn as_f64(&self) -> f64 {
        match self {
            Value::Float(x) => *x,
            Value::Int(x) => *x as f64,
            _ => f64::NAN,
        }
    }
    /// An integer (a number truncated); 0 for a flag or a word.
    pub fn as_u64(&self) -> u64 {
        match self {
            Value::Int(x) => *x,
            Value::Float(x) => *x as u64,
            _ => 0,
        }
    }
    /// True only for `Bool(true)`.
    pub fn as_bool(&self) -> bool {
        matches!(self, Value::Bool(true))
    }
    /// A word; empty for any other value.
    pub fn as_text(&self) -> &str {
        match self {
            Value::Text(t) => t,
            _ => "",
        }
    }
}

/// A settings type driven by its key table.
pub trait Settings: Sized {
    /// Every key, in the order the parameter reference lists them.
    const KEYS: &'static [Key];
    /// How the keys are named in messages (`"scheme."` for a scheme's).
    const PREFIX: &'static str;
    /// The current value of key `name` (one of [`Self::KEYS`]).
    fn get(&self, name: &str) -> Value;
    /// Sets key `name` to a value already checked against its key.
    fn put(&mut self, name: &str, v: &Value);

    /// Checks `v` against key `name` and sets it; unknown keys are errors.
    fn set(&mut self, name: &str, v: &Value) -> Result<()> {
        let key = Self::KEYS.iter().find(|k| k.name == name).ok_or_else(|| {
            Error::invalid(format!("{}{name} is not a setting here", Self::PREFIX))
        })?;
        key.check(Self::PREFIX, v)?;
        self.put(name, v);
        Ok(())
    }

    /// Checks every key's current value against its rule.
    fn check_all(&self) -> Result<()> {
        Self::KEYS
            .iter()
            .try_for_each(|k| k.check(Self::PREFIX, &self.get(k.name)))
    }

    /// `self` with every key at its table default (for `Default` impls).
    fn with_defaults(mut self) -> Self {
        for k in Self::KEYS {
            self.put(k.name, &k.default.value());
        }
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_accept_their_range_and_name_the_key_otherwise() {
        let k = Key::new("hydro.cfl", Default::Float(0.3), Rule::within(0.0, 1.0), "");
        assert!(k.check("", &Value::Float(1.0)).is_ok());
        let e = k.check("", &Value::Float(0.0)).unwrap_err();
        assert_eq!(e.message, "hydro.cfl must be in (0, 1], got 0");
        assert!(k.check("", &Value::Float(f64::INFINITY)).is_err());
        assert!(k.check("", &Value::Text("x".into())).is_err());
        let w = Key::new(
            "solver",
            Default::Text("sor"),
            Rule::OneOf(&["sor", "cg"]),
            "",
        );
        assert!(w.check("scheme.", &Value::Text("cg".into())).is_ok());
        let e = w
            .check("scheme.", &Value::Text("gmres".into()))
            .unwrap_err();
        assert_eq!(
            e.message,
            "scheme.solver must be one of sor, cg, got 'gmres'"
        );
    }
}
