//! The INI layer of WIF, read the way weaving programs write it rather
//! than the way the 1997 text says: section and key names in any case and
//! spacing, CRLF and LF mixed, `;` comments on their own line or after a
//! value, lines before the first section, duplicate keys and sections,
//! lines without `=`, and private or vendor sections holding anything.
//! Each liberty taken is a warning. Written here rather than with
//! rust-ini, which is strict where these files are loose and says nothing
//! of what it tolerated; the rules follow the WIF-Format group's guide to
//! the format as used (github.com/WIF-Format/WIFStandard).

use std::collections::BTreeMap;

use super::WifWarning;

/// The sections of WIF 1.1; any other (not `PRIVATE …`) is a vendor's.
const KNOWN: &[&str] = &[
    "WIF",
    "CONTENTS",
    "TRANSLATIONS",
    "COLOR PALETTE",
    "WARP SYMBOL PALETTE",
    "WEFT SYMBOL PALETTE",
    "TEXT",
    "WEAVING",
    "WARP",
    "WEFT",
    "NOTES",
    "TIEUP",
    "COLOR TABLE",
    "WARP SYMBOL TABLE",
    "WEFT SYMBOL TABLE",
    "THREADING",
    "WARP THICKNESS",
    "WARP THICKNESS ZOOM",
    "WARP SPACING",
    "WARP SPACING ZOOM",
    "WARP COLORS",
    "WARP SYMBOLS",
    "TREADLING",
    "LIFTPLAN",
    "WEFT THICKNESS",
    "WEFT THICKNESS ZOOM",
    "WEFT SPACING",
    "WEFT SPACING ZOOM",
    "WEFT COLORS",
    "WEFT SYMBOLS",
    "BITMAP IMAGE",
    "BITMAP IMAGE DATA",
    "BITMAP FILE",
];

/// One `key=value` line.
pub(super) struct Entry {
    /// As written (trimmed), for messages.
    pub key: String,
    pub value: String,
}

pub(super) struct Section {
    /// As the file names it, upper case with single spaces.
    pub name: String,
    /// By normalized key; a later duplicate replaces an earlier one.
    entries: BTreeMap<String, Entry>,
}

impl Section {
    /// The value of `key` (any case and spacing), without a trailing comment.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.entries
            .get(&key_of(key))
            .map(|e| strip_comment(&e.value))
    }

    /// Every entry, in key order (numbers as text: callers sort by number).
    pub fn entries(&self) -> impl Iterator<Item = &Entry> {
        self.entries.values()
    }
}

/// A file's sections, by name.
pub(super) struct Ini {
    sections: BTreeMap<String, Section>,
}

impl Ini {
    /// A section (any case and spacing); an empty one counts as absent.
    pub fn section(&self, name: &str) -> Option<&Section> {
        self.sections
            .get(&section_of(name))
            .filter(|s| !s.entries.is_empty())
    }
}

/// Upper case, runs of blanks as one space: `[Warp  colors]` is `WARP COLORS`.
fn section_of(name: &str) -> String {
    name.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .to_ascii_uppercase()
}

/// Lower case without blanks, `_` or `-`: `Rising Shed`, `risingshed` and
/// `RISING_SHED` are one key.
fn key_of(key: &str) -> String {
    key.chars()
        .filter(|c| !c.is_whitespace() && *c != '_' && *c != '-')
        .collect::<String>()
        .to_ascii_lowercase()
}

/// A value without the comment a `;` starts (numbers and booleans only
/// carry one; every value this reader parses is one of those).
pub(super) fn strip_comment(value: &str) -> &str {
    value.split(';').next().unwrap_or("").trim()
}

/// Reads `text`; what it had to overlook goes to `warnings`.
pub(super) fn read(text: &str, warnings: &mut Vec<WifWarning>) -> Ini {
    let mut sections: BTreeMap<String, Section> = BTreeMap::new();
    let mut current: Option<String> = None;
    let mut before_first = 0usize;
    let mut no_equals: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    let mut duplicates: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut reopened: Vec<String> = Vec::new();
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with(';') || line.starts_with('#') {
            continue;
        }
        if let Some(inner) = line.strip_prefix('[').and_then(|l| l.split(']').next())
            && line.contains(']')
        {
            let name = section_of(inner);
            if sections.contains_key(&name) && !reopened.contains(&name) {
                reopened.push(name.clone());
            }
            sections.entry(name.clone()).or_insert_with(|| Section {
                name: name.clone(),
                entries: BTreeMap::new(),
            });
            current = Some(name);
            continue;
        }
        let Some(name) = current.clone() else {
            before_first += 1;
            continue;
        };
        let private = name.starts_with("PRIVATE") || !KNOWN.contains(&name.as_str());
        let Some((key, value)) = line.split_once('=') else {
            // A private section may hold anything but a line opening with `[`.
            if !private {
                no_equals.entry(name).or_default().push(n + 1);
            }
            continue;
        };
        let section = sections.get_mut(&name).expect("opened above");
        let entry = Entry {
            key: key.trim().to_owned(),
            value: value.trim().to_owned(),
        };
        if let Some(old) = section.entries.insert(key_of(key), entry)
            && !private
        {
            duplicates.entry(name).or_default().push(old.key);
        }
    }
    if before_first > 0 {
        warnings.push(WifWarning::new(
            "",
            "",
            format!("{before_first} lines before the first section ignored"),
        ));
    }
    for (section, lines) in no_equals {
        warnings.push(WifWarning::new(
            &section,
            "",
            format!(
                "{} lines without `=` ignored (line {})",
                lines.len(),
                list(&lines)
            ),
        ));
    }
    for (section, keys) in duplicates {
        warnings.push(WifWarning::new(
            &section,
            &keys[0],
            format!(
                "written more than once ({}): the last is used",
                keys.join(", ")
            ),
        ));
    }
    for section in reopened {
        warnings.push(WifWarning::new(
            &section,
            "",
            "the section appears more than once: read as one",
        ));
    }
    for name in sections.keys() {
        if !name.starts_with("PRIVATE") && !KNOWN.contains(&name.as_str()) {
            warnings.push(WifWarning::new(
                name,
                "",
                "not a WIF 1.1 section (a vendor's, not named PRIVATE): ignored",
            ));
        }
    }
    Ini { sections }
}

/// The first few of a list, for messages.
pub(super) fn list<T: std::fmt::Display>(items: &[T]) -> String {
    let shown: Vec<String> = items.iter().take(5).map(|i| i.to_string()).collect();
    if items.len() > 5 {
        format!("{}, …", shown.join(", "))
    } else {
        shown.join(", ")
    }
}
