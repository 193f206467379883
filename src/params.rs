//! Node parameters the ROS 2 way: declared with a type and a default, overridden by
//! `--params-file` YAML and `-p name:=value`, checked at start-up.
//!
//! Values are typed as YAML types them (`3` integer, `3.0` double, `true` bool, `x` or
//! `"x"` string, `[1, 2]` integer array), as rcl does. One leniency over rcl: an integer
//! given for a double parameter is taken as that double (`-p leaf_size:=1`), since the
//! conversion is exact. Anything else of the wrong type, and any parameter the node does
//! not declare, is an error naming it.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use thiserror::Error;
use yaml_rust2::{Yaml, YamlLoader};

/// A parameter value, with the types `rcl_interfaces/msg/ParameterValue` has.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    Bool(bool),
    Integer(i64),
    Double(f64),
    String(String),
    BoolArray(Vec<bool>),
    IntegerArray(Vec<i64>),
    DoubleArray(Vec<f64>),
    StringArray(Vec<String>),
}

impl ParamValue {
    /// The type's name as `ros2 param describe` prints it.
    pub fn type_name(&self) -> &'static str {
        match self {
            ParamValue::Bool(_) => "bool",
            ParamValue::Integer(_) => "integer",
            ParamValue::Double(_) => "double",
            ParamValue::String(_) => "string",
            ParamValue::BoolArray(_) => "bool array",
            ParamValue::IntegerArray(_) => "integer array",
            ParamValue::DoubleArray(_) => "double array",
            ParamValue::StringArray(_) => "string array",
        }
    }

    /// Parses the value of `-p name:=value` as YAML types it.
    pub fn parse(text: &str) -> Result<ParamValue, String> {
        let docs = YamlLoader::load_from_str(text).map_err(|e| e.to_string())?;
        match docs.as_slice() {
            [] => Ok(ParamValue::String(String::new())),
            [doc] => ParamValue::from_yaml(doc),
            _ => Err("more than one YAML document".into()),
        }
    }

    /// A value from a YAML node (a scalar or a sequence of one scalar type).
    pub fn from_yaml(yaml: &Yaml) -> Result<ParamValue, String> {
        Ok(match yaml {
            Yaml::Boolean(b) => ParamValue::Bool(*b),
            Yaml::Integer(i) => ParamValue::Integer(*i),
            Yaml::Real(r) => ParamValue::Double(parse_real(r)?),
            Yaml::String(s) => ParamValue::String(s.clone()),
            Yaml::Array(items) => array_from_yaml(items)?,
            Yaml::Null => return Err("null is not a parameter value".into()),
            Yaml::Hash(_) => return Err("a mapping is not a parameter value".into()),
            Yaml::Alias(_) | Yaml::BadValue => return Err("unsupported YAML value".into()),
        })
    }

    /// This value as the type of `declared`, where that is exact: the same type, an
    /// integer for a double, integers for doubles, or an empty array for any array.
    pub fn coerce_like(self, declared: &ParamValue) -> Option<ParamValue> {
        use ParamValue as P;
        match (self, declared) {
            (P::Integer(i), P::Double(_)) => Some(P::Double(i as f64)),
            (P::IntegerArray(v), P::DoubleArray(_)) => {
                Some(P::DoubleArray(v.into_iter().map(|i| i as f64).collect()))
            }
            (P::StringArray(v), P::BoolArray(_) | P::IntegerArray(_) | P::DoubleArray(_))
                if v.is_empty() =>
            {
                Some(match declared {
                    P::BoolArray(_) => P::BoolArray(Vec::new()),
                    P::IntegerArray(_) => P::IntegerArray(Vec::new()),
                    _ => P::DoubleArray(Vec::new()),
                })
            }
            (v, d) if std::mem::discriminant(&v) == std::mem::discriminant(d) => Some(v),
            _ => None,
        }
    }
}

fn parse_real(text: &str) -> Result<f64, String> {
    match text {
        ".nan" | ".NaN" | ".NAN" => Ok(f64::NAN),
        ".inf" | ".Inf" | ".INF" | "+.inf" => Ok(f64::INFINITY),
        "-.inf" | "-.Inf" | "-.INF" => Ok(f64::NEG_INFINITY),
        _ => text
            .parse()
            .map_err(|_| format!("'{text}' is not a number")),
    }
}

fn array_from_yaml(items: &[Yaml]) -> Result<ParamValue, String> {
    let scalars: Vec<ParamValue> = items
        .iter()
        .map(ParamValue::from_yaml)
        .collect::<Result<_, _>>()?;
    let all = |f: fn(&ParamValue) -> bool| scalars.iter().all(f);
    if scalars.is_empty() {
        // rcl cannot type an empty array either; [`coerce_like`] gives it the declared type.
        return Ok(ParamValue::StringArray(Vec::new()));
    }
    Ok(if all(|v| matches!(v, ParamValue::Bool(_))) {
        ParamValue::BoolArray(
            scalars
                .iter()
                .filter_map(|v| match v {
                    ParamValue::Bool(b) => Some(*b),
                    _ => None,
                })
                .collect(),
        )
    } else if all(|v| matches!(v, ParamValue::Integer(_))) {
        ParamValue::IntegerArray(
            scalars
                .iter()
                .filter_map(|v| match v {
                    ParamValue::Integer(i) => Some(*i),
                    _ => None,
                })
                .collect(),
        )
    } else if all(|v| matches!(v, ParamValue::Integer(_) | ParamValue::Double(_))) {
        ParamValue::DoubleArray(
            scalars
                .iter()
                .filter_map(|v| match v {
                    ParamValue::Integer(i) => Some(*i as f64),
                    ParamValue::Double(d) => Some(*d),
                    _ => None,
                })
                .collect(),
        )
    } else if all(|v| matches!(v, ParamValue::String(_))) {
        ParamValue::StringArray(
            scalars
                .iter()
                .filter_map(|v| match v {
                    ParamValue::String(s) => Some(s.clone()),
                    _ => None,
                })
                .collect(),
        )
    } else {
        return Err("an array must hold values of one type".into());
    })
}

impl fmt::Display for ParamValue {
    /// YAML flow style, which `-p` reads back as the same value.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fn list<T>(
            f: &mut fmt::Formatter<'_>,
            v: &[T],
            each: impl Fn(&T) -> String,
        ) -> fmt::Result {
            let items: Vec<String> = v.iter().map(each).collect();
            write!(f, "[{}]", items.join(", "))
        }
        match self {
            ParamValue::Bool(b) => write!(f, "{b}"),
            ParamValue::Integer(i) => write!(f, "{i}"),
            ParamValue::Double(d) => f.write_str(&double_text(*d)),
            ParamValue::String(s) => write!(f, "{s:?}"),
            ParamValue::BoolArray(v) => list(f, v, |b| b.to_string()),
            ParamValue::IntegerArray(v) => list(f, v, |i| i.to_string()),
            ParamValue::DoubleArray(v) => list(f, v, |d| double_text(*d)),
            ParamValue::StringArray(v) => list(f, v, |s| format!("{s:?}")),
        }
    }
}

/// A double as YAML reads it back as a double (`1.0`, not `1`).
fn double_text(d: f64) -> String {
    if d.is_nan() {
        ".nan".into()
    } else if d.is_infinite() {
        if d > 0.0 { ".inf" } else { "-.inf" }.into()
    } else if d.fract() == 0.0 && d.abs() < 1e15 {
        format!("{d:.1}")
    } else {
        format!("{d}")
    }
}

/// The values a numeric parameter accepts: an inclusive interval, as rcl_interfaces'
/// `IntegerRange` and `FloatingPointRange` (with step 0, any value in between) state it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamRange {
    /// `from <= value <= to`, for an integer parameter.
    Integer { from: i64, to: i64 },
    /// `from <= value <= to`, for a double parameter (NaN is outside every range).
    Double { from: f64, to: f64 },
}

impl ParamRange {
    /// True when `value` lies in the range (values of other types are not limited).
    pub fn contains(&self, value: &ParamValue) -> bool {
        match (self, value) {
            (ParamRange::Integer { from, to }, ParamValue::Integer(v)) => from <= v && v <= to,
            (ParamRange::Double { from, to }, ParamValue::Double(v)) => *from <= *v && *v <= *to,
            _ => true,
        }
    }
}

impl fmt::Display for ParamRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamRange::Integer { from, to } => write!(f, "[{from}, {to}]"),
            ParamRange::Double { from, to } => {
                write!(f, "[{}, {}]", double_text(*from), double_text(*to))
            }
        }
    }
}

/// A parameter a node declares: its name, its default (which fixes its type), a line
/// of documentation, and the range of values it accepts where it has one.
///
/// The range is the one statement of those limits: [`Params`] refuses a value outside it
/// at start-up and on `ros2 param set`, and `ros2 param describe` reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSpec {
    pub name: String,
    pub default: ParamValue,
    pub description: String,
    pub range: Option<ParamRange>,
}

impl ParamSpec {
    pub fn new(name: &str, default: ParamValue, description: &str) -> Self {
        ParamSpec {
            name: name.into(),
            default,
            description: description.into(),
            range: None,
        }
    }

    /// This spec limited to `from..=to` (a double parameter).
    pub fn double_range(mut self, from: f64, to: f64) -> Self {
        self.range = Some(ParamRange::Double { from, to });
        self
    }

    /// This spec limited to `from..=to` (an integer parameter).
    pub fn integer_range(mut self, from: i64, to: i64) -> Self {
        self.range = Some(ParamRange::Integer { from, to });
        self
    }
}

/// The `--help` listing of `specs` a tool prints under its usage: one line each, name,
/// type, default and description.
pub fn help_listing(specs: &[ParamSpec]) -> String {
    let mut out = String::from("\nparameters (--ros-args -p name:=value):\n");
    for spec in specs {
        out.push_str(&format!(
            "  {} ({}, default {}): {}\n",
            spec.name,
            spec.default.type_name(),
            spec.default,
            spec.description
        ));
    }
    out
}

/// `specs` with the ranges of `ranges` set, by parameter name (a name not among `specs`
/// is left out; the stages' tests check every name is declared).
pub fn with_ranges(mut specs: Vec<ParamSpec>, ranges: &[(&str, ParamRange)]) -> Vec<ParamSpec> {
    for (name, range) in ranges {
        if let Some(spec) = specs.iter_mut().find(|s| s.name == *name) {
            spec.range = Some(*range);
        }
    }
    specs
}

/// An integer range, for [`with_ranges`] tables.
pub const fn int_range(from: i64, to: i64) -> ParamRange {
    ParamRange::Integer { from, to }
}

/// A double range, for [`with_ranges`] tables.
pub const fn double_range(from: f64, to: f64) -> ParamRange {
    ParamRange::Double { from, to }
}

/// Why parameters could not be resolved.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ParamError {
    /// A parameter the node does not declare.
    #[error("node {node} has no parameter '{name}' (it has: {known})")]
    Unknown {
        node: String,
        name: String,
        known: String,
    },
    /// A value of a type the parameter cannot take.
    #[error("parameter '{name}' has type {expected}, got {got} {value} (from {source_name})")]
    WrongType {
        name: String,
        expected: &'static str,
        got: &'static str,
        value: String,
        source_name: String,
    },
    /// A value that does not parse.
    #[error("parameter '{name}': {reason} (from {source_name})")]
    BadValue {
        name: String,
        reason: String,
        source_name: String,
    },
    /// A parameters file that cannot be read or is not in the ROS 2 format.
    #[error("parameters file {path}: {reason}")]
    File { path: PathBuf, reason: String },
    /// A typed getter asked for a parameter that was not declared (a bug in the node).
    #[error("parameter '{0}' is not declared with that type")]
    Undeclared(String),
    /// A value that has the right type but is out of range for the node.
    #[error("parameter '{name}' {reason}, got {value}")]
    Invalid {
        name: String,
        reason: String,
        value: String,
    },
}

/// One `--params-file`: for each node-name pattern, its parameters (flattened with `.`).
#[derive(Debug, Clone, PartialEq)]
pub struct ParamsFile {
    pub path: PathBuf,
    pub nodes: Vec<(String, Vec<(String, ParamValue)>)>,
}

impl ParamsFile {
    pub fn read(path: &Path) -> Result<ParamsFile, ParamError> {
        let text = std::fs::read_to_string(path).map_err(|e| ParamError::File {
            path: path.into(),
            reason: e.to_string(),
        })?;
        ParamsFile::parse(path, &text)
    }

    /// Parses the ROS 2 format: `node_name: {ros__parameters: {...}}`, node names
    /// absolute or made so (`filter` means `/filter`), `*` and `**` wildcards allowed.
    pub fn parse(path: &Path, text: &str) -> Result<ParamsFile, ParamError> {
        let fail = |reason: String| ParamError::File {
            path: path.into(),
            reason,
        };
        let docs = YamlLoader::load_from_str(text).map_err(|e| fail(e.to_string()))?;
        let mut nodes = Vec::new();
        for doc in &docs {
            let Yaml::Hash(top) = doc else {
                return Err(fail(
                    "the top level must map node names to ros__parameters".into(),
                ));
            };
            for (key, body) in top {
                let Yaml::String(pattern) = key else {
                    return Err(fail(format!("node name {key:?} is not a string")));
                };
                collect_node(pattern, body, &mut nodes).map_err(fail)?;
            }
        }
        Ok(ParamsFile {
            path: path.into(),
            nodes,
        })
    }
}

/// Collects `ros__parameters` under `prefix`; nested namespaces in the file
/// (`barn: {filter: {ros__parameters: ...}}`) join the node name with `/`.
fn collect_node(
    prefix: &str,
    body: &Yaml,
    out: &mut Vec<(String, Vec<(String, ParamValue)>)>,
) -> Result<(), String> {
    let Yaml::Hash(map) = body else {
        return Err(format!("'{prefix}' must hold a ros__parameters mapping"));
    };
    for (key, value) in map {
        let Yaml::String(k) = key else {
            return Err(format!("key {key:?} under '{prefix}' is not a string"));
        };
        if k == "ros__parameters" {
            let mut params = Vec::new();
            flatten("", value, &mut params)?;
            let pattern = if prefix.starts_with('/') {
                prefix.to_string()
            } else {
                format!("/{prefix}")
            };
            out.push((pattern, params));
        } else {
            collect_node(&format!("{}/{k}", prefix.trim_end_matches('/')), value, out)?;
        }
    }
    Ok(())
}

fn flatten(prefix: &str, yaml: &Yaml, out: &mut Vec<(String, ParamValue)>) -> Result<(), String> {
    match yaml {
        Yaml::Hash(map) => {
            for (key, value) in map {
                let k = match key {
                    Yaml::String(s) => s.clone(),
                    Yaml::Integer(i) => i.to_string(),
                    other => return Err(format!("parameter name {other:?} is not a string")),
                };
                let name = if prefix.is_empty() {
                    k
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&name, value, out)?;
            }
            Ok(())
        }
        _ => {
            let value = ParamValue::from_yaml(yaml).map_err(|e| format!("'{prefix}': {e}"))?;
            out.push((prefix.to_string(), value));
            Ok(())
        }
    }
}

/// True when a params-file node pattern (`/**`, `/barn/*`, `/barn/filter`) names the node
/// `fqn`. `*` matches one name token, `**` any number of them.
pub fn pattern_matches(pattern: &str, fqn: &str) -> bool {
    fn go(p: &[&str], n: &[&str]) -> bool {
        match (p.first(), n.first()) {
            (None, None) => true,
            (Some(&"**"), _) => go(&p[1..], n) || (!n.is_empty() && go(p, &n[1..])),
            (Some(&"*"), Some(_)) => go(&p[1..], &n[1..]),
            (Some(a), Some(b)) if a == b => go(&p[1..], &n[1..]),
            _ => false,
        }
    }
    let tokens = |s: &str| -> Vec<String> {
        s.split('/')
            .filter(|t| !t.is_empty())
            .map(str::to_string)
            .collect()
    };
    let p = tokens(pattern);
    let n = tokens(fqn);
    go(
        &p.iter().map(String::as_str).collect::<Vec<_>>(),
        &n.iter().map(String::as_str).collect::<Vec<_>>(),
    )
}

/// A `-p` override: for every node, or (`-p node:name:=value`) for one node name.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamOverride {
    pub node: Option<String>,
    pub name: String,
    pub value: ParamValue,
}

/// The resolved parameters of one node.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    node: String,
    values: BTreeMap<String, ParamValue>,
    specs: Vec<ParamSpec>,
}

impl Params {
    /// Defaults, then each params file in order (patterns matching `node_fqn`), then the
    /// `-p` overrides (global ones, and those for `node_name`), later ones winning.
    pub fn resolve(
        specs: &[ParamSpec],
        node_fqn: &str,
        node_name: &str,
        files: &[ParamsFile],
        overrides: &[ParamOverride],
    ) -> Result<Params, ParamError> {
        let mut params = Params {
            node: node_fqn.into(),
            values: specs
                .iter()
                .map(|s| (s.name.clone(), s.default.clone()))
                .collect(),
            specs: specs.to_vec(),
        };
        for file in files {
            for (pattern, values) in &file.nodes {
                if !pattern_matches(pattern, node_fqn) {
                    continue;
                }
                let source = format!("{} ({pattern})", file.path.display());
                for (name, value) in values {
                    params.set_from(name, value.clone(), &source)?;
                }
            }
        }
        for o in overrides {
            if o.node.as_deref().is_none_or(|n| n == node_name) {
                params.set_from(&o.name, o.value.clone(), "-p")?;
            }
        }
        Ok(params)
    }

    fn set_from(&mut self, name: &str, value: ParamValue, source: &str) -> Result<(), ParamError> {
        // ROS's own parameter every node has; we run on wall time only.
        if name == "use_sim_time" {
            return match value {
                ParamValue::Bool(false) => Ok(()),
                other => Err(ParamError::BadValue {
                    name: name.into(),
                    reason: format!("simulated time is not supported (got {other})"),
                    source_name: source.into(),
                }),
            };
        }
        self.set(name, value).map_err(|e| match e {
            ParamError::WrongType {
                name,
                expected,
                got,
                value,
                ..
            } => ParamError::WrongType {
                name,
                expected,
                got,
                value,
                source_name: source.into(),
            },
            other => other,
        })
    }

    /// Sets a declared parameter at run time (`ros2 param set`), with the same type rule.
    pub fn set(&mut self, name: &str, value: ParamValue) -> Result<(), ParamError> {
        let Some(current) = self.values.get(name) else {
            return Err(ParamError::Unknown {
                node: self.node.clone(),
                name: name.into(),
                known: self.values.keys().cloned().collect::<Vec<_>>().join(", "),
            });
        };
        let expected = current.type_name();
        let got = value.type_name();
        let text = value.to_string();
        let coerced = value
            .coerce_like(current)
            .ok_or_else(|| ParamError::WrongType {
                name: name.into(),
                expected,
                got,
                value: text,
                source_name: "set".into(),
            })?;
        self.values.insert(name.into(), coerced);
        Ok(())
    }

    /// Checks every value against its declared range (the node runtime does, at start-up
    /// and on each `ros2 param set`); the error names the first parameter outside.
    pub fn check_ranges(&self) -> Result<(), ParamError> {
        for spec in &self.specs {
            let (Some(range), Some(value)) = (spec.range, self.values.get(&spec.name)) else {
                continue;
            };
            if !range.contains(value) {
                return Err(ParamError::Invalid {
                    name: spec.name.clone(),
                    reason: format!("must be in {range}"),
                    value: value.to_string(),
                });
            }
        }
        Ok(())
    }

    /// The declaration of a parameter.
    pub fn spec(&self, name: &str) -> Option<&ParamSpec> {
        self.specs.iter().find(|s| s.name == name)
    }

    pub fn node(&self) -> &str {
        &self.node
    }

    pub fn specs(&self) -> &[ParamSpec] {
        &self.specs
    }

    /// Every parameter and its value, by name.
    pub fn values(&self) -> &BTreeMap<String, ParamValue> {
        &self.values
    }

    pub fn get(&self, name: &str) -> Option<&ParamValue> {
        self.values.get(name)
    }

    pub fn f64(&self, name: &str) -> Result<f64, ParamError> {
        match self.get(name) {
            Some(ParamValue::Double(d)) => Ok(*d),
            _ => Err(ParamError::Undeclared(name.into())),
        }
    }

    pub fn i64(&self, name: &str) -> Result<i64, ParamError> {
        match self.get(name) {
            Some(ParamValue::Integer(i)) => Ok(*i),
            _ => Err(ParamError::Undeclared(name.into())),
        }
    }

    pub fn bool(&self, name: &str) -> Result<bool, ParamError> {
        match self.get(name) {
            Some(ParamValue::Bool(b)) => Ok(*b),
            _ => Err(ParamError::Undeclared(name.into())),
        }
    }

    pub fn string(&self, name: &str) -> Result<&str, ParamError> {
        match self.get(name) {
            Some(ParamValue::String(s)) => Ok(s),
            _ => Err(ParamError::Undeclared(name.into())),
        }
    }

    pub fn strings(&self, name: &str) -> Result<&[String], ParamError> {
        match self.get(name) {
            Some(ParamValue::StringArray(v)) => Ok(v),
            _ => Err(ParamError::Undeclared(name.into())),
        }
    }

    pub fn f64s(&self, name: &str) -> Result<&[f64], ParamError> {
        match self.get(name) {
            Some(ParamValue::DoubleArray(v)) => Ok(v),
            _ => Err(ParamError::Undeclared(name.into())),
        }
    }

    /// A non-negative integer parameter as `usize`, or an error naming it.
    pub fn usize(&self, name: &str) -> Result<usize, ParamError> {
        let v = self.i64(name)?;
        usize::try_from(v).map_err(|_| ParamError::Invalid {
            name: name.into(),
            reason: "must be >= 0".into(),
            value: v.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_typed_like_yaml() {
        let p = |s| ParamValue::parse(s).expect("parses");
        assert_eq!(p("3"), ParamValue::Integer(3));
        assert_eq!(p("-3"), ParamValue::Integer(-3));
        assert_eq!(p("3.0"), ParamValue::Double(3.0));
        assert_eq!(p("0.03"), ParamValue::Double(0.03));
        assert_eq!(p("1e-3"), ParamValue::Double(1e-3));
        assert_eq!(p("true"), ParamValue::Bool(true));
        assert_eq!(p("false"), ParamValue::Bool(false));
        assert_eq!(p("x"), ParamValue::String("x".into()));
        assert_eq!(p("\"3\""), ParamValue::String("3".into()));
        assert_eq!(p("'true'"), ParamValue::String("true".into()));
        assert_eq!(p("/barn/points"), ParamValue::String("/barn/points".into()));
        assert_eq!(p("[1, 2]"), ParamValue::IntegerArray(vec![1, 2]));
        assert_eq!(p("[1.5, 2]"), ParamValue::DoubleArray(vec![1.5, 2.0]));
        assert_eq!(p("[true, false]"), ParamValue::BoolArray(vec![true, false]));
        assert_eq!(
            p("[crop, voxel_grid]"),
            ParamValue::StringArray(vec!["crop".into(), "voxel_grid".into()])
        );
        assert!(ParamValue::parse("[1, x]").is_err());
        assert!(ParamValue::parse("{a: 1}").is_err());
        assert!(ParamValue::parse("[1, 2").is_err());
    }

    #[test]
    fn display_reads_back() {
        for v in [
            ParamValue::Double(1.0),
            ParamValue::Double(-0.03),
            ParamValue::Integer(7),
            ParamValue::String("a b".into()),
            ParamValue::String("3".into()),
            ParamValue::DoubleArray(vec![1.0, 2.5]),
            ParamValue::StringArray(vec!["crop".into()]),
            ParamValue::BoolArray(vec![true]),
        ] {
            assert_eq!(ParamValue::parse(&v.to_string()).expect("reads"), v, "{v}");
        }
    }

    fn specs() -> Vec<ParamSpec> {
        vec![
            ParamSpec::new("leaf_size", ParamValue::Double(0.03), ""),
            ParamSpec::new("mean_k", ParamValue::Integer(60), ""),
            ParamSpec::new("chain", ParamValue::StringArray(vec!["crop".into()]), ""),
            ParamSpec::new("limits", ParamValue::DoubleArray(vec![]), ""),
        ]
    }

    #[test]
    fn params_file_flattens_and_matches_nodes() {
        let text = "
/**:
  ros__parameters:
    mean_k: 10
filter:
  ros__parameters:
    leaf_size: 0.05
/barn/filter:
  ros__parameters:
    voxel:
      leaf: 1
/barn/*:
  ros__parameters:
    chain: [voxel_grid]
";
        let file = ParamsFile::parse(Path::new("p.yaml"), text).expect("parses");
        let names: Vec<&str> = file.nodes.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["/**", "/filter", "/barn/filter", "/barn/*"]);
        assert_eq!(file.nodes[2].1[0].0, "voxel.leaf");

        // /filter matches the root-namespace node only.
        let root = Params::resolve(
            &specs(),
            "/filter",
            "filter",
            std::slice::from_ref(&file),
            &[],
        )
        .expect("resolves");
        assert_eq!(root.f64("leaf_size"), Ok(0.05));
        assert_eq!(root.i64("mean_k"), Ok(10));
        // In /barn, `voxel.leaf` is not declared.
        let err = Params::resolve(&specs(), "/barn/filter", "filter", &[file], &[])
            .expect_err("voxel.leaf is unknown");
        assert!(matches!(err, ParamError::Unknown { ref name, .. } if name == "voxel.leaf"));
    }

    #[test]
    fn nested_namespaces_in_file() {
        let text = "barn:\n  filter:\n    ros__parameters:\n      mean_k: 5\n";
        let file = ParamsFile::parse(Path::new("p.yaml"), text).expect("parses");
        assert_eq!(file.nodes[0].0, "/barn/filter");
    }

    #[test]
    fn overrides_win_and_types_are_checked() {
        let overrides = [
            ParamOverride {
                node: None,
                name: "leaf_size".into(),
                value: ParamValue::Integer(1),
            },
            ParamOverride {
                node: Some("other".into()),
                name: "mean_k".into(),
                value: ParamValue::String("x".into()),
            },
            ParamOverride {
                node: None,
                name: "limits".into(),
                value: ParamValue::parse("[]").expect("parses"),
            },
        ];
        let p = Params::resolve(&specs(), "/filter", "filter", &[], &overrides).expect("ok");
        assert_eq!(p.f64("leaf_size"), Ok(1.0));
        assert_eq!(p.i64("mean_k"), Ok(60));
        assert_eq!(p.f64s("limits"), Ok(&[][..]));

        let bad = [ParamOverride {
            node: None,
            name: "mean_k".into(),
            value: ParamValue::Double(2.5),
        }];
        let err = Params::resolve(&specs(), "/filter", "filter", &[], &bad).expect_err("wrong");
        assert_eq!(
            err.to_string(),
            "parameter 'mean_k' has type integer, got double 2.5 (from -p)"
        );
    }

    #[test]
    fn ranges_refuse_values_outside() {
        let specs = vec![
            ParamSpec::new("p", ParamValue::Double(0.5), "").double_range(0.0, 1.0),
            ParamSpec::new("k", ParamValue::Integer(3), "").integer_range(1, 10),
        ];
        let ok = |name: &str, v: ParamValue| {
            let mut p = Params::resolve(&specs, "/n", "n", &[], &[]).expect("defaults");
            p.set(name, v)?;
            p.check_ranges()
        };
        assert!(ok("p", ParamValue::Double(0.0)).is_ok());
        assert!(ok("p", ParamValue::Double(1.0)).is_ok());
        assert!(ok("p", ParamValue::Integer(1)).is_ok());
        assert!(ok("k", ParamValue::Integer(10)).is_ok());
        assert_eq!(
            ok("p", ParamValue::Double(1.5))
                .expect_err("outside")
                .to_string(),
            "parameter 'p' must be in [0.0, 1.0], got 1.5"
        );
        assert!(ok("p", ParamValue::Double(f64::NAN)).is_err());
        assert_eq!(
            ok("k", ParamValue::Integer(0))
                .expect_err("outside")
                .to_string(),
            "parameter 'k' must be in [1, 10], got 0"
        );
        let over = [ParamOverride {
            node: None,
            name: "k".into(),
            value: ParamValue::Integer(11),
        }];
        let p = Params::resolve(&specs, "/n", "n", &[], &over).expect("types fit");
        assert!(p.check_ranges().is_err());
    }

    #[test]
    fn wildcards() {
        assert!(pattern_matches("/**", "/a/b/c"));
        assert!(pattern_matches("/**", "/c"));
        assert!(pattern_matches("/**/c", "/a/b/c"));
        assert!(pattern_matches("/**/c", "/c"));
        assert!(pattern_matches("/a/*", "/a/b"));
        assert!(!pattern_matches("/a/*", "/a/b/c"));
        assert!(!pattern_matches("/filter", "/barn/filter"));
    }

    #[test]
    fn bad_files_are_named() {
        for text in [
            "- 1\n- 2\n",
            "filter: 3\n",
            "filter:\n  ros__parameters:\n    a: ~\n",
            "a: [\n",
        ] {
            let err = ParamsFile::parse(Path::new("bad.yaml"), text).expect_err(text);
            assert!(
                err.to_string().starts_with("parameters file bad.yaml:"),
                "{err}"
            );
        }
    }
}
