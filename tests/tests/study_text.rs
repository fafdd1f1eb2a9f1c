//! The study's write-up held to its data: `docs/study/study.md` is what `learner study`
//! regenerates from the committed CSVs; every interval `docs/study.md` quotes is one of
//! its tables'; in the part that reads the tables (from the headline to the end of what
//! the study does not show) every decimal number and every "k of n" is one study.md
//! holds; and every count it states (seeds per condition, runs, the exact test's
//! splits) is the data's.

use std::path::{Path, PathBuf};

use integration_tests::TempDir;

fn docs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().join("docs")
}

/// Every `[a, b]` of two decimal numbers in `text` (a quoted interval), as written.
fn intervals(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (i, _) in text.match_indices('[') {
        let Some(end) = text[i..].find(']') else { continue };
        let inner = &text[i + 1..i + end];
        let parts: Vec<&str> = inner.split(", ").collect();
        let number = |p: &str| p.contains('.') && p.trim_start_matches(['-', '−']).parse::<f64>().is_ok();
        if parts.len() == 2 && parts.iter().all(|p| number(p)) {
            out.push(format!("[{inner}]"));
        }
    }
    out
}

/// Seeds per (experiment, condition) of a study CSV.
fn seeds(csv: &str) -> std::collections::BTreeMap<(String, String), usize> {
    let mut m = std::collections::BTreeMap::new();
    for l in csv.lines().skip(1).filter(|l| !l.is_empty()) {
        let f: Vec<&str> = l.split(',').collect();
        *m.entry((f[0].to_string(), f[1].to_string())).or_insert(0) += 1;
    }
    m
}

/// C(2n, n), written with thin spaces as the text writes thousands.
fn splits(n: usize) -> String {
    let c = (0..n).fold(1u128, |c, k| c * (2 * n - k) as u128 / (k + 1) as u128);
    let digits = c.to_string();
    let mut out = String::new();
    for (i, ch) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(' ');
        }
        out.push(ch);
    }
    out
}

/// The part of `docs/study.md` that reads the tables: from the headline to the
/// recorded episodes.
fn readings(text: &str) -> &str {
    let start = text.find("## The headline").expect("docs/study.md has a headline section");
    let end = text[start..].find("## Recorded episodes").map_or(text.len(), |e| start + e);
    &text[start..end]
}

const SUPERSCRIPTS: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];

/// Every decimal number in `text` as study.md writes it: `5.3·10⁻⁴` as `5.3e-4`.
fn decimals(text: &str) -> Vec<String> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let boundary = i == 0 || !(chars[i - 1].is_ascii_digit() || chars[i - 1] == '.');
        if !(chars[i].is_ascii_digit() && boundary) {
            i += 1;
            continue;
        }
        let mut j = i;
        while j < chars.len() && chars[j].is_ascii_digit() {
            j += 1;
        }
        if j + 1 < chars.len() && chars[j] == '.' && chars[j + 1].is_ascii_digit() {
            j += 1;
            while j < chars.len() && chars[j].is_ascii_digit() {
                j += 1;
            }
            let mut number: String = chars[i..j].iter().collect();
            let rest: String = chars[j..].iter().take(4).collect();
            if rest.starts_with("·10⁻") {
                let mut k = j + 4;
                let mut exponent = String::new();
                while let Some(d) = chars.get(k).and_then(|c| SUPERSCRIPTS.iter().position(|s| s == c)) {
                    exponent.push_str(&d.to_string());
                    k += 1;
                }
                number = format!("{number}e-{exponent}");
                j = k;
            }
            out.push(number);
        }
        i = j.max(i + 1);
    }
    out
}

/// Whether `tables` holds `number` as a whole number (not inside a longer one).
fn holds_number(tables: &str, number: &str) -> bool {
    tables.match_indices(number).any(|(at, _)| {
        let before = tables[..at].chars().next_back();
        let after = tables[at + number.len()..].chars().next();
        let part = |c: Option<char>| c.is_some_and(|c| c.is_ascii_digit() || c == '.');
        !part(before) && !part(after)
    })
}

/// Every "k of n" count in `text` (both whole numbers), as study.md writes it: `k/n`.
fn counts(text: &str) -> Vec<String> {
    let words: Vec<&str> = text.split_whitespace().collect();
    let whole = |w: &str| {
        let w = w.trim_matches(|c: char| !c.is_ascii_digit());
        (!w.is_empty() && w.chars().all(|c| c.is_ascii_digit())).then(|| w.to_string())
    };
    words
        .windows(3)
        .filter(|w| w[1] == "of")
        .filter_map(|w| Some(format!("{}/{}", whole(w[0])?, whole(w[2])?)))
        .collect()
}

/// The conditions that are the original setting, one run per seed shared by their
/// experiments (`scripts/experiments.sh` links them).
const SHARED: [(&str, &str); 7] = [
    ("aa", "a"),
    ("algo", "dqn"),
    ("epsilon", "eps-0.09"),
    ("faithful", "faithful"),
    ("frames", "k-4"),
    ("replay", "replay"),
    ("target", "target"),
];

/// The runs of a study CSV: its rows, a shared run counted once (its rows, checked
/// to be the same but for experiment and condition).
fn distinct_runs(csv: &str) -> usize {
    let mut shared = std::collections::BTreeMap::new();
    let mut runs = 0;
    for l in csv.lines().skip(1).filter(|l| !l.is_empty()) {
        let f: Vec<&str> = l.splitn(3, ',').collect();
        if !SHARED.contains(&(f[0], f[1])) {
            runs += 1;
        } else if let Some(other) = shared.insert(f[2].split(',').next().unwrap().to_string(), f[2].to_string()) {
            assert_eq!(other, f[2], "the shared reference runs differ between experiments");
        }
    }
    runs + shared.len()
}

#[test]
fn the_study_text_quotes_what_its_data_regenerates() {
    let study = docs().join("study");
    let tmp = TempDir::new("study-text");
    for f in ["study.csv", "long.csv", "curves.csv"] {
        std::fs::copy(study.join(f), tmp.path().join(f)).unwrap();
    }
    let out = integration_tests::run("report", &["study", "--dir", &tmp.join("")]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let tables = std::fs::read_to_string(study.join("study.md")).unwrap();
    let regenerated = std::fs::read_to_string(tmp.path().join("study.md")).unwrap();
    assert!(tables == regenerated, "docs/study/study.md is not what learner study regenerates from the CSVs");
    let text = std::fs::read_to_string(docs().join("study.md")).unwrap();
    let stale: Vec<String> = intervals(&text).into_iter().filter(|q| !tables.contains(q.as_str())).collect();
    assert!(stale.is_empty(), "intervals docs/study.md quotes that study.md does not hold: {stale:?}");
    let read = readings(&text);
    let absent: Vec<String> = decimals(read).into_iter().filter(|d| !holds_number(&tables, d)).collect();
    assert!(absent.is_empty(), "numbers docs/study.md's readings quote that study.md does not hold: {absent:?}");
    let absent: Vec<String> = counts(read).into_iter().filter(|c| !holds_number(&tables, c)).collect();
    assert!(absent.is_empty(), "counts docs/study.md's readings state that study.md does not hold: {absent:?}");
    for csv in ["study.csv", "long.csv"] {
        let rows = distinct_runs(&std::fs::read_to_string(study.join(csv)).unwrap());
        assert!(text.contains(&format!("{rows} runs")), "{csv} has {rows} runs, the text never says so");
        let per = seeds(&std::fs::read_to_string(study.join(csv)).unwrap());
        let n = *per.values().next().unwrap();
        assert!(per.values().all(|&k| k == n), "{csv}: conditions with other seed counts: {per:?}");
        assert!(text.contains(&format!("{n} seeds")), "{csv} has {n} seeds per condition, the text never says so");
        let words: Vec<&str> = text.split_whitespace().collect();
        let other: Vec<String> = words
            .windows(2)
            .filter(|w| w[1].trim_end_matches(|c: char| !c.is_alphabetic()) == "seeds")
            .filter(|w| w[0].parse::<usize>().is_ok_and(|k| k != n))
            .map(|w| w.join(" "))
            .collect();
        assert!(other.is_empty(), "{csv} has {n} seeds per condition, the text says {other:?}");
        assert!(text.contains(&splits(n)), "{csv}: {n} against {n} has {} splits, the text never says so", splits(n));
    }
}

/// The readers the test above relies on find what they should, and only that.
#[test]
fn the_text_readers_find_numbers_counts_and_intervals() {
    assert_eq!(splits(10), "184 756");
    assert_eq!(
        decimals("P 0.51, p 5.3·10⁻⁴ and 2.2e-5; k = 1.5. 20 runs, 3.10"),
        ["0.51", "5.3e-4", "2.2", "1.5", "3.10"]
    );
    assert!(holds_number("| 19.6 | 0.50 |", "19.6") && !holds_number("| 119.6 | 0.50 |", "19.6"));
    assert!(!holds_number("0.50", "0.5") && holds_number("(4/10)", "4/10") && !holds_number("14/10", "4/10"));
    assert_eq!(counts("9 of 10 runs, (3 of 25) and 0 of 6922. One of them; 2 of each"), ["9/10", "3/25", "0/6922"]);
    assert_eq!(intervals("P 0.51 [0.23, 0.77], clamp [−1, 1], [−0.5, 2.0]"), ["[0.23, 0.77]", "[−0.5, 2.0]"]);
}
