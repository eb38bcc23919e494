//! The WGSL library (`shaders/*.wgsl`) as named blocks with their dependencies, and the
//! text rewrites applied to generated shaders.

use std::collections::HashMap;

/// The WGSL library: name → source file text.
pub const LIBRARY: &[(&str, &str)] = &[
    ("prims.wgsl", include_str!("../../../shaders/prims.wgsl")),
    ("blend.wgsl", include_str!("../../../shaders/blend.wgsl")),
    ("deform.wgsl", include_str!("../../../shaders/deform.wgsl")),
    ("noise.wgsl", include_str!("../../../shaders/noise.wgsl")),
    ("trace.wgsl", include_str!("../../../shaders/trace.wgsl")),
];

/// Rewrites every `P[expr]` as `pget(expr)`, so one library serves both parameter bindings.
pub(super) fn route_params(src: &str) -> String {
    let mut out = String::with_capacity(src.len());
    let b = src.as_bytes();
    let mut i = 0;
    while i < b.len() {
        let boundary = i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if boundary && b[i] == b'P' && b.get(i + 1) == Some(&b'[') {
            let mut depth = 0;
            let mut j = i + 1;
            while j < b.len() {
                match b[j] {
                    b'[' => depth += 1,
                    b']' => {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                    _ => {}
                }
                j += 1;
            }
            out.push_str("pget(");
            out.push_str(&route_params(&src[i + 2..j]));
            out.push(')');
            i = j + 1;
        } else {
            let ch = src[i..].chars().next().unwrap_or(' ');
            out.push(ch);
            i += ch.len_utf8();
        }
    }
    out
}

/// One function of the library: its name, the blocks it calls and its text.
#[derive(Clone, Debug)]
pub struct Block {
    pub name: String,
    pub needs: Vec<String>,
    pub text: String,
}

/// Splits WGSL source into blocks: optional comment lines, an optional attribute line,
/// `fn name(` or `struct Name {` at column 0, up to `}` at column 0, or one line
/// `const NAME` or `var<private> NAME` at column 0. Other lines are dropped.
pub fn blocks(src: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut pending: Vec<&str> = Vec::new();
    let mut current: Option<(String, Vec<&str>)> = None;
    for line in src.lines() {
        if let Some((name, lines)) = current.as_mut() {
            lines.push(line);
            if line == "}" {
                out.push(Block {
                    name: std::mem::take(name),
                    needs: needs_of(lines),
                    text: lines.join("\n") + "\n",
                });
                current = None;
            }
            continue;
        }
        if line.starts_with("//") || line.starts_with('@') {
            pending.push(line);
        } else if let Some(rest) = line
            .strip_prefix("const ")
            .or_else(|| line.strip_prefix("var<private> "))
        {
            let name = rest.split([':', ' ', '=']).next().unwrap_or("").trim();
            let mut lines = std::mem::take(&mut pending);
            lines.push(line);
            out.push(Block {
                name: name.to_string(),
                needs: needs_of(&lines),
                text: lines.join("\n") + "\n",
            });
        } else if let Some(rest) = line
            .strip_prefix("fn ")
            .or_else(|| line.strip_prefix("struct "))
        {
            let name = rest
                .split(['(', ' ', '{'])
                .next()
                .unwrap_or("")
                .trim()
                .to_string();
            let mut lines = std::mem::take(&mut pending);
            lines.push(line);
            current = Some((name, lines));
        } else {
            pending.clear();
        }
    }
    out
}

/// The names listed on a block's `// needs:` lines.
fn needs_of(lines: &[&str]) -> Vec<String> {
    lines
        .iter()
        .filter_map(|l| l.strip_prefix("// needs:"))
        .flat_map(|l| l.split(','))
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

pub(super) fn library() -> &'static HashMap<String, Block> {
    static LIB: std::sync::OnceLock<HashMap<String, Block>> = std::sync::OnceLock::new();
    LIB.get_or_init(|| {
        LIBRARY
            .iter()
            .flat_map(|(_, src)| blocks(src))
            .map(|b| (b.name.clone(), b))
            .collect()
    })
}

/// Removes the light code of a block (between the LIGHTS markers): scenes without lights.
pub(super) fn strip_lights(text: &str) -> String {
    let mut out = String::new();
    let mut skipping = false;
    for line in text.lines() {
        if line.trim() == "//LIGHTS_BEGIN" {
            skipping = true;
        } else if line.trim() == "//LIGHTS_END" {
            skipping = false;
        } else if !skipping {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}
