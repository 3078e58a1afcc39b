//! Mutations of a TOML document for the loaders' fuzz tests (issue 16, item 10): lines deleted,
//! duplicated (duplicate keys and tables), swapped, values replaced (numbers near and far from
//! the ranges, NaN-like, huge and negative ones, strings of a vocabulary and random ones,
//! arrays, garbage) and random bytes written over the text. A value is replaced mostly by one
//! of its own type, so that the mutation reaches the validation behind the TOML parser.

use proptest::prelude::*;

/// Replacement values as TOML text, one of each type, and whether to ignore the original's type.
#[derive(Clone, Debug)]
pub struct Values {
    float: String,
    integer: String,
    string: String,
    array: String,
    any: String,
    retype: bool,
}

impl Values {
    /// The value for a line whose value was `old`.
    fn for_old(&self, old: &str) -> &str {
        let old = old.trim();
        if self.retype {
            &self.any
        } else if old.starts_with('"') {
            &self.string
        } else if old.starts_with('[') {
            &self.array
        } else if old.contains('.') {
            &self.float
        } else if old.parse::<i64>().is_ok() {
            &self.integer
        } else {
            &self.any
        }
    }
}

/// Floats near and far from the ranges, NaN-like, infinite, huge and tiny.
fn float() -> impl Strategy<Value = String> {
    prop_oneof![
        (-100.0f64..200.0).prop_map(|x| format!("{x:?}")),
        (0.0f64..2.0).prop_map(|x| format!("{x:?}")),
        any::<f64>().prop_map(|x| format!("{x:e}")),
        prop::sample::select(vec![
            "nan",
            "+nan",
            "-nan",
            "inf",
            "+inf",
            "-inf",
            "-0.0",
            "0.0",
            "1e308",
            "1e400",
            "-1e308",
            "5e-324",
            "1e-300",
            "1.0",
            "90.0",
            "89.999",
            "50.0",
            "1000.0",
            "1000.0001",
            "10000.0",
        ])
        .prop_map(str::to_owned),
    ]
}

/// Integers near and far from the ranges, at and past the ends of u8, u16, u32, i64 and u64.
fn integer() -> impl Strategy<Value = String> {
    prop_oneof![
        (0i64..300).prop_map(|x| x.to_string()),
        any::<i64>().prop_map(|x| x.to_string()),
        prop::sample::select(vec![
            "-1",
            "0",
            "1",
            "15",
            "16",
            "50",
            "51",
            "99",
            "100",
            "250",
            "251",
            "255",
            "256",
            "65536",
            "100000000",
            "4294967295",
            "4294967296",
            "9223372036854775807",
            "18446744073709551615",
            "18446744073709551616",
            "1_000",
            "0x10",
        ])
        .prop_map(str::to_owned),
    ]
}

/// A string of `words` (TOML text, quoted) or a random one.
fn string(words: &'static [&'static str]) -> impl Strategy<Value = String> {
    prop_oneof![prop::sample::select(words).prop_map(str::to_owned), "[ -~]{0,12}".prop_map(|s| format!("{s:?}"))]
}

/// Arrays of 0 to 4 elements: numbers, strings of `words`, arrays of numbers.
fn array(words: &'static [&'static str]) -> impl Strategy<Value = String> {
    let element = prop_oneof![
        4 => float(),
        1 => integer(),
        2 => string(words),
        1 => prop::collection::vec(float(), 0..4).prop_map(|v| format!("[{}]", v.join(", "))),
    ];
    prop::collection::vec(element, 0..5).prop_map(|v| format!("[{}]", v.join(", ")))
}

/// Anything: booleans, tables, dates, garbage too.
fn any_value(words: &'static [&'static str]) -> impl Strategy<Value = String> {
    prop_oneof![
        float(),
        integer(),
        string(words),
        array(words),
        prop::sample::select(vec!["true", "false", "{}", "1979-05-27T07:32:00Z", "'''x'''", "=", ""])
            .prop_map(str::to_owned),
        "[ -~]{0,12}",
    ]
}

fn values(words: &'static [&'static str]) -> impl Strategy<Value = Values> {
    (float(), integer(), string(words), array(words), any_value(words), prop::bool::weighted(0.2))
        .prop_map(|(float, integer, string, array, any, retype)| Values { float, integer, string, array, any, retype })
}

/// One edit of the text, its line numbers taken modulo the line count.
#[derive(Clone, Debug)]
pub enum Edit {
    Delete(usize),
    Duplicate(usize),
    Swap(usize, usize),
    /// The value of the n-th `key = value` line.
    Value(usize, Values),
    /// Bytes written over the text from an offset (the text read back lossily as UTF-8).
    Bytes(usize, Vec<u8>),
}

/// 1 to 3 edits; replaced values are strings of `words` (TOML text, quoted) or random ones.
pub fn edits(words: &'static [&'static str]) -> impl Strategy<Value = Vec<Edit>> {
    let edit = prop_oneof![
        1 => any::<usize>().prop_map(Edit::Delete),
        1 => any::<usize>().prop_map(Edit::Duplicate),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Edit::Swap(a, b)),
        6 => (any::<usize>(), values(words)).prop_map(|(k, v)| Edit::Value(k, v)),
        1 => (any::<usize>(), prop::collection::vec(any::<u8>(), 1..8)).prop_map(|(at, b)| Edit::Bytes(at, b)),
    ];
    prop::collection::vec(edit, 1..4)
}

/// `text` with `edits` applied in order.
pub fn apply(text: &str, edits: &[Edit]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    for e in edits {
        let n = lines.len().max(1);
        match e {
            Edit::Delete(i) if !lines.is_empty() => {
                lines.remove(i % n);
            }
            Edit::Duplicate(i) if !lines.is_empty() => {
                let l = lines[i % n].clone();
                lines.insert(i % n, l);
            }
            Edit::Swap(a, b) if !lines.is_empty() => lines.swap(a % n, b % n),
            Edit::Value(k, v) => {
                let keyed: Vec<usize> = (0..lines.len())
                    .filter(|&i| !lines[i].trim_start().starts_with('#') && lines[i].contains(" = "))
                    .collect();
                if let Some(&i) = keyed.get(k % keyed.len().max(1)) {
                    let (key, old) = lines[i].split_once(" = ").unwrap_or_default();
                    lines[i] = format!("{key} = {}", v.for_old(old));
                }
            }
            Edit::Bytes(at, bytes) => {
                let mut b = lines.join("\n").into_bytes();
                let at = at % b.len().max(1);
                for (i, x) in bytes.iter().enumerate() {
                    if let Some(slot) = b.get_mut(at + i) {
                        *slot = *x;
                    }
                }
                lines = String::from_utf8_lossy(&b).lines().map(str::to_owned).collect();
            }
            _ => {}
        }
    }
    lines.join("\n")
}
