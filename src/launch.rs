//! Launch files: the ROS 2 YAML launch format (`launch_yaml` + `launch_ros`), read and
//! run without ROS installed.
//!
//! A launch file is the one `ros2 launch livestock_perception FILE` reads once the package
//! is built with colcon:
//!
//! ```yaml
//! launch:
//! - arg: {name: "frames", default: "0", description: "frames to publish (0: forever)"}
//! - node:
//!     pkg: "livestock_perception"
//!     exec: "camera_driver"
//!     name: "camera_driver"
//!     namespace: "/barn"
//!     param:
//!     - {name: "frames", value: "$(var frames)"}
//! ```
//!
//! [`load`] reads a file into a [`Plan`]: the launch arguments' values and, for every
//! node, the program and argument vector `ros2 launch` would run, with the node's name,
//! namespace, parameters and remappings as `--ros-args` (see [`NodeSpec`]). [`run`] runs a
//! plan: one child process per node, each in its own process group, its output forwarded
//! line by line with a `[NAME] ` prefix, and everything stopped (SIGINT, then SIGKILL
//! after a grace period) on an interrupt or when a node dies.
//!
//! Supported: the actions `arg` (`name`, `default`, `description`, `choice`) and `node`
//! (`pkg`, `exec`, `name`, `namespace`, `exec_name`, `output`, `param` with `name`/`value`,
//! nested `param` and `from`, `remap`, `ros_args`, `args`, `env`, `if`, `unless`,
//! `on_exit: shutdown`); the
//! substitutions `$(var)`, `$(env)`, `$(optenv)`, `$(find-pkg-share)`,
//! `$(find-pkg-prefix)`, `$(dirname)` and `$(filename)`. Everything else is a clear error,
//! never silently ignored.
//!
//! As `launch_yaml` does, attributes are not type-coerced: a `default: 0` (a YAML integer)
//! is an error, because `ros2 launch` rejects it too; only a parameter's `value` may be
//! any scalar or a list of scalars.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use yaml_rust2::parser::{Event, MarkedEventReceiver, Parser};
use yaml_rust2::scanner::{Marker, TScalarStyle};
use yaml_rust2::Yaml;

/// The only package this launcher knows.
pub const PACKAGE: &str = "livestock_perception";
/// Overrides what `$(find-pkg-share livestock_perception)` gives.
pub const SHARE_ENV: &str = "LIVESTOCK_PERCEPTION_SHARE";
/// Overrides what `$(find-pkg-prefix livestock_perception)` gives.
pub const PREFIX_ENV: &str = "LIVESTOCK_PERCEPTION_PREFIX";
/// How long nodes get to exit after SIGINT before they are killed.
pub const DEFAULT_GRACE: Duration = Duration::from_secs(10);
/// How often the runner looks at its children.
const POLL: Duration = Duration::from_millis(20);
/// How long output of exited nodes may still be drained (grandchildren may hold the pipes).
const DRAIN: Duration = Duration::from_secs(2);

/// The `launch` binary's help text.
pub const USAGE: &str = "\
usage: launch FILE [--dry-run] [-s|--show-args] [--grace SECONDS] [NAME:=VALUE ...]
       launch livestock_perception FILE [options] [NAME:=VALUE ...]

Runs a ROS 2 YAML launch file (the format `ros2 launch` reads): every `node` entry
becomes a child process running the package's executable of that name, with its name,
namespace, parameters and remappings passed as --ros-args. Node output is forwarded
line by line, prefixed with [NAME]. Ctrl-C or SIGTERM stops every node: SIGINT, then
SIGKILL for those still running after the grace period. When a node dies (non-zero exit
status or killed by a signal), the others are stopped the same way.

  FILE               a .launch.yaml file; after the package name, a file in the
                     package's share directory or its launch_configs/
  NAME:=VALUE        set the launch argument NAME (see --show-args)
  --dry-run          print each node's command line, shell-quoted, and exit
  -s, --show-args    list the launch arguments the file declares, and exit
  --grace SECONDS    time nodes get to exit after SIGINT (default 10)
  -h, --help         print this text

A node's `exec` is looked up next to this program (with `pkg: livestock_perception`),
then on PATH; an `exec` holding a / is a path (absolute, or relative to the launch
file's directory), an extension of the ROS format.

$(find-pkg-share livestock_perception) is $LIVESTOCK_PERCEPTION_SHARE if set, else the
parent of the launch file's directory (the source tree or share/livestock_perception).

Exit status: 0 when every node exited with status 0 (by itself, or on Ctrl-C), 1 when a
node died or had to be killed, 2 for a bad command line or launch file.
";

// ---------------------------------------------------------------------------------------
// Errors

/// What is wrong with a launch file (or the launch arguments given for it): one line,
/// naming the file, the line and the key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LaunchError {
    pub file: Option<String>,
    pub line: Option<usize>,
    pub message: String,
}

impl LaunchError {
    fn at(line: usize, message: impl Into<String>) -> LaunchError {
        LaunchError {
            file: None,
            line: Some(line),
            message: message.into(),
        }
    }

    fn general(message: impl Into<String>) -> LaunchError {
        LaunchError {
            file: None,
            line: None,
            message: message.into(),
        }
    }

    fn in_file(mut self, file: &Path) -> LaunchError {
        self.file = Some(file.display().to_string());
        self
    }
}

impl fmt::Display for LaunchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.file, self.line) {
            (Some(file), Some(line)) => write!(f, "{file}:{line}: {}", self.message),
            (Some(file), None) => write!(f, "{file}: {}", self.message),
            (None, Some(line)) => write!(f, "line {line}: {}", self.message),
            (None, None) => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for LaunchError {}

// ---------------------------------------------------------------------------------------
// Command line

/// What the `launch` command line asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum CliAction {
    Help,
    Launch(Cli),
}

/// `launch [PACKAGE] FILE [options] [NAME:=VALUE ...]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Cli {
    /// `Some` for the `ros2 launch PACKAGE FILE` form.
    pub package: Option<String>,
    pub file: PathBuf,
    pub dry_run: bool,
    pub show_args: bool,
    pub grace: Duration,
    /// `NAME:=VALUE`, in order (the last one for a name wins).
    pub overrides: Vec<(String, String)>,
}

/// Reads the `launch` command line (without the program name).
pub fn parse_cli<I, S>(args: I) -> Result<CliAction, String>
where
    I: IntoIterator<Item = S>,
    S: Into<String>,
{
    let mut positional = Vec::new();
    let mut cli = Cli {
        package: None,
        file: PathBuf::new(),
        dry_run: false,
        show_args: false,
        grace: DEFAULT_GRACE,
        overrides: Vec::new(),
    };
    let mut it = args.into_iter().map(Into::into);
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "-h" | "--help" => return Ok(CliAction::Help),
            "--dry-run" => cli.dry_run = true,
            "-s" | "--show-args" | "--show-arguments" => cli.show_args = true,
            "--grace" => {
                let v = it.next().ok_or("--grace needs a number of seconds")?;
                cli.grace = parse_grace(&v)?;
            }
            _ if arg.starts_with("--grace=") => cli.grace = parse_grace(&arg["--grace=".len()..])?,
            _ if arg.starts_with('-') && arg.len() > 1 && !arg.contains(":=") => {
                return Err(format!("unknown option '{arg}'"));
            }
            _ => match arg.split_once(":=") {
                Some((name, value)) => {
                    if name.is_empty() {
                        return Err(format!("'{arg}' names no launch argument (NAME:=VALUE)"));
                    }
                    cli.overrides.push((name.to_string(), value.to_string()));
                }
                None => positional.push(arg),
            },
        }
    }
    match positional.len() {
        0 => return Err("no launch file given".into()),
        1 => cli.file = PathBuf::from(&positional[0]),
        2 => {
            cli.package = Some(positional[0].clone());
            cli.file = PathBuf::from(&positional[1]);
        }
        _ => {
            return Err(format!(
                "too many arguments: {} (launch arguments are NAME:=VALUE)",
                positional[2..].join(" ")
            ))
        }
    }
    Ok(CliAction::Launch(cli))
}

fn parse_grace(text: &str) -> Result<Duration, String> {
    text.parse::<f64>()
        .ok()
        .filter(|s| s.is_finite() && *s >= 0.0)
        .map(Duration::from_secs_f64)
        .ok_or_else(|| format!("--grace: '{text}' is not a number of seconds"))
}

impl Cli {
    /// The launch file to read: [`Cli::file`] itself, or for the `PACKAGE FILE` form the
    /// file in the package's share directory ([`Context::package_share`]).
    pub fn launch_file(&self, ctx: &Context) -> Result<PathBuf, String> {
        let Some(pkg) = &self.package else {
            return Ok(self.file.clone());
        };
        if pkg != PACKAGE {
            return Err(format!(
                "package '{pkg}' is not known here: this launcher runs {PACKAGE}'s launch files"
            ));
        }
        let share = ctx
            .package_share()
            .ok_or_else(|| format!("cannot find {PACKAGE}'s share directory: set {SHARE_ENV}"))?;
        if self.file.is_absolute() || self.file.components().count() > 1 {
            return Ok(share.join(&self.file));
        }
        ["launch_configs", "launch", ""]
            .iter()
            .map(|dir| share.join(dir).join(&self.file))
            .find(|p| p.is_file())
            .ok_or_else(|| {
                format!(
                    "no launch file '{}' in {} (launch_configs/ or launch/)",
                    self.file.display(),
                    share.display()
                )
            })
    }
}

// ---------------------------------------------------------------------------------------
// Where things are

/// What a launch file is read against: the environment, and where the package's
/// executables are.
#[derive(Debug, Clone, Default)]
pub struct Context {
    /// Environment variables, for `$(env)` and `PATH`.
    pub env: BTreeMap<String, String>,
    /// The folder of the `launch` executable, where the package's other executables are.
    pub exe_dir: Option<PathBuf>,
}

impl Context {
    /// This process's environment and executable.
    pub fn from_process() -> Context {
        Context {
            env: std::env::vars_os()
                .filter_map(|(k, v)| Some((k.into_string().ok()?, v.into_string().ok()?)))
                .collect(),
            exe_dir: std::env::current_exe()
                .ok()
                .and_then(|p| p.parent().map(Path::to_path_buf)),
        }
    }

    fn env_var(&self, name: &str) -> Option<&str> {
        self.env
            .get(name)
            .map(String::as_str)
            .filter(|v| !v.is_empty())
    }

    /// The package's share directory without a launch file at hand: `$SHARE_ENV`, else
    /// `share/livestock_perception` of a colcon install holding this executable (in
    /// `lib/livestock_perception/`), else the source tree this program was built from.
    pub fn package_share(&self) -> Option<PathBuf> {
        if let Some(share) = self.env_var(SHARE_ENV) {
            return Some(PathBuf::from(share));
        }
        if let Some(exe_dir) = &self.exe_dir {
            if let Some(prefix) = exe_dir.parent().and_then(Path::parent) {
                let share = prefix.join("share").join(PACKAGE);
                if share.is_dir() {
                    return Some(share);
                }
            }
        }
        let source = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        source.is_dir().then_some(source)
    }

    /// `$(find-pkg-share livestock_perception)` for the launch file `file` (absolute).
    pub fn share_for(&self, file: &Path) -> PathBuf {
        if let Some(share) = self.env_var(SHARE_ENV) {
            return PathBuf::from(share);
        }
        let dir = file.parent().unwrap_or(Path::new("/"));
        dir.parent().unwrap_or(dir).to_path_buf()
    }

    /// `$(find-pkg-prefix livestock_perception)`: `$PREFIX_ENV`, else the install prefix
    /// when the share directory is `PREFIX/share/livestock_perception`, else the share
    /// directory itself (the source tree).
    pub fn prefix_for(&self, file: &Path) -> PathBuf {
        if let Some(prefix) = self.env_var(PREFIX_ENV) {
            return PathBuf::from(prefix);
        }
        let share = self.share_for(file);
        let installed = share.file_name().is_some_and(|n| n == PACKAGE)
            && share
                .parent()
                .and_then(Path::file_name)
                .is_some_and(|n| n == "share");
        match share.parent().and_then(Path::parent) {
            Some(prefix) if installed => prefix.to_path_buf(),
            _ => share,
        }
    }

    /// Where the executable `exec` of a node is: a path (absolute, or relative to the
    /// launch file's folder `launch_dir`) as it is; a bare name next to the `launch`
    /// executable (for the package's own nodes), then on `PATH`.
    pub fn resolve_exec(&self, exec: &str, launch_dir: &Path, in_package: bool) -> Option<PathBuf> {
        if exec.contains('/') {
            let path = Path::new(exec);
            let path = if path.is_absolute() {
                path.to_path_buf()
            } else {
                launch_dir.join(path)
            };
            return is_executable(&path).then_some(path);
        }
        if in_package {
            if let Some(dir) = &self.exe_dir {
                let path = dir.join(exec);
                if is_executable(&path) {
                    return Some(path);
                }
            }
        }
        let path_var = self.env.get("PATH")?;
        std::env::split_paths(path_var)
            .map(|dir| dir.join(exec))
            .find(|p| is_executable(p))
    }
}

fn is_executable(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

// ---------------------------------------------------------------------------------------
// YAML with line numbers

/// A YAML node and the line it starts on.
#[derive(Debug, Clone)]
struct YNode {
    line: usize,
    value: YValue,
}

#[derive(Debug, Clone)]
enum YValue {
    Str(String),
    Int(i64),
    Real(String),
    Bool(bool),
    Null,
    Seq(Vec<YNode>),
    /// Entries in order: key, key line, value.
    Map(Vec<(String, usize, YNode)>),
}

impl YValue {
    fn kind(&self) -> &'static str {
        match self {
            YValue::Str(_) => "a string",
            YValue::Int(_) => "an integer",
            YValue::Real(_) => "a number",
            YValue::Bool(_) => "a boolean",
            YValue::Null => "empty",
            YValue::Seq(_) => "a list",
            YValue::Map(_) => "a mapping",
        }
    }

    fn scalar_text(&self) -> Option<String> {
        Some(match self {
            YValue::Str(s) | YValue::Real(s) => s.clone(),
            YValue::Int(i) => i.to_string(),
            YValue::Bool(b) => b.to_string(),
            YValue::Null => String::new(),
            YValue::Seq(_) | YValue::Map(_) => return None,
        })
    }
}

enum Frame {
    Seq {
        line: usize,
        anchor: usize,
        items: Vec<YNode>,
    },
    Map {
        line: usize,
        anchor: usize,
        entries: Vec<(String, usize, YNode)>,
        key: Option<(String, usize)>,
    },
}

/// Builds [`YNode`]s from yaml-rust2's parser events, keeping each node's line.
#[derive(Default)]
struct Loader {
    stack: Vec<Frame>,
    anchors: HashMap<usize, YNode>,
    docs: Vec<YNode>,
    error: Option<LaunchError>,
}

impl MarkedEventReceiver for Loader {
    fn on_event(&mut self, ev: Event, mark: Marker) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self.event(ev, mark) {
            self.error = Some(e);
        }
    }
}

impl Loader {
    fn event(&mut self, ev: Event, mark: Marker) -> Result<(), LaunchError> {
        let line = mark.line();
        match ev {
            Event::Scalar(text, style, anchor, tag) => {
                let value = scalar_value(text, style, tag.as_ref());
                self.finish(YNode { line, value }, anchor)
            }
            Event::Alias(id) => {
                let node = self
                    .anchors
                    .get(&id)
                    .cloned()
                    .ok_or_else(|| LaunchError::at(line, "malformed YAML: unknown alias"))?;
                self.finish(YNode { line, ..node }, 0)
            }
            Event::SequenceStart(anchor, _) => {
                self.stack.push(Frame::Seq {
                    line,
                    anchor,
                    items: Vec::new(),
                });
                Ok(())
            }
            Event::MappingStart(anchor, _) => {
                self.stack.push(Frame::Map {
                    line,
                    anchor,
                    entries: Vec::new(),
                    key: None,
                });
                Ok(())
            }
            Event::SequenceEnd | Event::MappingEnd => match self.stack.pop() {
                Some(Frame::Seq {
                    line,
                    anchor,
                    items,
                }) => self.finish(
                    YNode {
                        line,
                        value: YValue::Seq(items),
                    },
                    anchor,
                ),
                Some(Frame::Map {
                    line,
                    anchor,
                    entries,
                    ..
                }) => self.finish(
                    YNode {
                        line,
                        value: YValue::Map(entries),
                    },
                    anchor,
                ),
                None => Err(LaunchError::at(
                    line,
                    "malformed YAML: unbalanced collection",
                )),
            },
            Event::Nothing
            | Event::StreamStart
            | Event::StreamEnd
            | Event::DocumentStart
            | Event::DocumentEnd => Ok(()),
        }
    }

    fn finish(&mut self, node: YNode, anchor: usize) -> Result<(), LaunchError> {
        if anchor > 0 {
            self.anchors.insert(anchor, node.clone());
        }
        match self.stack.last_mut() {
            None => self.docs.push(node),
            Some(Frame::Seq { items, .. }) => items.push(node),
            Some(Frame::Map { entries, key, .. }) => match key.take() {
                None => {
                    let text = node.value.scalar_text().ok_or_else(|| {
                        LaunchError::at(node.line, "a mapping key must be a plain name")
                    })?;
                    *key = Some((text, node.line));
                }
                Some((k, key_line)) => {
                    if entries.iter().any(|(e, _, _)| *e == k) {
                        return Err(LaunchError::at(key_line, format!("duplicate key `{k}`")));
                    }
                    entries.push((k, key_line, node));
                }
            },
        }
        Ok(())
    }
}

fn scalar_value(
    text: String,
    style: TScalarStyle,
    tag: Option<&yaml_rust2::parser::Tag>,
) -> YValue {
    if style != TScalarStyle::Plain {
        return YValue::Str(text);
    }
    if let Some(tag) = tag {
        if tag.handle == "tag:yaml.org,2002:" && tag.suffix == "str" {
            return YValue::Str(text);
        }
    }
    // PyYAML (what `ros2 launch` reads files with) follows YAML 1.1 here.
    if matches!(text.as_str(), "yes" | "Yes" | "YES" | "on" | "On" | "ON") {
        return YValue::Bool(true);
    }
    if matches!(text.as_str(), "no" | "No" | "NO" | "off" | "Off" | "OFF") {
        return YValue::Bool(false);
    }
    match Yaml::from_str(&text) {
        Yaml::Integer(i) => YValue::Int(i),
        Yaml::Real(r) => YValue::Real(r),
        Yaml::Boolean(b) => YValue::Bool(b),
        Yaml::Null => YValue::Null,
        _ => YValue::Str(text),
    }
}

fn load_yaml(text: &str) -> Result<YNode, LaunchError> {
    let mut loader = Loader::default();
    let mut parser = Parser::new_from_str(text);
    parser.load(&mut loader, true).map_err(|e| {
        LaunchError::at(
            e.marker().line(),
            format!(
                "malformed YAML: {} (column {})",
                e.info(),
                e.marker().col() + 1
            ),
        )
    })?;
    if let Some(e) = loader.error {
        return Err(e);
    }
    let mut docs = loader.docs.into_iter();
    match (docs.next(), docs.next()) {
        (None, _) => Err(LaunchError::general(
            "the file is empty (expected `launch:` and a list of actions)",
        )),
        (Some(doc), None) => Ok(doc),
        (Some(_), Some(second)) => Err(LaunchError::at(
            second.line,
            "more than one YAML document (expected one `launch:`)",
        )),
    }
}

// ---------------------------------------------------------------------------------------
// Substitutions

#[derive(Debug, Clone, PartialEq)]
enum Seg {
    Text(String),
    Sub { name: String, args: Vec<Vec<Seg>> },
}

/// A string attribute with its substitutions, and the line it is on.
#[derive(Debug, Clone)]
struct Tmpl {
    segs: Vec<Seg>,
    line: usize,
}

fn parse_template(text: &str, line: usize) -> Result<Tmpl, LaunchError> {
    let chars: Vec<char> = text.chars().collect();
    let mut pos = 0;
    let mut segs = Vec::new();
    let mut lit = String::new();
    while pos < chars.len() {
        if chars[pos] == '$' && chars.get(pos + 1) == Some(&'(') {
            flush_text(&mut lit, &mut segs);
            pos += 2;
            segs.push(parse_sub(&chars, &mut pos).map_err(|m| LaunchError::at(line, m))?);
        } else {
            lit.push(chars[pos]);
            pos += 1;
        }
    }
    flush_text(&mut lit, &mut segs);
    Ok(Tmpl { segs, line })
}

fn flush_text(lit: &mut String, segs: &mut Vec<Seg>) {
    if !lit.is_empty() {
        segs.push(Seg::Text(std::mem::take(lit)));
    }
}

/// Parses a substitution after its `$(`, through its `)`.
fn parse_sub(chars: &[char], pos: &mut usize) -> Result<Seg, String> {
    let start = *pos;
    while *pos < chars.len()
        && (chars[*pos].is_ascii_alphanumeric() || matches!(chars[*pos], '-' | '_'))
    {
        *pos += 1;
    }
    let name: String = chars[start..*pos].iter().collect();
    let rest: String = chars[start.saturating_sub(2)..].iter().collect();
    if name.is_empty() {
        return Err(format!(
            "`$(` must start a substitution such as $(var NAME): '{rest}'"
        ));
    }
    let mut args = Vec::new();
    loop {
        while *pos < chars.len() && matches!(chars[*pos], ' ' | '\t') {
            *pos += 1;
        }
        match chars.get(*pos) {
            None => return Err(format!("unterminated substitution '{rest}' (missing `)`)")),
            Some(')') => {
                *pos += 1;
                return Ok(Seg::Sub { name, args });
            }
            Some(_) if args.is_empty() && *pos == start + name.chars().count() => {
                return Err(format!("bad substitution name in '{rest}'"));
            }
            Some(_) => args.push(parse_sub_arg(chars, pos, &rest)?),
        }
    }
}

/// One argument of a substitution: up to an unquoted blank or `)`.
fn parse_sub_arg(chars: &[char], pos: &mut usize, whole: &str) -> Result<Vec<Seg>, String> {
    let mut segs = Vec::new();
    let mut lit = String::new();
    let mut quote: Option<char> = None;
    loop {
        let Some(&c) = chars.get(*pos) else {
            return Err(match quote {
                Some(q) => format!("unterminated {q}quote{q} in '{whole}'"),
                None => format!("unterminated substitution '{whole}' (missing `)`)"),
            });
        };
        if quote.is_none() && matches!(c, ' ' | '\t' | ')') {
            break;
        }
        if c == '$' && chars.get(*pos + 1) == Some(&'(') {
            flush_text(&mut lit, &mut segs);
            *pos += 2;
            segs.push(parse_sub(chars, pos)?);
            continue;
        }
        *pos += 1;
        match quote {
            Some(q) if c == q => quote = None,
            None if matches!(c, '\'' | '"') => quote = Some(c),
            _ => lit.push(c),
        }
    }
    flush_text(&mut lit, &mut segs);
    Ok(segs)
}

/// What substitutions are evaluated against.
struct Scope<'a> {
    ctx: &'a Context,
    /// The launch file, absolute.
    file: &'a Path,
    vars: &'a BTreeMap<String, String>,
}

const SUBSTITUTIONS: &str = "var, env, optenv, find-pkg-share, find-pkg-prefix, dirname, filename";

impl Scope<'_> {
    fn eval(&self, t: &Tmpl) -> Result<String, LaunchError> {
        self.eval_segs(&t.segs)
            .map_err(|m| LaunchError::at(t.line, m))
    }

    fn eval_segs(&self, segs: &[Seg]) -> Result<String, String> {
        let mut out = String::new();
        for seg in segs {
            match seg {
                Seg::Text(t) => out.push_str(t),
                Seg::Sub { name, args } => out.push_str(&self.eval_sub(name, args)?),
            }
        }
        Ok(out)
    }

    fn eval_sub(&self, name: &str, args: &[Vec<Seg>]) -> Result<String, String> {
        let args = args
            .iter()
            .map(|a| self.eval_segs(a))
            .collect::<Result<Vec<_>, _>>()?;
        let arity = |range: std::ops::RangeInclusive<usize>, form: &str| {
            if range.contains(&args.len()) {
                Ok(())
            } else {
                Err(format!(
                    "$({name}) takes {form}, got {} argument(s): $({name} {})",
                    args.len(),
                    args.join(" ")
                ))
            }
        };
        match name {
            "var" => {
                arity(1..=1, "one argument, $(var NAME)")?;
                self.vars.get(&args[0]).cloned().ok_or_else(|| {
                    format!(
                        "$(var {0}): no launch argument `{0}` is declared before this line",
                        args[0]
                    )
                })
            }
            "env" | "optenv" => {
                arity(1..=2, "$(env NAME) or $(env NAME DEFAULT)")?;
                match (self.ctx.env.get(&args[0]), args.get(1)) {
                    (Some(v), _) => Ok(v.clone()),
                    (None, Some(default)) => Ok(default.clone()),
                    (None, None) if name == "optenv" => Ok(String::new()),
                    (None, None) => Err(format!(
                        "$(env {0}): environment variable `{0}` is not set (give a default: $(env {0} DEFAULT))",
                        args[0]
                    )),
                }
            }
            "find-pkg-share" | "find-pkg-prefix" => {
                arity(1..=1, "one argument, the package")?;
                if args[0] != PACKAGE {
                    return Err(format!(
                        "$({name} {}): package `{}` is not known here (only {PACKAGE})",
                        args[0], args[0]
                    ));
                }
                let dir = if name == "find-pkg-share" {
                    self.ctx.share_for(self.file)
                } else {
                    self.ctx.prefix_for(self.file)
                };
                Ok(dir.display().to_string())
            }
            "dirname" => {
                arity(0..=0, "no arguments")?;
                Ok(self
                    .file
                    .parent()
                    .map(|d| d.display().to_string())
                    .unwrap_or_default())
            }
            "filename" => {
                arity(0..=0, "no arguments")?;
                Ok(self
                    .file
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default())
            }
            other => Err(format!(
                "unknown substitution `$({other})` (supported: {SUBSTITUTIONS})"
            )),
        }
    }

    /// A command-line attribute (`args`, `ros_args`) as words: the literal text split as a
    /// shell would (blanks, quotes, backslashes), what substitutions give kept whole.
    fn eval_cmdline(&self, t: &Tmpl) -> Result<Vec<String>, LaunchError> {
        let mut words = Vec::new();
        let mut cur = String::new();
        let mut in_word = false;
        let mut quote: Option<char> = None;
        for seg in &t.segs {
            let text = match seg {
                Seg::Sub { name, args } => {
                    cur.push_str(
                        &self
                            .eval_sub(name, args)
                            .map_err(|m| LaunchError::at(t.line, m))?,
                    );
                    in_word = true;
                    continue;
                }
                Seg::Text(text) => text,
            };
            let mut chars = text.chars().peekable();
            while let Some(c) = chars.next() {
                match quote {
                    Some('\'') if c == '\'' => quote = None,
                    Some('"') if c == '"' => quote = None,
                    Some('"') if c == '\\' => match chars.peek() {
                        Some(&n) if matches!(n, '"' | '\\' | '$' | '`') => {
                            cur.push(n);
                            chars.next();
                        }
                        _ => cur.push('\\'),
                    },
                    Some(_) => cur.push(c),
                    None if c.is_whitespace() => {
                        if in_word {
                            words.push(std::mem::take(&mut cur));
                            in_word = false;
                        }
                    }
                    None if c == '\'' || c == '"' => {
                        quote = Some(c);
                        in_word = true;
                    }
                    None if c == '\\' => {
                        if let Some(n) = chars.next() {
                            cur.push(n);
                        }
                        in_word = true;
                    }
                    None => {
                        cur.push(c);
                        in_word = true;
                    }
                }
            }
        }
        if let Some(q) = quote {
            return Err(LaunchError::at(t.line, format!("unterminated {q}quote{q}")));
        }
        if in_word {
            words.push(cur);
        }
        Ok(words)
    }
}

// ---------------------------------------------------------------------------------------
// The launch file's structure

/// A launch argument a file declares.
#[derive(Debug, Clone)]
pub struct ArgDecl {
    pub name: String,
    /// The default as written (before substitution).
    pub default: Option<String>,
    pub description: Option<String>,
    /// The values it may take (`choice` entries); empty: any.
    pub choices: Vec<String>,
    pub line: usize,
    default_tmpl: Option<Tmpl>,
}

#[derive(Debug, Clone)]
enum PVal {
    Str(Tmpl),
    Int(i64),
    Real(String),
    Bool(bool),
    StrList(Vec<Tmpl>),
    IntList(Vec<i64>),
    /// Numbers, as written (integers among doubles are written as integers).
    RealList(Vec<String>),
    BoolList(Vec<bool>),
}

#[derive(Debug, Clone)]
enum ParamDecl {
    /// `-p a.b.c:=value`: the name parts (nested `param` entries) and the value.
    Value { names: Vec<Tmpl>, value: PVal },
    /// `--params-file FILE`.
    File(Tmpl),
}

#[derive(Debug, Clone)]
struct NodeDecl {
    line: usize,
    pkg: Option<Tmpl>,
    exec: Tmpl,
    name: Option<Tmpl>,
    namespace: Option<Tmpl>,
    exec_name: Option<Tmpl>,
    params: Vec<ParamDecl>,
    remaps: Vec<(Tmpl, Tmpl)>,
    ros_args: Option<Tmpl>,
    args: Option<Tmpl>,
    env: Vec<(Tmpl, Tmpl)>,
    /// `if` (true) or `unless` (false), and the condition.
    condition: Option<(bool, Tmpl)>,
    /// `on_exit: shutdown`: when this node exits, stop the whole launch.
    shutdown_on_exit: bool,
}

#[derive(Debug, Clone)]
enum Action {
    Arg(ArgDecl),
    Node(Box<NodeDecl>),
}

/// Keys of `launch_ros`'s `node` (and `launch`'s `executable`) this launcher does not do.
const NODE_UNSUPPORTED: &[&str] = &[
    "cwd",
    "launch-prefix",
    "launch_prefix",
    "shell",
    "emulate_tty",
    "sigterm_timeout",
    "sigkill_timeout",
    "respawn",
    "respawn_delay",
    "respawn_max_retries",
    "node-name",
    "additional_env",
    "cmd",
];
const NODE_KEYS: &[&str] = &[
    "pkg",
    "exec",
    "name",
    "namespace",
    "exec_name",
    "output",
    "param",
    "remap",
    "ros_args",
    "args",
    "env",
    "if",
    "unless",
    "on_exit",
];
const OUTPUTS: &[&str] = &["screen", "log", "both", "own_log"];
/// `launch`/`launch_ros` actions this launcher does not do.
const ACTIONS_UNSUPPORTED: &[&str] = &[
    "executable",
    "include",
    "group",
    "let",
    "set_env",
    "unset_env",
    "append_env",
    "set_parameter",
    "set_remap",
    "push-ros-namespace",
    "push_ros_namespace",
    "pop-ros-namespace",
    "timer",
    "log",
    "load_composable_node",
    "node_container",
    "set_ros_log_dir",
    "shutdown",
];

/// The attributes of one entity (`node`, `arg`, a `param` or `remap` entry).
struct Attrs<'a> {
    what: String,
    line: usize,
    entries: &'a [(String, usize, YNode)],
}

impl<'a> Attrs<'a> {
    fn new(what: impl Into<String>, node: &'a YNode) -> Result<Attrs<'a>, LaunchError> {
        let what = what.into();
        match &node.value {
            YValue::Map(entries) => Ok(Attrs {
                what,
                line: node.line,
                entries,
            }),
            other => Err(LaunchError::at(
                node.line,
                format!("{what} must be a mapping of keys, got {}", other.kind()),
            )),
        }
    }

    /// Fails on the first key not in `known` (naming it), telling apart the ROS 2 launch
    /// keys this launcher does not support.
    fn check_keys(&self, known: &[&str], unsupported: &[&str]) -> Result<(), LaunchError> {
        for (key, line, _) in self.entries {
            if known.contains(&key.as_str()) {
                continue;
            }
            let message = if unsupported.contains(&key.as_str()) {
                format!(
                    "key `{key}` in {} is not supported by this launcher",
                    self.what
                )
            } else {
                format!(
                    "unknown key `{key}` in {} (known: {})",
                    self.what,
                    known.join(", ")
                )
            };
            return Err(LaunchError::at(*line, message));
        }
        Ok(())
    }

    fn get(&self, key: &str) -> Option<&'a YNode> {
        self.entries
            .iter()
            .find(|(k, _, _)| k == key)
            .map(|(_, _, v)| v)
    }

    /// The string `key`, if it is one (for naming the entity in messages).
    fn peek_string(&self, key: &str) -> Option<&'a str> {
        match &self.get(key)?.value {
            YValue::Str(s) => Some(s),
            _ => None,
        }
    }

    fn string(&self, key: &str) -> Result<Option<(String, usize)>, LaunchError> {
        let Some(node) = self.get(key) else {
            return Ok(None);
        };
        match &node.value {
            YValue::Str(s) => Ok(Some((s.clone(), node.line))),
            other => {
                let hint = match other.scalar_text() {
                    Some(text) if !matches!(other, YValue::Null) => {
                        format!("; quote it: \"{text}\"")
                    }
                    _ => String::new(),
                };
                Err(LaunchError::at(
                    node.line,
                    format!(
                        "`{key}` in {} must be a string, got {}{hint}",
                        self.what,
                        other.kind()
                    ),
                ))
            }
        }
    }

    fn required_string(&self, key: &str) -> Result<(String, usize), LaunchError> {
        self.string(key)?
            .ok_or_else(|| LaunchError::at(self.line, format!("{} has no `{key}`", self.what)))
    }

    fn template(&self, key: &str) -> Result<Option<Tmpl>, LaunchError> {
        match self.string(key)? {
            Some((text, line)) => Ok(Some(parse_template(&text, line)?)),
            None => Ok(None),
        }
    }

    fn required_template(&self, key: &str) -> Result<Tmpl, LaunchError> {
        let (text, line) = self.required_string(key)?;
        parse_template(&text, line)
    }

    /// A list of mappings (`param`, `remap`, `env`, `choice`).
    fn list(&self, key: &str) -> Result<Vec<&'a YNode>, LaunchError> {
        let Some(node) = self.get(key) else {
            return Ok(Vec::new());
        };
        match &node.value {
            YValue::Seq(items) if items.iter().all(|i| matches!(i.value, YValue::Map(_))) => {
                Ok(items.iter().collect())
            }
            other => Err(LaunchError::at(
                node.line,
                format!(
                    "`{key}` in {} must be a list of mappings (`- {{...}}`), got {}",
                    self.what,
                    if matches!(other, YValue::Seq(_)) {
                        "a list with other entries"
                    } else {
                        other.kind()
                    }
                ),
            )),
        }
    }
}

fn parse_actions(root: &YNode) -> Result<Vec<Action>, LaunchError> {
    let items = match &root.value {
        YValue::Map(entries) if entries.len() == 1 && entries[0].0 == "launch" => {
            match &entries[0].2.value {
                YValue::Seq(items) => items,
                YValue::Null => return Ok(Vec::new()),
                other => {
                    return Err(LaunchError::at(
                        entries[0].1,
                        format!("`launch` must be a list of actions, got {}", other.kind()),
                    ))
                }
            }
        }
        YValue::Map(entries) if !entries.is_empty() => {
            let (key, line, _) = entries
                .iter()
                .find(|(k, _, _)| k != "launch")
                .unwrap_or(&entries[0]);
            return Err(LaunchError::at(
                *line,
                format!("unexpected top-level key `{key}`: a launch file has one key, `launch`"),
            ));
        }
        _ => {
            return Err(LaunchError::at(
                root.line,
                "a launch file is a mapping with one key, `launch`",
            ))
        }
    };
    let mut actions = Vec::new();
    for item in items {
        let (kind, line, body) = match &item.value {
            YValue::Map(entries) if entries.len() == 1 => {
                let (k, l, v) = &entries[0];
                (k.as_str(), *l, v)
            }
            _ => {
                return Err(LaunchError::at(
                    item.line,
                    "each entry of `launch` must be one action, such as `- node: {...}`",
                ))
            }
        };
        match kind {
            "arg" => actions.push(Action::Arg(parse_arg(body, line)?)),
            "node" => actions.push(Action::Node(Box::new(parse_node(body, line)?))),
            _ if ACTIONS_UNSUPPORTED.contains(&kind) => {
                return Err(LaunchError::at(
                    line,
                    format!(
                        "action `{kind}` is not supported by this launcher (supported: arg, node)"
                    ),
                ))
            }
            _ => {
                return Err(LaunchError::at(
                    line,
                    format!("unknown action `{kind}` (supported: arg, node)"),
                ))
            }
        }
    }
    Ok(actions)
}

fn parse_arg(body: &YNode, line: usize) -> Result<ArgDecl, LaunchError> {
    let attrs = Attrs::new("`arg`", body)?;
    let attrs = Attrs {
        what: match attrs.peek_string("name") {
            Some(name) => format!("arg `{name}`"),
            None => attrs.what,
        },
        line,
        ..attrs
    };
    attrs.check_keys(
        &["name", "default", "description", "choice"],
        &["if", "unless"],
    )?;
    let (name, _) = attrs.required_string("name")?;
    let default = attrs.string("default")?;
    let mut choices = Vec::new();
    for entry in attrs.list("choice")? {
        let c = Attrs::new(format!("choice of arg `{name}`"), entry)?;
        c.check_keys(&["value"], &[])?;
        choices.push(c.required_string("value")?.0);
    }
    Ok(ArgDecl {
        default_tmpl: match &default {
            Some((text, line)) => Some(parse_template(text, *line)?),
            None => None,
        },
        default: default.map(|(t, _)| t),
        description: attrs.string("description")?.map(|(t, _)| t),
        choices,
        line: attrs.line,
        name,
    })
}

fn parse_node(body: &YNode, line: usize) -> Result<NodeDecl, LaunchError> {
    let attrs = Attrs::new("`node`", body)?;
    // Name the node in messages by what identifies it best.
    let label = match (attrs.peek_string("name"), attrs.peek_string("exec")) {
        (Some(n), _) | (None, Some(n)) => format!("node `{n}`"),
        (None, None) => "`node`".to_string(),
    };
    let attrs = Attrs {
        what: label.clone(),
        line,
        ..attrs
    };
    attrs.check_keys(NODE_KEYS, NODE_UNSUPPORTED)?;
    if let Some((output, line)) = attrs.string("output")? {
        if !OUTPUTS.contains(&output.as_str()) {
            return Err(LaunchError::at(
                line,
                format!(
                    "`output` of {label} is '{output}', not one of {}",
                    OUTPUTS.join(", ")
                ),
            ));
        }
    }
    let shutdown_on_exit = match attrs.string("on_exit")? {
        None => false,
        Some((v, _)) if v == "shutdown" => true,
        Some((v, line)) => {
            return Err(LaunchError::at(
                line,
                format!("`on_exit` of {label} is '{v}': only 'shutdown' is supported"),
            ))
        }
    };
    let mut params = Vec::new();
    for entry in attrs.list("param")? {
        parse_param(entry, &label, &[], &mut params)?;
    }
    let mut remaps = Vec::new();
    for entry in attrs.list("remap")? {
        let r = Attrs::new(format!("remap of {label}"), entry)?;
        r.check_keys(&["from", "to"], &[])?;
        remaps.push((r.required_template("from")?, r.required_template("to")?));
    }
    let mut env = Vec::new();
    for entry in attrs.list("env")? {
        let e = Attrs::new(format!("env of {label}"), entry)?;
        e.check_keys(&["name", "value"], &[])?;
        env.push((e.required_template("name")?, e.required_template("value")?));
    }
    let condition = match (attrs.template("if")?, attrs.template("unless")?) {
        (Some(_), Some(_)) => {
            return Err(LaunchError::at(
                attrs.line,
                format!("{label} has both `if` and `unless`"),
            ))
        }
        (Some(t), None) => Some((true, t)),
        (None, Some(t)) => Some((false, t)),
        (None, None) => None,
    };
    Ok(NodeDecl {
        line: attrs.line,
        pkg: attrs.template("pkg")?,
        exec: attrs.required_template("exec")?,
        name: attrs.template("name")?,
        namespace: attrs.template("namespace")?,
        exec_name: attrs.template("exec_name")?,
        params,
        remaps,
        ros_args: attrs.template("ros_args")?,
        args: attrs.template("args")?,
        env,
        condition,
        shutdown_on_exit,
    })
}

fn parse_param(
    entry: &YNode,
    node: &str,
    prefix: &[Tmpl],
    out: &mut Vec<ParamDecl>,
) -> Result<(), LaunchError> {
    let p = Attrs::new(format!("param of {node}"), entry)?;
    p.check_keys(
        &["name", "value", "from", "param"],
        &["type", "allow_substs"],
    )?;
    let from = p.template("from")?;
    let name = p.template("name")?;
    match (from, name) {
        (Some(_), Some(_)) => Err(LaunchError::at(
            p.line,
            format!("a param of {node} has both `name` and `from`: one or the other"),
        )),
        (Some(file), None) => {
            if !prefix.is_empty() || p.get("value").is_some() || p.get("param").is_some() {
                return Err(LaunchError::at(
                    p.line,
                    format!("a `from` param of {node} takes no `value` and cannot be nested"),
                ));
            }
            out.push(ParamDecl::File(file));
            Ok(())
        }
        (None, Some(name)) => {
            let (text, _) = p.required_string("name")?;
            let p = Attrs {
                what: format!("param `{text}` of {node}"),
                ..p
            };
            let mut names = prefix.to_vec();
            names.push(name);
            match (p.get("value"), p.get("param")) {
                (Some(_), Some(_)) => Err(LaunchError::at(
                    p.line,
                    format!("{} has both `value` and nested `param`", p.what),
                )),
                (Some(value), None) => {
                    let value = param_value(value, &p.what)?;
                    out.push(ParamDecl::Value { names, value });
                    Ok(())
                }
                (None, Some(_)) => {
                    for nested in p.list("param")? {
                        parse_param(nested, node, &names, out)?;
                    }
                    Ok(())
                }
                (None, None) => Err(LaunchError::at(
                    p.line,
                    format!("{} has no `value`", p.what),
                )),
            }
        }
        (None, None) => Err(LaunchError::at(
            p.line,
            format!("a param of {node} needs `name` and `value`, or `from` (a parameter file)"),
        )),
    }
}

fn param_value(node: &YNode, what: &str) -> Result<PVal, LaunchError> {
    let bad = |why: &str| LaunchError::at(node.line, format!("`value` of {what} {why}"));
    Ok(match &node.value {
        YValue::Str(s) => PVal::Str(parse_template(s, node.line)?),
        YValue::Int(i) => PVal::Int(*i),
        YValue::Real(r) => PVal::Real(r.clone()),
        YValue::Bool(b) => PVal::Bool(*b),
        YValue::Null => return Err(bad("is empty")),
        YValue::Map(_) => return Err(bad("is a mapping (use nested `param` entries)")),
        YValue::Seq(items) => {
            let kinds = items
                .iter()
                .map(|i| match i.value {
                    YValue::Str(_) => Some(0u8),
                    YValue::Int(_) => Some(1),
                    YValue::Real(_) => Some(2),
                    YValue::Bool(_) => Some(3),
                    _ => None,
                })
                .collect::<Option<Vec<u8>>>()
                .ok_or_else(|| bad("is a list with entries that are not scalars"))?;
            let numeric = kinds.iter().all(|k| *k == 1 || *k == 2);
            let all = |k: u8| kinds.iter().all(|x| *x == k);
            if items.is_empty() || all(0) {
                PVal::StrList(
                    items
                        .iter()
                        .map(|i| match &i.value {
                            YValue::Str(s) => parse_template(s, i.line),
                            _ => Err(bad("is a list of mixed types")),
                        })
                        .collect::<Result<_, _>>()?,
                )
            } else if all(1) {
                PVal::IntList(
                    items
                        .iter()
                        .filter_map(|i| match i.value {
                            YValue::Int(v) => Some(v),
                            _ => None,
                        })
                        .collect(),
                )
            } else if numeric {
                PVal::RealList(items.iter().filter_map(|i| i.value.scalar_text()).collect())
            } else if all(3) {
                PVal::BoolList(
                    items
                        .iter()
                        .filter_map(|i| match i.value {
                            YValue::Bool(b) => Some(b),
                            _ => None,
                        })
                        .collect(),
                )
            } else {
                return Err(bad(
                    "is a list of mixed types (a parameter array has one type)",
                ));
            }
        }
    })
}

/// Reads a launch file's structure and returns the launch arguments it declares, without
/// evaluating anything (for `--show-args`).
pub fn declared_args(file: &Path) -> Result<Vec<ArgDecl>, LaunchError> {
    let text = read_file(file)?;
    let actions = load_yaml(&text)
        .and_then(|root| parse_actions(&root))
        .map_err(|e| e.in_file(file))?;
    Ok(actions
        .into_iter()
        .filter_map(|a| match a {
            Action::Arg(a) => Some(a),
            Action::Node(_) => None,
        })
        .collect())
}

fn read_file(file: &Path) -> Result<String, LaunchError> {
    std::fs::read_to_string(file)
        .map_err(|e| LaunchError::general(format!("cannot read launch file: {e}")).in_file(file))
}

// ---------------------------------------------------------------------------------------
// The plan

/// One node as it will run.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeSpec {
    /// The prefix of its output lines and its name in launch's messages: `exec_name`, else
    /// the node name, else the executable's file name.
    pub label: String,
    /// `exec` as the file gives it (after substitution).
    pub exec: String,
    /// Where `exec` was found; `None` if nowhere.
    pub program: Option<PathBuf>,
    /// The arguments after the program: `args`, then `--ros-args` with `-r __node:=`,
    /// `-r __ns:=`, `-p name:=value` / `--params-file FILE` (in the file's order),
    /// `-r from:=to`, then `ros_args`.
    pub argv: Vec<String>,
    /// Environment variables set for this node (on top of launch's own).
    pub env: Vec<(String, String)>,
    /// The `--params-file` files.
    pub params_files: Vec<PathBuf>,
    /// The line of its `node:` entry.
    pub line: usize,
    /// `on_exit: shutdown`: the launch stops when this node exits.
    pub shutdown_on_exit: bool,
}

impl NodeSpec {
    /// The node's command line, shell-quoted: `NAME=VALUE ... PROGRAM ARGS...`.
    pub fn command_line(&self) -> String {
        let program = match &self.program {
            Some(p) => p.display().to_string(),
            None => self.exec.clone(),
        };
        self.env
            .iter()
            .map(|(k, v)| format!("{k}={}", shell_quote(v)))
            .chain(std::iter::once(shell_quote(&program)))
            .chain(self.argv.iter().map(|a| shell_quote(a)))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// A launch file, evaluated.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The launch file, absolute.
    pub file: PathBuf,
    /// Every launch argument and its value.
    pub args: Vec<(String, String)>,
    /// The nodes to run, in the file's order (those whose `if`/`unless` holds).
    pub nodes: Vec<NodeSpec>,
}

/// Reads and evaluates the launch file `file` with the launch arguments `overrides`.
pub fn load(
    file: &Path,
    overrides: &[(String, String)],
    ctx: &Context,
) -> Result<Plan, LaunchError> {
    let text = read_file(file)?;
    let abs = std::fs::canonicalize(file).unwrap_or_else(|_| file.to_path_buf());
    load_str(&text, &abs, overrides, ctx).map_err(|e| e.in_file(file))
}

/// Evaluates the launch file text `text` as if read from `file` (absolute; need not exist).
pub fn load_str(
    text: &str,
    file: &Path,
    overrides: &[(String, String)],
    ctx: &Context,
) -> Result<Plan, LaunchError> {
    let actions = parse_actions(&load_yaml(text)?)?;
    let declared: Vec<&ArgDecl> = actions
        .iter()
        .filter_map(|a| match a {
            Action::Arg(a) => Some(a),
            Action::Node(_) => None,
        })
        .collect();
    for (name, _) in overrides {
        if !declared.iter().any(|a| a.name == *name) {
            let names: Vec<&str> = declared.iter().map(|a| a.name.as_str()).collect();
            return Err(LaunchError::general(format!(
                "unknown launch argument `{name}` on the command line (this file declares: {})",
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            )));
        }
    }
    let given: BTreeMap<&str, &str> = overrides
        .iter()
        .map(|(k, v)| (k.as_str(), v.as_str()))
        .collect();
    let launch_dir = file.parent().unwrap_or(Path::new("/")).to_path_buf();
    let mut vars = BTreeMap::new();
    let mut args = Vec::new();
    let mut nodes = Vec::new();
    for action in &actions {
        let scope = Scope {
            ctx,
            file,
            vars: &vars,
        };
        match action {
            Action::Arg(a) => {
                let value = match (given.get(a.name.as_str()), &a.default_tmpl) {
                    (Some(v), _) => v.to_string(),
                    (None, Some(t)) => scope.eval(t)?,
                    (None, None) => {
                        return Err(LaunchError::at(
                            a.line,
                            format!(
                                "launch argument `{0}` has no default: pass {0}:=VALUE",
                                a.name
                            ),
                        ))
                    }
                };
                if !a.choices.is_empty() && !a.choices.contains(&value) {
                    return Err(LaunchError::at(
                        a.line,
                        format!(
                            "launch argument `{}` is '{value}', not one of: {}",
                            a.name,
                            a.choices.join(", ")
                        ),
                    ));
                }
                args.retain(|(n, _): &(String, String)| *n != a.name);
                args.push((a.name.clone(), value.clone()));
                vars.insert(a.name.clone(), value);
            }
            Action::Node(n) => {
                if let Some(spec) = eval_node(n, &scope, &launch_dir)? {
                    nodes.push(spec);
                }
            }
        }
    }
    Ok(Plan {
        file: file.to_path_buf(),
        args,
        nodes,
    })
}

fn eval_node(
    n: &NodeDecl,
    scope: &Scope,
    launch_dir: &Path,
) -> Result<Option<NodeSpec>, LaunchError> {
    if let Some((is_if, cond)) = &n.condition {
        let text = scope.eval(cond)?;
        let value = match text.trim().to_ascii_lowercase().as_str() {
            "true" | "1" => true,
            "false" | "0" => false,
            _ => {
                return Err(LaunchError::at(
                    cond.line,
                    format!(
                        "`{}` is '{text}', not true/false/1/0",
                        if *is_if { "if" } else { "unless" }
                    ),
                ))
            }
        };
        if value != *is_if {
            return Ok(None);
        }
    }
    let exec = scope.eval(&n.exec)?;
    if exec.is_empty() {
        return Err(LaunchError::at(n.exec.line, "`exec` is empty"));
    }
    let in_package = match &n.pkg {
        Some(t) => {
            let pkg = scope.eval(t)?;
            if pkg != PACKAGE {
                return Err(LaunchError::at(
                    t.line,
                    format!("node `{exec}`: package `{pkg}` is not {PACKAGE}, the only package this launcher runs"),
                ));
            }
            true
        }
        None => false,
    };
    let name = match &n.name {
        Some(t) => {
            let name = scope.eval(t)?;
            validate_node_name(&name).map_err(|m| LaunchError::at(t.line, m))?;
            Some(name)
        }
        None => None,
    };
    let namespace = match &n.namespace {
        Some(t) => {
            let ns = scope.eval(t)?;
            let ns = if ns.starts_with('/') {
                ns
            } else {
                format!("/{ns}")
            };
            validate_namespace(&ns).map_err(|m| LaunchError::at(t.line, m))?;
            Some(ns)
        }
        None => None,
    };
    let mut argv = match &n.args {
        Some(t) => scope.eval_cmdline(t)?,
        None => Vec::new(),
    };
    let mut ros = Vec::new();
    if let Some(name) = &name {
        ros.extend(["-r".to_string(), format!("__node:={name}")]);
    }
    if let Some(ns) = &namespace {
        ros.extend(["-r".to_string(), format!("__ns:={ns}")]);
    }
    let mut params_files = Vec::new();
    for p in &n.params {
        match p {
            ParamDecl::Value { names, value } => {
                let name = names
                    .iter()
                    .map(|t| scope.eval(t))
                    .collect::<Result<Vec<_>, _>>()?
                    .join(".");
                if name.is_empty() || name.split('.').any(str::is_empty) {
                    return Err(LaunchError::at(
                        names.last().map_or(n.line, |t| t.line),
                        format!("parameter name '{name}' is empty or has an empty part"),
                    ));
                }
                ros.extend([
                    "-p".to_string(),
                    format!("{name}:={}", render_value(value, scope)?),
                ]);
            }
            ParamDecl::File(t) => {
                let file = scope.eval(t)?;
                ros.extend(["--params-file".to_string(), file.clone()]);
                params_files.push(PathBuf::from(file));
            }
        }
    }
    for (from, to) in &n.remaps {
        let (f, t) = (scope.eval(from)?, scope.eval(to)?);
        if f.is_empty() || t.is_empty() {
            return Err(LaunchError::at(
                from.line,
                format!("remap '{f}' -> '{t}' has an empty name"),
            ));
        }
        ros.extend(["-r".to_string(), format!("{f}:={t}")]);
    }
    if let Some(t) = &n.ros_args {
        ros.extend(scope.eval_cmdline(t)?);
    }
    if !ros.is_empty() {
        argv.push("--ros-args".to_string());
        argv.extend(ros);
    }
    let env = n
        .env
        .iter()
        .map(|(k, v)| Ok((scope.eval(k)?, scope.eval(v)?)))
        .collect::<Result<Vec<_>, LaunchError>>()?;
    let label = match (&n.exec_name, &name) {
        (Some(t), _) => scope.eval(t)?,
        (None, Some(name)) => name.clone(),
        (None, None) => Path::new(&exec)
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_else(|| exec.clone()),
    };
    Ok(Some(NodeSpec {
        label,
        program: scope.ctx.resolve_exec(&exec, launch_dir, in_package),
        exec,
        argv,
        env,
        params_files,
        line: n.line,
        shutdown_on_exit: n.shutdown_on_exit,
    }))
}

fn render_value(value: &PVal, scope: &Scope) -> Result<String, LaunchError> {
    Ok(match value {
        PVal::Str(t) => scope.eval(t)?,
        PVal::Int(i) => i.to_string(),
        PVal::Real(r) => r.clone(),
        PVal::Bool(b) => b.to_string(),
        PVal::StrList(items) => {
            let items = items
                .iter()
                .map(|t| scope.eval(t).map(|s| yaml_flow_string(&s)))
                .collect::<Result<Vec<_>, _>>()?;
            format!("[{}]", items.join(", "))
        }
        PVal::IntList(items) => format!(
            "[{}]",
            items
                .iter()
                .map(i64::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
        PVal::RealList(items) => format!("[{}]", items.join(", ")),
        PVal::BoolList(items) => format!(
            "[{}]",
            items
                .iter()
                .map(bool::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    })
}

/// A string as an element of a YAML flow list that reads back as that string.
fn yaml_flow_string(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '/' | '-'))
        && !s.starts_with('-')
        && matches!(Yaml::from_str(s), Yaml::String(_))
        && !matches!(
            s.to_ascii_lowercase().as_str(),
            "yes" | "no" | "on" | "off" | "y" | "n"
        );
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "''"))
    }
}

fn validate_node_name(name: &str) -> Result<(), String> {
    let mut chars = name.chars();
    let ok = match chars.next() {
        Some(c) => {
            (c.is_ascii_alphabetic() || c == '_')
                && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
        }
        None => false,
    };
    if ok {
        Ok(())
    } else {
        Err(format!(
            "node name '{name}' is not valid (letters, digits and _, not starting with a digit)"
        ))
    }
}

fn validate_namespace(ns: &str) -> Result<(), String> {
    if ns == "/" {
        return Ok(());
    }
    let ok = !ns.ends_with('/')
        && ns[1..].split('/').all(|part| {
            let mut chars = part.chars();
            match chars.next() {
                Some(c) => {
                    (c.is_ascii_alphabetic() || c == '_')
                        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
                }
                None => false,
            }
        });
    if ok {
        Ok(())
    } else {
        Err(format!(
            "namespace '{ns}' is not valid (/-separated names of letters, digits and _)"
        ))
    }
}

/// `text` quoted for a POSIX shell, if it needs to be.
pub fn shell_quote(text: &str) -> String {
    let plain = !text.is_empty()
        && text
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_@%+=:,./-".contains(c));
    if plain {
        text.to_string()
    } else {
        format!("'{}'", text.replace('\'', "'\\''"))
    }
}

// ---------------------------------------------------------------------------------------
// Running

struct Proc<'a> {
    spec: &'a NodeSpec,
    child: Child,
    done: bool,
    readers: Vec<JoinHandle<()>>,
}

fn say(message: &str) {
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "[launch] {message}");
    let _ = err.flush();
}

fn describe(status: &ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exit status {code}"),
        (None, Some(sig)) => format!("killed by signal {sig}"),
        (None, None) => status.to_string(),
    }
}

/// Sends `signal` (a name, `INT`, `KILL`) to the process group of `pid` (each node leads
/// its own), falling back to the process itself.
fn send_signal(pid: u32, signal: &str) -> bool {
    let kill = |target: &str| {
        Command::new("kill")
            .args(["-s", signal, "--", target])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    kill(&format!("-{pid}")) || kill(&pid.to_string())
}

/// Forwards `source` line by line to stdout or stderr, each line prefixed `[label] `.
fn forward(
    source: impl Read + Send + 'static,
    label: String,
    to_stderr: bool,
) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new()
        .name(format!("{label}-out"))
        .spawn(move || {
            let mut reader = BufReader::new(source);
            let mut buf = Vec::new();
            loop {
                buf.clear();
                match reader.read_until(b'\n', &mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {}
                }
                while matches!(buf.last(), Some(b'\n' | b'\r')) {
                    buf.pop();
                }
                let line = format!("[{label}] {}\n", String::from_utf8_lossy(&buf));
                // A closed stdout must not stop the draining (the node would block).
                if to_stderr {
                    let mut err = std::io::stderr().lock();
                    let _ = err.write_all(line.as_bytes()).and_then(|_| err.flush());
                } else {
                    let mut out = std::io::stdout().lock();
                    let _ = out.write_all(line.as_bytes()).and_then(|_| out.flush());
                }
            }
        })
}

fn spawn<'a>(spec: &'a NodeSpec, program: &Path) -> std::io::Result<Proc<'a>> {
    let mut child = Command::new(program)
        .args(&spec.argv)
        .envs(spec.env.iter().map(|(k, v)| (k, v)))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()?;
    let mut readers = Vec::new();
    let streams = [
        child
            .stdout
            .take()
            .map(|s| Box::new(s) as Box<dyn Read + Send>),
        child
            .stderr
            .take()
            .map(|s| Box::new(s) as Box<dyn Read + Send>),
    ];
    for (stream, to_stderr) in streams.into_iter().zip([false, true]) {
        let Some(stream) = stream else { continue };
        match forward(stream, spec.label.clone(), to_stderr) {
            Ok(reader) => readers.push(reader),
            Err(e) => {
                // Not left running unwatched.
                let _ = child.kill();
                let _ = child.wait();
                return Err(e);
            }
        }
    }
    Ok(Proc {
        spec,
        child,
        done: false,
        readers,
    })
}

/// Runs every node of `plan` until all have exited; returns launch's exit status (see
/// [`USAGE`]). A message on `interrupts` (Ctrl-C, SIGTERM) stops them: SIGINT to each
/// node's process group, SIGKILL to those still running after `grace`; a second message
/// kills at once. When a node dies, the others are stopped the same way.
pub fn run(plan: &Plan, grace: Duration, interrupts: &Receiver<()>) -> u8 {
    let mut missing = false;
    for spec in &plan.nodes {
        if spec.program.is_none() {
            say(&format!(
                "{}:{}: executable `{}` of node `{}` not found ({})",
                plan.file.display(),
                spec.line,
                spec.exec,
                spec.label,
                if spec.exec.contains('/') {
                    "no such executable file".to_string()
                } else {
                    "not next to launch, nor on PATH".to_string()
                }
            ));
            missing = true;
        }
        for f in &spec.params_files {
            if !f.is_file() {
                say(&format!(
                    "warning: parameter file {} of {} does not exist",
                    f.display(),
                    spec.label
                ));
            }
        }
    }
    if missing {
        return 2;
    }
    if plan.nodes.is_empty() {
        say("no nodes to run");
        return 0;
    }
    let mut procs: Vec<Proc> = Vec::new();
    let mut code = 0u8;
    let mut stop_at: Option<Instant> = None;
    let mut killed = false;
    for spec in &plan.nodes {
        let Some(program) = &spec.program else {
            continue;
        };
        match spawn(spec, program) {
            Ok(p) => {
                say(&format!("{} started (pid {})", spec.label, p.child.id()));
                procs.push(p);
            }
            Err(e) => {
                say(&format!(
                    "cannot start {} ({}): {e}",
                    spec.label,
                    program.display()
                ));
                code = 2;
                break;
            }
        }
    }
    let mut want_stop = code != 0;
    loop {
        for p in procs.iter_mut().filter(|p| !p.done) {
            let status = match p.child.try_wait() {
                Ok(Some(status)) => status,
                Ok(None) => continue,
                Err(e) => {
                    say(&format!("cannot wait for {}: {e}", p.spec.label));
                    p.done = true;
                    code = code.max(1);
                    continue;
                }
            };
            p.done = true;
            let label = &p.spec.label;
            if stop_at.is_none() {
                if status.success() {
                    say(&format!("{label} finished ({})", describe(&status)));
                    if p.spec.shutdown_on_exit {
                        say(&format!("{label} has on_exit: shutdown"));
                        want_stop = true;
                    }
                } else {
                    say(&format!("{label} died ({})", describe(&status)));
                    code = code.max(1);
                    want_stop = true;
                }
            } else if status.success() || matches!(status.signal(), Some(2 | 15)) {
                say(&format!("{label} stopped ({})", describe(&status)));
            } else {
                say(&format!("{label} stopped badly ({})", describe(&status)));
                code = code.max(1);
            }
        }
        let running: Vec<usize> = (0..procs.len()).filter(|i| !procs[*i].done).collect();
        if running.is_empty() {
            break;
        }
        if want_stop && stop_at.is_none() {
            say(&format!("stopping {} node(s)", running.len()));
            for i in &running {
                send_signal(procs[*i].child.id(), "INT");
            }
            stop_at = Some(Instant::now() + grace);
        }
        match interrupts.recv_timeout(POLL) {
            Ok(()) if stop_at.is_none() => {
                say("interrupted");
                want_stop = true;
                continue;
            }
            Ok(()) if !killed => {
                say("interrupted again: killing every node");
                kill_all(&mut procs);
                killed = true;
                code = code.max(1);
            }
            Ok(()) | Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => std::thread::sleep(POLL),
        }
        if let Some(deadline) = stop_at {
            if !killed && Instant::now() >= deadline {
                for p in procs.iter().filter(|p| !p.done) {
                    say(&format!(
                        "{} did not exit within {:.1} s of SIGINT: killing it",
                        p.spec.label,
                        grace.as_secs_f64()
                    ));
                }
                kill_all(&mut procs);
                killed = true;
                code = code.max(1);
            }
        }
    }
    let drain_until = Instant::now() + DRAIN;
    for p in procs {
        for r in p.readers {
            while !r.is_finished() && Instant::now() < drain_until {
                std::thread::sleep(Duration::from_millis(5));
            }
            if r.is_finished() {
                let _ = r.join();
            }
        }
    }
    code
}

fn kill_all(procs: &mut [Proc]) {
    for p in procs.iter_mut().filter(|p| !p.done) {
        if !send_signal(p.child.id(), "KILL") {
            let _ = p.child.kill();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node::args as ros_args;
    use crate::params::ParamValue;

    fn file() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("launch_configs")
            .join("test.launch.yaml")
    }

    fn ctx() -> Context {
        Context {
            env: [("CAMERA_SERIAL", "A17"), ("PATH", "")]
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
            exe_dir: None,
        }
    }

    fn plan_with(
        text: &str,
        overrides: &[(&str, &str)],
        ctx: &Context,
    ) -> Result<Plan, LaunchError> {
        let overrides: Vec<(String, String)> = overrides
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        load_str(text, &file(), &overrides, ctx)
    }

    fn plan(text: &str) -> Plan {
        plan_with(text, &[], &ctx()).expect("the launch file loads")
    }

    fn argv(text: &str) -> Vec<String> {
        let p = plan(text);
        assert_eq!(p.nodes.len(), 1, "one node");
        p.nodes[0].argv.clone()
    }

    fn error(text: &str) -> String {
        error_with(text, &[])
    }

    fn error_with(text: &str, overrides: &[(&str, &str)]) -> String {
        plan_with(text, overrides, &ctx())
            .expect_err("the launch file is rejected")
            .to_string()
    }

    fn words(s: &str) -> Vec<String> {
        s.split(' ').map(str::to_string).collect()
    }

    #[test]
    fn every_node_key_becomes_its_argument() {
        let p = plan(
            r#"
launch:
- node:
    pkg: "livestock_perception"
    exec: "filter"
    name: "filter"
    namespace: "/barn"
    exec_name: "cleaner"
    output: "screen"
    param:
    - {name: "chain", value: "[crop]"}
    - {from: "$(find-pkg-share livestock_perception)/launch_configs/params.yaml"}
    - {name: "leaf_size", value: 0.05}
    remap:
    - {from: "points", to: "/barn/camera/points"}
    ros_args: "--log-level debug"
    args: "--input a.pcd"
    env:
    - {name: "RUST_BACKTRACE", value: "1"}
"#,
        );
        let node = &p.nodes[0];
        let share = Path::new(env!("CARGO_MANIFEST_DIR"));
        let params = share
            .join("launch_configs/params.yaml")
            .display()
            .to_string();
        let mut expected = words("--input a.pcd --ros-args -r __node:=filter -r __ns:=/barn -p chain:=[crop] --params-file");
        expected.push(params.clone());
        expected.extend(words(
            "-p leaf_size:=0.05 -r points:=/barn/camera/points --log-level debug",
        ));
        assert_eq!(node.argv, expected);
        assert_eq!(node.label, "cleaner");
        assert_eq!(node.exec, "filter");
        assert_eq!(
            node.env,
            vec![("RUST_BACKTRACE".to_string(), "1".to_string())]
        );
        assert_eq!(node.params_files, vec![PathBuf::from(params)]);
        assert_eq!(node.line, 3, "the line of `node:`");
    }

    #[test]
    fn the_node_runtime_reads_the_arguments_back() {
        let node_argv = argv(
            r#"
launch:
- node:
    exec: "filter"
    name: "filter"
    namespace: "barn"
    param:
    - {name: "chain", value: [crop, "voxel grid", "1"]}
    - {name: "limits", value: [-1, 2.5]}
    - {name: "mean_k", value: 60}
    - {name: "enabled", value: off}
    remap:
    - {from: "points", to: "/barn/camera/points"}
    args: "--input a.pcd"
"#,
        );
        let cl = ros_args::parse(node_argv).expect("the node runtime reads launch's argv");
        assert_eq!(cl.args, vec!["--input".to_string(), "a.pcd".to_string()]);
        assert_eq!(cl.ros.node_name.as_deref(), Some("filter"));
        assert_eq!(cl.ros.namespace.as_deref(), Some("/barn"));
        let values: Vec<(String, ParamValue)> = cl
            .ros
            .params
            .iter()
            .map(|p| (p.name.clone(), p.value.clone()))
            .collect();
        assert_eq!(
            values,
            vec![
                (
                    "chain".to_string(),
                    ParamValue::StringArray(vec!["crop".into(), "voxel grid".into(), "1".into()])
                ),
                (
                    "limits".to_string(),
                    ParamValue::DoubleArray(vec![-1.0, 2.5])
                ),
                ("mean_k".to_string(), ParamValue::Integer(60)),
                ("enabled".to_string(), ParamValue::Bool(false)),
            ]
        );
        assert_eq!(cl.ros.remaps.len(), 1);
        assert_eq!(cl.ros.remaps[0].from, "points");
        assert_eq!(cl.ros.remaps[0].to, "/barn/camera/points");
    }

    #[test]
    fn a_node_with_nothing_for_ros_gets_no_ros_args() {
        let p = plan("launch:\n- node: {exec: \"filter\", args: \"-v\"}\n");
        assert_eq!(p.nodes[0].argv, vec!["-v".to_string()]);
        assert_eq!(
            p.nodes[0].label, "filter",
            "the executable names an unnamed node"
        );
        let p = plan("launch:\n- node: {exec: \"filter\", ros_args: \"--log-level warn\"}\n");
        assert_eq!(p.nodes[0].argv, words("--ros-args --log-level warn"));
    }

    #[test]
    fn param_values_render_as_ros_reads_them() {
        let a = argv(
            r#"
launch:
- node:
    exec: "x"
    param:
    - {name: "i", value: 3}
    - {name: "d", value: 1.5e3}
    - {name: "b", value: true}
    - {name: "y", value: yes}
    - {name: "s", value: "hello world"}
    - {name: "quoted", value: ["it's", "true", "a,b", "", "plain/path_1.x"]}
    - {name: "ints", value: [1, 2, 3]}
    - {name: "bools", value: [true, false]}
    - {name: "empty", value: []}
    - name: "outer"
      param:
      - name: "inner"
        param:
        - {name: "leaf", value: 7}
"#,
        );
        assert_eq!(
            a,
            vec![
                "--ros-args",
                "-p",
                "i:=3",
                "-p",
                "d:=1.5e3",
                "-p",
                "b:=true",
                "-p",
                "y:=true",
                "-p",
                "s:=hello world",
                "-p",
                "quoted:=['it''s', 'true', 'a,b', '', plain/path_1.x]",
                "-p",
                "ints:=[1, 2, 3]",
                "-p",
                "bools:=[true, false]",
                "-p",
                "empty:=[]",
                "-p",
                "outer.inner.leaf:=7",
            ]
        );
        let cl = ros_args::parse(a).expect("reads back");
        assert_eq!(
            cl.ros.params[5].value,
            ParamValue::StringArray(vec![
                "it's".into(),
                "true".into(),
                "a,b".into(),
                "".into(),
                "plain/path_1.x".into()
            ])
        );
    }

    #[test]
    fn launch_arguments_default_and_override() {
        let text = r#"
launch:
- arg: {name: "frames", default: "0", description: "how many"}
- arg: {name: "topic", default: "/barn/$(var frames)/points"}
- arg: {name: "mode", default: "live", choice: [{value: "live"}, {value: "replay"}]}
- node:
    exec: "camera_driver"
    param:
    - {name: "frames", value: "$(var frames)"}
    - {name: "mode", value: "$(var mode)"}
    remap:
    - {from: "camera/points", to: "$(var topic)"}
"#;
        let p = plan(text);
        assert_eq!(
            p.nodes[0].argv,
            words("--ros-args -p frames:=0 -p mode:=live -r camera/points:=/barn/0/points")
        );
        assert_eq!(p.args[0], ("frames".to_string(), "0".to_string()));
        let p = plan_with(text, &[("frames", "25"), ("mode", "replay")], &ctx()).expect("loads");
        assert_eq!(
            p.nodes[0].argv,
            words("--ros-args -p frames:=25 -p mode:=replay -r camera/points:=/barn/25/points")
        );
        let e = error_with(text, &[("mode", "fast")]);
        assert!(
            e.contains("line 5: launch argument `mode` is 'fast', not one of: live, replay"),
            "{e}"
        );
        let e = error_with(text, &[("frame", "1")]);
        assert!(
            e.contains("unknown launch argument `frame` on the command line (this file declares: frames, topic, mode)"),
            "{e}"
        );
        let e = error("launch:\n- arg: {name: \"serial\"}\n");
        assert_eq!(
            e,
            "line 2: launch argument `serial` has no default: pass serial:=VALUE"
        );
        let p = plan_with(
            "launch:\n- arg: {name: \"serial\"}\n",
            &[("serial", "B2")],
            &ctx(),
        )
        .expect("given on the command line");
        assert_eq!(p.args, vec![("serial".to_string(), "B2".to_string())]);
    }

    #[test]
    fn substitutions() {
        let a = argv(
            r#"
launch:
- arg: {name: "who", default: "cow"}
- node:
    exec: "x"
    args: >-
      $(env CAMERA_SERIAL) $(env NOT_SET fallback) [$(optenv NOT_SET)] $(env NOT_SET $(var who))
      $(env NOT_SET 'two words') $(dirname) $(filename)
      $(find-pkg-share livestock_perception) $(find-pkg-prefix livestock_perception)
"#,
        );
        let root = env!("CARGO_MANIFEST_DIR").to_string();
        let dir = Path::new(&root)
            .join("launch_configs")
            .display()
            .to_string();
        let expected: Vec<String> = [
            "A17",
            "fallback",
            "[]",
            "cow",
            "two words",
            &dir,
            "test.launch.yaml",
            &root,
            &root,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        assert_eq!(a, expected);
    }

    #[test]
    fn package_directories_follow_the_environment_and_install_layout() {
        let mut c = ctx();
        let tmp = tempfile::tempdir().expect("temp dir");
        let share = tmp.path().join("install/share/livestock_perception");
        c.env
            .insert(SHARE_ENV.to_string(), share.display().to_string());
        let p = plan_with(
            "launch:\n- node: {exec: x, args: \"$(find-pkg-share livestock_perception) $(find-pkg-prefix livestock_perception)\"}\n",
            &[],
            &c,
        )
        .expect("loads");
        assert_eq!(
            p.nodes[0].argv,
            vec![
                share.display().to_string(),
                tmp.path().join("install").display().to_string()
            ]
        );
        c.env
            .insert(PREFIX_ENV.to_string(), "elsewhere".to_string());
        assert_eq!(c.prefix_for(&file()), PathBuf::from("elsewhere"));
        // From an installed launch file, without the variables.
        let c = ctx();
        let installed = share.join("launch_configs/barn.launch.yaml");
        assert_eq!(c.share_for(&installed), share);
        assert_eq!(c.prefix_for(&installed), tmp.path().join("install"));
    }

    #[test]
    fn command_line_attributes_split_like_a_shell() {
        let a = argv(
            r#"
launch:
- arg: {name: "spaced", default: "a b"}
- node:
    exec: "x"
    args: "plain  'single quoted' \"double \\\"q\\\"\" back\\ slash $(var spaced) pre$(var spaced)post ''"
"#,
        );
        assert_eq!(
            a,
            vec![
                "plain",
                "single quoted",
                "double \"q\"",
                "back slash",
                "a b",
                "prea bpost",
                ""
            ]
        );
        let e = error("launch:\n- node: {exec: x, args: \"'open\"}\n");
        assert!(e.starts_with("line 2: unterminated 'quote'"), "{e}");
    }

    #[test]
    fn conditions_select_nodes() {
        let text = r#"
launch:
- arg: {name: "viz", default: "false"}
- node: {exec: "always"}
- node: {exec: "viewer", if: "$(var viz)"}
- node: {exec: "headless", unless: "$(var viz)"}
"#;
        let labels = |p: Plan| p.nodes.into_iter().map(|n| n.label).collect::<Vec<_>>();
        assert_eq!(labels(plan(text)), vec!["always", "headless"]);
        let p = plan_with(text, &[("viz", "True")], &ctx()).expect("loads");
        assert_eq!(labels(p), vec!["always", "viewer"]);
        let e = error_with(text, &[("viz", "maybe")]);
        assert!(
            e.contains("line 5: `if` is 'maybe', not true/false/1/0"),
            "{e}"
        );
    }

    #[test]
    fn errors_name_the_line_and_the_key() {
        let cases: &[(&str, &str)] = &[
            (
                "launch:\n- node:\n    exec: \"x\"\n    exe: \"y\"\n",
                "line 4: unknown key `exe` in node `x` (known: pkg, exec, name",
            ),
            (
                "launch:\n- node:\n    exec: \"x\"\n    respawn: \"true\"\n",
                "line 4: key `respawn` in node `x` is not supported by this launcher",
            ),
            (
                "launch:\n- node:\n    pkg: \"livestock_perception\"\n    name: \"filter\"\n",
                "line 2: node `filter` has no `exec`",
            ),
            (
                "launch:\n- node:\n    exec: \"x\n  name: [\n",
                "malformed YAML",
            ),
            (
                "launch:\n- node: {exec: \"$(exec-in-pkg x y)\"}\n",
                "line 2: unknown substitution `$(exec-in-pkg)` (supported: var, env",
            ),
            (
                "launch:\n- node: {exec: \"$(var nope)\"}\n",
                "line 2: $(var nope): no launch argument `nope` is declared before this line",
            ),
            (
                "launch:\n- node: {exec: \"x\", args: \"$(env NOT_SET)\"}\n",
                "line 2: $(env NOT_SET): environment variable `NOT_SET` is not set",
            ),
            (
                "launch:\n- node: {exec: \"x\", args: \"$(var\"}\n",
                "line 2: unterminated substitution",
            ),
            (
                "launch:\n- node:\n    pkg: \"turtlesim\"\n    exec: \"turtlesim_node\"\n",
                "line 3: node `turtlesim_node`: package `turtlesim` is not livestock_perception",
            ),
            (
                "launch:\n- node: {exec: \"x\", args: \"$(find-pkg-share turtlesim)\"}\n",
                "line 2: $(find-pkg-share turtlesim): package `turtlesim` is not known here",
            ),
            (
                "launch:\n- arg: {name: \"frames\", default: 0}\n",
                "line 2: `default` in arg `frames` must be a string, got an integer; quote it: \"0\"",
            ),
            (
                "launch:\n- node:\n    exec: \"x\"\n    name: \"bad-name\"\n",
                "line 4: node name 'bad-name' is not valid",
            ),
            (
                "launch:\n- node:\n    exec: \"x\"\n    namespace: \"/barn/\"\n",
                "line 4: namespace '/barn/' is not valid",
            ),
            (
                "launch:\n- node:\n    exec: \"x\"\n    output: \"loud\"\n",
                "line 4: `output` of node `x` is 'loud', not one of screen, log, both, own_log",
            ),
            (
                "launch:\n- node:\n    exec: \"x\"\n    param:\n    - {name: \"a\", from: \"f.yaml\"}\n",
                "line 5: a param of node `x` has both `name` and `from`",
            ),
            (
                "launch:\n- node:\n    exec: \"x\"\n    param:\n    - {name: \"a\"}\n",
                "line 5: param `a` of node `x` has no `value`",
            ),
            (
                "launch:\n- node:\n    exec: \"x\"\n    param:\n    - {name: \"a\", value: [1, \"b\"]}\n",
                "line 5: `value` of param `a` of node `x` is a list of mixed types",
            ),
            (
                "launch:\n- node:\n    exec: \"x\"\n    param:\n    - {name: \"a\", value: 1, type: \"str\"}\n",
                "line 5: key `type` in param of node `x` is not supported",
            ),
            (
                "launch:\n- node:\n    exec: \"x\"\n    param: \"chain:=[crop]\"\n",
                "line 4: `param` in node `x` must be a list of mappings",
            ),
            (
                "launch:\n- node:\n    exec: \"x\"\n    remap:\n    - {from: \"a\"}\n",
                "line 5: remap of node `x` has no `to`",
            ),
            (
                "launch:\n- node:\n    exec: \"x\"\n    exec: \"y\"\n",
                "line 4: duplicate key `exec`",
            ),
            (
                "launch:\n- executable: {cmd: \"ls\"}\n",
                "line 2: action `executable` is not supported by this launcher (supported: arg, node)",
            ),
            (
                "launch:\n- include: {file: \"other.launch.yaml\"}\n",
                "line 2: action `include` is not supported",
            ),
            ("launch:\n- nodes: {exec: \"x\"}\n", "line 2: unknown action `nodes`"),
            ("launch:\n  node: {exec: \"x\"}\n", "line 1: `launch` must be a list of actions"),
            ("nodes:\n- node: {exec: \"x\"}\n", "line 1: unexpected top-level key `nodes`"),
            ("launch:\n- node: {exec: \"x\"}\n  arg: {name: a}\n", "line 2: each entry of `launch` must be one action"),
            ("", "the file is empty"),
            (
                "launch:\n- node: {exec: \"x\", if: \"1\", unless: \"0\"}\n",
                "line 2: node `x` has both `if` and `unless`",
            ),
        ];
        for (text, expected) in cases {
            let e = error(text);
            assert!(
                e.contains(expected),
                "for\n{text}\ngot:      {e}\nexpected: {expected}"
            );
            assert!(!e.contains('\n'), "one line: {e}");
        }
    }

    #[test]
    fn malformed_yaml_names_its_line() {
        let e = error("launch:\n- node:\n    exec: \"x\"\n    args: [a, b\n");
        assert!(e.starts_with("line "), "{e}");
        assert!(e.contains("malformed YAML"), "{e}");
        let e = load(&PathBuf::from("no/such/file.launch.yaml"), &[], &ctx())
            .expect_err("missing file")
            .to_string();
        assert!(
            e.starts_with("no/such/file.launch.yaml: cannot read launch file"),
            "{e}"
        );
    }

    #[test]
    fn executables_are_found_next_to_launch_then_on_path() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let (bin, path_dir, launch_dir) = (
            tmp.path().join("bin"),
            tmp.path().join("path"),
            tmp.path().join("cfg"),
        );
        for d in [&bin, &path_dir, &launch_dir.join("tools")] {
            std::fs::create_dir_all(d).expect("mkdir");
        }
        let script = |p: &Path, mode: u32| {
            std::fs::write(p, "#!/bin/sh\n").expect("write");
            std::fs::set_permissions(p, std::fs::Permissions::from_mode(mode)).expect("chmod");
        };
        script(&bin.join("filter"), 0o755);
        script(&path_dir.join("filter"), 0o755);
        script(&path_dir.join("helper"), 0o755);
        script(&bin.join("not_exec"), 0o644);
        script(&launch_dir.join("tools/run.sh"), 0o755);
        let c = Context {
            env: [("PATH".to_string(), path_dir.display().to_string())].into(),
            exe_dir: Some(bin.clone()),
        };
        assert_eq!(
            c.resolve_exec("filter", &launch_dir, true),
            Some(bin.join("filter"))
        );
        assert_eq!(
            c.resolve_exec("filter", &launch_dir, false),
            Some(path_dir.join("filter")),
            "without `pkg`, only PATH"
        );
        assert_eq!(
            c.resolve_exec("helper", &launch_dir, true),
            Some(path_dir.join("helper"))
        );
        assert_eq!(c.resolve_exec("not_exec", &launch_dir, true), None);
        assert_eq!(c.resolve_exec("missing", &launch_dir, true), None);
        assert_eq!(
            c.resolve_exec("tools/run.sh", &launch_dir, true),
            Some(launch_dir.join("tools/run.sh"))
        );
        let abs = launch_dir.join("tools/run.sh").display().to_string();
        assert_eq!(
            c.resolve_exec(&abs, tmp.path(), true),
            Some(PathBuf::from(&abs))
        );
        // In a plan: the program, and the dry-run command line.
        let text = "launch:\n- node: {pkg: livestock_perception, exec: filter, name: f, env: [{name: A, value: \"x y\"}]}\n";
        let p = load_str(text, &launch_dir.join("t.launch.yaml"), &[], &c).expect("loads");
        assert_eq!(p.nodes[0].program, Some(bin.join("filter")));
        assert_eq!(
            p.nodes[0].command_line(),
            format!(
                "A='x y' {} --ros-args -r __node:=f",
                bin.join("filter").display()
            )
        );
    }

    #[test]
    fn shell_quoting() {
        assert_eq!(shell_quote("__node:=filter"), "__node:=filter");
        assert_eq!(shell_quote("/barn/camera/points"), "/barn/camera/points");
        assert_eq!(shell_quote("chain:=[crop]"), "'chain:=[crop]'");
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
        assert_eq!(shell_quote(""), "''");
    }

    #[test]
    fn the_command_line() {
        let cli = |args: &[&str]| parse_cli(args.iter().copied());
        let Ok(CliAction::Launch(c)) =
            cli(&["barn.launch.yaml", "--dry-run", "frames:=5", "rate_hz:=2.5"])
        else {
            panic!("parses");
        };
        assert_eq!(c.file, PathBuf::from("barn.launch.yaml"));
        assert!(c.dry_run && !c.show_args);
        assert_eq!(c.package, None);
        assert_eq!(c.grace, DEFAULT_GRACE);
        assert_eq!(
            c.overrides,
            vec![
                ("frames".into(), "5".into()),
                ("rate_hz".into(), "2.5".into())
            ]
        );
        let Ok(CliAction::Launch(c)) = cli(&[
            "livestock_perception",
            "barn.launch.yaml",
            "-s",
            "--grace",
            "0.5",
        ]) else {
            panic!("parses");
        };
        assert_eq!(c.package.as_deref(), Some("livestock_perception"));
        assert!(c.show_args);
        assert_eq!(c.grace, Duration::from_millis(500));
        assert_eq!(cli(&["--help"]), Ok(CliAction::Help));
        assert_eq!(cli(&[]), Err("no launch file given".into()));
        assert_eq!(
            cli(&["a", "--verbose"]),
            Err("unknown option '--verbose'".into())
        );
        assert_eq!(
            cli(&["a", ":=1"]),
            Err("':=1' names no launch argument (NAME:=VALUE)".into())
        );
        assert!(cli(&["a", "--grace", "soon"]).is_err());
        assert!(cli(&["a", "b", "c"]).is_err());
        // `ros2 launch PACKAGE FILE`: the file in the share directory's launch_configs/.
        let Ok(CliAction::Launch(c)) = cli(&["livestock_perception", "barn.launch.yaml"]) else {
            panic!("parses");
        };
        let mut ctx = ctx();
        ctx.env
            .insert(SHARE_ENV.into(), env!("CARGO_MANIFEST_DIR").into());
        assert_eq!(
            c.launch_file(&ctx),
            Ok(Path::new(env!("CARGO_MANIFEST_DIR")).join("launch_configs/barn.launch.yaml"))
        );
        let Ok(CliAction::Launch(c)) = cli(&["turtlesim", "x.launch.yaml"]) else {
            panic!("parses");
        };
        assert!(c.launch_file(&ctx).is_err());
    }

    #[test]
    fn the_barn_launch_file() {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("launch_configs/barn.launch.yaml");
        let p = load(&file, &[], &ctx()).expect("barn.launch.yaml loads");
        let nodes: Vec<(&str, &str, String)> = p
            .nodes
            .iter()
            .map(|n| (n.label.as_str(), n.exec.as_str(), n.argv.join(" ")))
            .collect();
        assert_eq!(
            nodes,
            vec![
                (
                    "camera_driver",
                    "camera_driver",
                    "--ros-args -r __node:=camera_driver -r __ns:=/barn -p frames:=0 -p rate_hz:=10.0 -p species:=cattle -p camera.pitch_deg:=15.0".to_string()
                ),
                (
                    "filter",
                    "filter",
                    "--ros-args -r __node:=filter -r __ns:=/barn -p chain:=[crop,statistical_outlier,voxel_grid]".to_string()
                ),
                (
                    "segmenter",
                    "segmenter",
                    "--ros-args -r __node:=segmenter -r __ns:=/barn".to_string()
                ),
                (
                    "vfh_classifier",
                    "vfh_classifier",
                    "--ros-args -r __node:=vfh_classifier -r __ns:=/barn -p viewpoint:=[0.0, 0.0, 1.2]".to_string()
                ),
                (
                    "icp_stitcher",
                    "icp_stitcher",
                    "--ros-args -r __node:=icp_stitcher -r __ns:=/barn -p mode:=sequence -p views:=10 -r clusters:=animal/points".to_string()
                ),
                (
                    "mesher",
                    "mesher",
                    "--ros-args -r __node:=mesher -r __ns:=/barn".to_string()
                ),
                (
                    "measurer",
                    "measurer",
                    "--ros-args -r __node:=measurer -r __ns:=/barn -p input.label:=-1 -p species:=cattle".to_string()
                ),
            ]
        );
        let args = declared_args(&file).expect("declares");
        let names: Vec<&str> = args.iter().map(|a| a.name.as_str()).collect();
        assert_eq!(names, vec!["frames", "rate_hz", "species"]);
    }
}
