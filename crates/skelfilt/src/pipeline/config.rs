//! The pipeline's TOML config: a list of `[[stage]]` tables, each naming its method with `kind`, with optional
//! per-point overrides in `[stage.points.NAME]`.
//!
//! ```toml
//! name = "gait lab"
//!
//! [[stage]]
//! kind = "fill"
//! method = "cubic"
//! max_gap = "0.2 s"
//!
//! [[stage]]
//! kind = "butterworth"
//! cutoff_hz = 6
//! order = 4
//! zero_phase = true
//!
//! [stage.points.LWRIST]      # overrides for one point of the stage above
//! cutoff_hz = 10
//! ```
//!
//! Every table rejects unknown keys; an error names the stage (counted from 0), the key, the TOML line and the
//! reason. Values are checked for type here; ranges that depend on the frame rate (a cutoff below Nyquist) are
//! checked when the pipeline is built for a recording or a stream.

use std::borrow::Cow;
use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

pub use super::stages::StageConfig;

/// A config problem: the TOML does not parse, or a key is unknown, missing or of the wrong type.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// The text is not valid TOML.
    #[error("line {line}: invalid TOML: {message}")]
    Syntax {
        /// 1-based line of the problem.
        line: usize,
        /// The parser's message.
        message: String,
    },
    /// A top-level key is not one of `name`, `description`, `stage`.
    #[error("line {line}: unknown key `{key}` (expected `name`, `description` or `[[stage]]` tables)")]
    UnknownKey {
        /// The key.
        key: String,
        /// 1-based line of the key.
        line: usize,
    },
    /// A top-level key has the wrong type.
    #[error("line {line}: `{key}` {reason}")]
    BadTopLevel {
        /// The key.
        key: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A stage table is wrong: unknown or missing key, wrong type, unknown `kind`.
    #[error("stage {stage}{}{}, line {line}: {reason}", kind.as_deref().map(|k| format!(" (`{k}`)")).unwrap_or_default(), point.as_deref().map(|p| format!(", point `{p}`")).unwrap_or_default())]
    Stage {
        /// Index of the stage, from 0.
        stage: usize,
        /// The stage's `kind`, when it was read.
        kind: Option<String>,
        /// The point whose override is wrong, if the problem is in `[stage.points.NAME]`.
        point: Option<String>,
        /// The offending key, when there is one.
        key: Option<String>,
        /// 1-based line of the problem.
        line: usize,
        /// What is wrong (includes the key's name).
        reason: String,
    },
    /// The config has no stage.
    #[error("the config has no [[stage]] table")]
    NoStages,
    /// No preset has this name.
    #[error("unknown preset `{name}`; presets: {known}")]
    UnknownPreset {
        /// The name asked for.
        name: String,
        /// The presets, comma-separated.
        known: String,
    },
}

/// A parsed config: an optional name and description, and the stages in order.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineConfig {
    /// Name, for reports.
    pub name: Option<String>,
    /// One line saying what the pipeline is for.
    pub description: Option<String>,
    /// The stages, applied in order.
    pub stages: Vec<StageSpec>,
}

/// One stage: its method and parameters, and per-point replacements of them.
#[derive(Debug, Clone, PartialEq)]
pub struct StageSpec {
    /// The method and its parameters, for every point without an override.
    pub config: StageConfig,
    /// Per point name: the full parameters for that point (the stage's keys with the override's keys replaced).
    pub points: BTreeMap<String, StageConfig>,
}

impl StageSpec {
    /// A stage with the same parameters for every point.
    pub const fn uniform(config: StageConfig) -> Self {
        Self {
            config,
            points: BTreeMap::new(),
        }
    }

    /// The parameters for the point called `name`.
    pub fn for_point(&self, name: &str) -> &StageConfig {
        self.points.get(name).unwrap_or(&self.config)
    }
}

/// 1-based line of byte offset `at` in `src`.
pub(crate) fn line_of(src: &str, at: usize) -> usize {
    src.get(..at.min(src.len()))
        .map_or(1, |s| s.bytes().filter(|&b| b == b'\n').count() + 1)
}

/// The key of a serde "unknown field `x`" / "missing field `x`" message, or the text under the error's span.
fn key_of(message: &str, src: &str, span: Option<&core::ops::Range<usize>>) -> Option<String> {
    for prefix in ["unknown field `", "missing field `", "duplicate field `"] {
        if let Some(rest) = message.split(prefix).nth(1)
            && let Some(end) = rest.find('`')
        {
            return Some(rest[..end].to_owned());
        }
    }
    let span = span?;
    let text = src.get(span.clone())?.trim();
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
    if !text.is_empty() && text.chars().all(ident) {
        return Some(text.to_owned());
    }
    // A bad value (`velocity = "fast"`): the key written before its `=`.
    let before = src.get(..span.start)?.trim_end().strip_suffix('=')?.trim_end();
    let start = before.rfind(|c: char| !ident(c)).map_or(0, |i| i + 1);
    let key = &before[start..];
    (!key.is_empty()).then(|| key.to_owned())
}

impl PipelineConfig {
    /// Parses a TOML config.
    ///
    /// # Errors
    /// [`ConfigError`] naming the line, and for a stage its index, key and the reason.
    pub fn from_toml(src: &str) -> Result<Self, ConfigError> {
        let root = DeTable::parse(src).map_err(|e| ConfigError::Syntax {
            line: e.span().map_or(1, |s| line_of(src, s.start)),
            message: e.message().to_owned(),
        })?;
        let mut name = None;
        let mut description = None;
        let mut stages = Vec::new();
        for (key, value) in root.into_inner() {
            let line = line_of(src, key.span().start);
            let text = |v: Spanned<DeValue<'_>>, key: &str| match v.into_inner() {
                DeValue::String(s) => Ok(s.into_owned()),
                other => Err(ConfigError::BadTopLevel {
                    key: key.to_owned(),
                    line,
                    reason: format!("must be a string, got {}", other.type_str()),
                }),
            };
            match key.get_ref().as_ref() {
                "name" => name = Some(text(value, "name")?),
                "description" => description = Some(text(value, "description")?),
                "stage" => {
                    let DeValue::Array(items) = value.into_inner() else {
                        return Err(ConfigError::BadTopLevel {
                            key: "stage".into(),
                            line,
                            reason: "must be an array of tables: write each stage as `[[stage]]`".into(),
                        });
                    };
                    for (index, item) in items.into_iter().enumerate() {
                        stages.push(parse_stage(src, index, item)?);
                    }
                }
                other => {
                    return Err(ConfigError::UnknownKey {
                        key: other.to_owned(),
                        line,
                    });
                }
            }
        }
        if stages.is_empty() {
            return Err(ConfigError::NoStages);
        }
        Ok(Self {
            name,
            description,
            stages,
        })
    }
}

/// Parses one `[[stage]]` table.
fn parse_stage(src: &str, index: usize, item: Spanned<DeValue<'_>>) -> Result<StageSpec, ConfigError> {
    let span = item.span();
    let stage_err =
        |kind: Option<&str>, point: Option<&str>, key: Option<String>, at: usize, reason: String| {
            ConfigError::Stage {
                stage: index,
                kind: kind.map(str::to_owned),
                point: point.map(str::to_owned),
                key,
                line: line_of(src, at),
                reason,
            }
        };
    let DeValue::Table(mut table) = item.into_inner() else {
        return Err(stage_err(
            None,
            None,
            None,
            span.start,
            "a stage must be a table".into(),
        ));
    };
    let Some((kind_key, kind_value)) = table.remove_entry("kind") else {
        return Err(stage_err(
            None,
            None,
            Some("kind".into()),
            span.start,
            "missing key `kind` (the method: `butterworth`, `fill`, `kalman`, ...)".into(),
        ));
    };
    let kind_span = kind_value.span();
    let kind = match kind_value.into_inner() {
        DeValue::String(s) => s.into_owned(),
        other => {
            return Err(stage_err(
                None,
                None,
                Some("kind".into()),
                kind_span.start,
                format!("`kind` must be a string, got {}", other.type_str()),
            ));
        }
    };
    let _ = kind_key;
    let points = table.remove_entry("points");

    let config = deserialize_stage(src, &kind, kind_span.clone(), span.clone(), table.clone())
        .map_err(|(key, at, reason)| stage_err(Some(&kind), None, key, at, reason))?;

    let mut overrides = BTreeMap::new();
    if let Some((points_key, points_value)) = points {
        let points_span = points_value.span();
        let DeValue::Table(per_point) = points_value.into_inner() else {
            return Err(stage_err(
                Some(&kind),
                None,
                Some("points".into()),
                points_key.span().start,
                "`points` must be a table of per-point tables: `[stage.points.NAME]`".into(),
            ));
        };
        for (point, value) in per_point {
            let point_name = point.get_ref().to_string();
            let value_span = value.span();
            let DeValue::Table(over) = value.into_inner() else {
                return Err(stage_err(
                    Some(&kind),
                    Some(&point_name),
                    None,
                    point.span().start,
                    "a point override must be a table of the stage's keys".into(),
                ));
            };
            let mut merged = table.clone();
            for (k, v) in over {
                if k.get_ref() == "kind" || k.get_ref() == "points" {
                    return Err(stage_err(
                        Some(&kind),
                        Some(&point_name),
                        Some(k.get_ref().to_string()),
                        k.span().start,
                        format!("`{}` cannot be overridden per point", k.get_ref()),
                    ));
                }
                merged.insert(k, v);
            }
            let cfg = deserialize_stage(
                src,
                &kind,
                kind_span.clone(),
                value_span.start..points_span.end,
                merged,
            )
            .map_err(|(key, at, reason)| stage_err(Some(&kind), Some(&point_name), key, at, reason))?;
            overrides.insert(point_name, cfg);
        }
    }
    Ok(StageSpec {
        config,
        points: overrides,
    })
}

/// Deserializes the keys of one stage (without `kind` and `points`) as the variant `kind` of [`StageConfig`].
///
/// Returns `(key, byte offset, reason)` on error.
fn deserialize_stage(
    src: &str,
    kind: &str,
    kind_span: core::ops::Range<usize>,
    table_span: core::ops::Range<usize>,
    table: DeTable<'_>,
) -> Result<StageConfig, (Option<String>, usize, String)> {
    // An externally tagged enum reads `{ kind = { keys... } }` without buffering, so every error keeps the span
    // of its key.
    let mut outer = DeTable::new();
    outer.insert(
        Spanned::new(kind_span.clone(), Cow::Owned(kind.to_owned())),
        Spanned::new(table_span.clone(), DeValue::Table(table)),
    );
    let de = toml::de::Deserializer::from(Spanned::new(table_span.clone(), outer));
    StageConfig::deserialize(de).map_err(|e| {
        let span = e.span();
        let message = e.message().to_owned();
        // The stage kind itself is the outer variant; an unknown variant of a key inside the stage (say
        // `velocity = "fast"`) is that key's error, below.
        if message.starts_with(&format!("unknown variant `{kind}`")) {
            if StageConfig::LOWRANK_KINDS.contains(&kind) || StageConfig::LEARNED_KINDS.contains(&kind) {
                return (
                    Some("kind".into()),
                    kind_span.start,
                    format!(
                        "kind `{kind}` is a low-rank stage and this build of skelfilt has no `lowrank` feature; \
                         build it with `--features lowrank` (on by default)"
                    ),
                );
            }
            let known = StageConfig::KINDS.join("`, `");
            return (
                Some("kind".into()),
                kind_span.start,
                format!("unknown kind `{kind}`; known kinds: `{known}`"),
            );
        }
        let key = key_of(&message, src, span.as_ref());
        let at = span.map_or(table_span.start, |s| s.start);
        // The reason names the key (`velocity = "fast"` says only "unknown variant `fast`").
        let message = match &key {
            Some(k) if !message.contains(&format!("`{k}`")) => format!("key `{k}`: {message}"),
            _ => message,
        };
        (key, at, message)
    })
}
