//! The message of an override that failed: what is wrong, and "did you mean".

use toml::Value;

use super::path::{join, tables};
use super::serde_errors::unknown_field;
use super::set::SetError;
use super::{display_value, expected_fields, leaves, Assignment};

/// The document an override failed on, for its message.
pub(super) struct Context<'a> {
    /// The document before the override.
    doc: &'a Value,
    /// The short keys (aliases) it accepts.
    short: &'a [String],
    /// How messages name it ("scenario `paper-250kg`", "robust configuration").
    what: &'a str,
}

impl<'a> Context<'a> {
    pub(super) fn new(doc: &'a Value, short: &'a [String], what: &'a str) -> Self {
        Self { doc, short, what }
    }
}

/// "; did you mean `k`?" for the key closest to `target` among the document's keys and
/// `extra`; else where the keys are listed: `dh scenario keys` for a scenario, the
/// document's own top-level keys and short keys for any other document (a robust
/// configuration), whose keys that command does not list.
fn suggestion(target: &str, cx: &Context<'_>, extra: &[String]) -> String {
    let leaves: Vec<String> = leaves(cx.doc).into_iter().map(|(k, _)| k).collect();
    let tables = tables(cx.doc);
    let candidates = leaves
        .iter()
        .chain(&tables)
        .chain(extra)
        .chain(cx.short)
        .map(String::as_str);
    if let Some(c) = closest(target, candidates) {
        return format!("; did you mean `{c}`?");
    }
    if cx.what.starts_with("scenario") {
        return "; `dh scenario keys` lists the keys".to_owned();
    }
    let top: Vec<String> = cx
        .doc
        .as_table()
        .map(|t| {
            t.iter()
                .map(|(k, v)| {
                    if v.is_table() {
                        format!("`{k}.*`")
                    } else {
                        format!("`{k}`")
                    }
                })
                .collect()
        })
        .unwrap_or_default();
    let mut hint = format!("; the keys of the {} are {}", cx.what, top.join(", "));
    if !cx.short.is_empty() {
        let short: Vec<String> = cx.short.iter().map(|s| format!("`{s}`")).collect();
        hint.push_str(&format!(" and the short keys {}", short.join(", ")));
    }
    hint
}

/// The candidate closest to `target` by Levenshtein distance (in characters), if it is
/// close enough to be a likely typo (or shares the last segment).
pub fn closest<'a>(target: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<String> {
    let last = target.rsplit('.').next().unwrap_or(target);
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        let mut d = strsim::levenshtein(target, c);
        if c.rsplit('.').next() == Some(last) {
            d = d.min(2);
        }
        if best.map_or(true, |(bd, bc)| d < bd || (d == bd && c < bc)) {
            best = Some((d, c));
        }
    }
    let (d, c) = best?;
    let limit = (target.chars().count() / 3).max(2);
    (d <= limit).then(|| c.to_owned())
}

/// `unknown`: for [`SetError::Missing`], the missing key is no field of the document's
/// type there (so no table of it can be added).
pub(super) fn describe_set_error(
    a: &Assignment,
    key: &str,
    e: &SetError,
    unknown: bool,
    cx: &Context<'_>,
) -> String {
    let alias = if key != a.key {
        format!(" (`{}` stands for `{key}`)", a.key)
    } else {
        String::new()
    };
    match e {
        SetError::Missing { path, key: k } => {
            let full = join(path, k);
            let hint = suggestion(key, cx, &[]);
            if full != key && !unknown && !hint.contains("did you mean") {
                // A whole table is missing, e.g. `outer_loop` of a force-control scenario.
                format!(
                    "--set {}: there is no `{full}` here, so `{key}` cannot be set{alias} (add \
                     the missing table whole, as an inline table: `--set '{full}={{...}}'` with \
                     its `type` and keys, or edit a copy of the document){hint}",
                    a.display()
                )
            } else {
                format!("--set {}: unknown key `{full}`{alias}{hint}", a.display())
            }
        }
        SetError::NotContainer { path, kind } => format!(
            "--set {}: `{path}` is {kind}, it has no field `{}`{alias}",
            a.display(),
            key.strip_prefix(path.as_str())
                .unwrap_or(key)
                .trim_start_matches('.')
        ),
        SetError::Index { path, index, len } => format!(
            "--set {}: `{path}` has {len} entries, there is no index {index}{alias}",
            a.display()
        ),
    }
}

/// Why a document did not deserialise after an override.
pub(super) struct Failure {
    /// The message, cleaned.
    pub(super) message: String,
    /// The dotted key of the field at fault.
    pub(super) at: String,
}

/// Describes a document that no longer deserialises after `--set a` (`key` is the key it
/// stands for, `done` the concrete keys it set). The tracked key of the error tells an
/// unknown key that was set (it is one of `done`) from another field that no longer fits;
/// serde gives the kind of error and the fields it accepts only as message text.
pub(super) fn describe_type_error(
    a: &Assignment,
    key: &str,
    done: &[String],
    failed: &Failure,
    cx: &Context<'_>,
) -> String {
    let (main, at) = (&failed.message, failed.at.as_str());
    // Inside a table the assignment gave whole (`--set 'plant.friction={...}'`), every
    // field is the user's own.
    let inside = at
        .strip_prefix(key)
        .is_some_and(|rest| rest.starts_with('.'));
    let own = at.is_empty() || at == key || inside || done.iter().any(|d| d == at);
    if let Some(field) = unknown_field(main) {
        if !own {
            // Another field no longer fits: typically a plug-in `type` changed.
            let table = at.rsplit_once('.').map_or("the document", |(t, _)| t);
            let accepted = expected_fields(main)
                .iter()
                .map(|f| format!("`{f}`"))
                .collect::<Vec<_>>()
                .join(", ");
            if accepted.is_empty() {
                // The new type has no fields but `type` (e.g. friction `none`): the old
                // fields cannot stay, and `--set` cannot remove them.
                return format!(
                    "--set {}: after this change `{table}` has a field `{field}` it does not \
                     accept (its new type has no fields besides `type`); edit a copy of the \
                     document and remove the old fields (`dh scenario show NAME > my.toml`)",
                    a.display()
                );
            }
            return format!(
                "--set {}: after this change `{table}` has an unknown field `{field}` (it \
                 accepts {accepted}); set the plug-in's other fields too, or edit a copy of the \
                 scenario (`dh scenario show NAME > my.toml`)",
                a.display()
            );
        }
        // The key was absent and the type does not know it: an unknown key (the field
        // itself when the assignment gave its whole table).
        let key = if inside { at } else { key };
        let parent = key.rsplit_once('.').map(|(p, _)| p).unwrap_or("");
        let extra: Vec<String> = expected_fields(main)
            .iter()
            .map(|f| join(parent, f))
            .collect();
        return format!(
            "--set {}: unknown key `{key}`{}",
            a.display(),
            suggestion(key, cx, &extra)
        );
    }
    if own {
        format!(
            "--set {}: {main} (`{key}` = {}){}",
            a.display(),
            display_value(&a.value),
            super::plugin_hint(main, key)
        )
    } else {
        format!(
            "--set {}: {main} at `{at}` (`{key}` = {})",
            a.display(),
            display_value(&a.value)
        )
    }
}
