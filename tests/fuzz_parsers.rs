//! Property-based tests of the parsers (issue 19): cameras.json, Hugin `.pto` and the capture-grid
//! grammar, on random text and on valid files mutated (characters replaced, inserted, deleted;
//! numbers swapped for extremes such as `1e308`, `-0`, `1e-300`, `nan`). None may panic, and
//! whatever they accept must hold only finite, bounded numbers: the invariants every later stage
//! relies on (unit quaternions, a plausible focal length, names each once and inside the folder).

use proptest::prelude::*;

use spheremosaic::cameras::{CameraEntry, CameraSet};
use spheremosaic::formats::pto::{from_pto, to_pto};
use spheremosaic::geometry::rotation::from_yaw_pitch_roll;
use spheremosaic::geometry::Intrinsics;
use spheremosaic::graph::Grid;

fn valid_set() -> CameraSet {
    let images = (0..4)
        .map(|i| {
            let q = from_yaw_pitch_roll((i as f64 * 50.0).to_radians(), 0.1, 0.0);
            let mut e = CameraEntry::new(format!("img_{i}.png"), 64, 48, q);
            if i == 2 {
                e.focal = Some(58.0);
                e.gain = Some([1.1, 1.0, 0.9]);
            }
            e
        })
        .collect();
    let mut k = Intrinsics::from_hfov(60.0, 64, 48).unwrap();
    k.k1 = -0.02;
    let mut set = CameraSet::new(k, images);
    set.vignetting = Some([-0.1, 0.0, 0.0]);
    set.adjacency = Some(vec![[0, 1], [1, 2], [2, 3], [3, 0]]);
    set
}

/// Numbers a hostile file might hold.
const EXTREMES: [&str; 14] = [
    "1e308",
    "-1e308",
    "1e-300",
    "-0",
    "0",
    "nan",
    "inf",
    "-inf",
    "4294967296",
    "1.5",
    "-1",
    "18446744073709551616",
    "1e400",
    "99999999999",
];

/// One edit of a text: replace, insert or delete a character, or swap a number for an extreme.
#[derive(Clone, Debug)]
enum Edit {
    Replace(usize, char),
    Insert(usize, char),
    Delete(usize),
    Number(usize, usize),
}

fn edits(alphabet: &'static str) -> impl Strategy<Value = Vec<Edit>> {
    let ch = proptest::sample::select(alphabet.chars().collect::<Vec<_>>());
    let edit = prop_oneof![
        (any::<usize>(), ch.clone()).prop_map(|(i, c)| Edit::Replace(i, c)),
        (any::<usize>(), ch).prop_map(|(i, c)| Edit::Insert(i, c)),
        any::<usize>().prop_map(Edit::Delete),
        (any::<usize>(), 0..EXTREMES.len()).prop_map(|(i, k)| Edit::Number(i, k)),
    ];
    proptest::collection::vec(edit, 1..6)
}

fn apply(text: &str, edits: &[Edit]) -> String {
    let mut c: Vec<char> = text.chars().collect();
    for e in edits {
        let n = c.len().max(1);
        match *e {
            Edit::Replace(i, x) if !c.is_empty() => c[i % n] = x,
            Edit::Insert(i, x) => c.insert(i % (c.len() + 1), x),
            Edit::Delete(i) if !c.is_empty() => {
                c.remove(i % n);
            }
            Edit::Number(i, k) => {
                // the number token at or after position i
                let starts: Vec<usize> = (0..c.len())
                    .filter(|&j| {
                        (c[j].is_ascii_digit() || c[j] == '-')
                            && (j == 0 || !(c[j - 1].is_ascii_alphanumeric() || c[j - 1] == '.'))
                    })
                    .collect();
                if let Some(&s) = starts.get(i % starts.len().max(1)) {
                    let mut e = s + 1;
                    while e < c.len() && (c[e].is_ascii_digit() || ".eE+-".contains(c[e])) {
                        e += 1;
                    }
                    c.splice(s..e, EXTREMES[k].chars());
                }
            }
            _ => {}
        }
    }
    c.into_iter().collect()
}

/// What every accepted camera set must satisfy.
fn check_accepted(set: &CameraSet) {
    let k = set.intrinsics;
    assert!(k.f.is_finite() && k.f > 0.0, "f {}", k.f);
    assert!(k.cx.is_finite() && k.cy.is_finite() && k.k1.is_finite() && k.k2.is_finite());
    let mut names = std::collections::HashSet::new();
    for (i, e) in set.images.iter().enumerate() {
        // Within 1e-6 of unit a file's quaternion is kept as written; beyond, it is normalised.
        let n = e.q.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((n - 1.0).abs() <= 1e-6, "image {i}: |q| = {n}");
        assert!((8..=1 << 20).contains(&e.width) && (8..=1 << 20).contains(&e.height));
        assert!(set.intrinsics_of(i).f.is_finite());
        assert!(e.focal.is_none_or(|f| f.is_finite() && f > 0.0));
        assert!(e
            .gain
            .is_none_or(|g| g.iter().all(|v| v.is_finite() && *v > 0.0)));
        assert!(names.insert(e.name.clone()), "duplicate {}", e.name);
        assert!(!e.name.starts_with('/') && !e.name.split('/').any(|c| c == ".."));
    }
    assert!(set
        .vignetting
        .is_none_or(|b| b.iter().all(|v| v.is_finite())));
    // The pair graph is readable (valid indices) or refused in words, never a panic.
    let _ = set.pairs();
    let _ = set.to_json_string();
}

const JSON_ALPHABET: &str = "0123456789.-+eE\"',:[]{} \nnulltruefalsqwxyz\\/\u{0}é";

proptest! {
    #![proptest_config(ProptestConfig { cases: 1500, ..ProptestConfig::default() })]

    #[test]
    fn cameras_json_random_text_never_panics(text in "\\PC{0,300}") {
        if let Ok(set) = CameraSet::from_json_str(&text) {
            check_accepted(&set);
        }
    }

    #[test]
    fn cameras_json_mutated_never_panics_and_accepts_only_sound_sets(e in edits(JSON_ALPHABET)) {
        let text = apply(&valid_set().to_json_string(), &e);
        if let Ok(set) = CameraSet::from_json_str(&text) {
            check_accepted(&set);
        }
    }

    #[test]
    fn pto_random_text_never_panics(lines in proptest::collection::vec("(i|p|m|v|#)?[ a-zA-Z0-9=.\"+-]{0,60}", 0..8)) {
        let text = lines.join("\n");
        if let Ok(set) = from_pto(&text) {
            check_accepted(&set);
        }
    }

    #[test]
    fn pto_mutated_never_panics_and_accepts_only_sound_sets(e in edits("0123456789.-+eE=\" \nivywhpranbcdefRaEev")) {
        let text = apply(&to_pto(&valid_set(), 1024, "").unwrap(), &e);
        if let Ok(set) = from_pto(&text) {
            check_accepted(&set);
        }
    }

    #[test]
    fn grid_grammar_never_panics_and_accepts_only_bounded_rows(text in "[0-9.eE+:, -]{0,40}|[0-9:,.]{0,20}(nan|inf|1e308|1e-300|-0)[0-9:,.]{0,10}") {
        if let Ok(g) = Grid::parse(&text) {
            assert!(!g.rows.is_empty());
            for r in &g.rows {
                assert!((-90.0..=90.0).contains(&r.pitch_deg), "{text}: pitch {}", r.pitch_deg);
                assert!((1..=10_000).contains(&r.count));
                assert!((-360.0..=360.0).contains(&r.yaw0_deg), "{text}: yaw0 {}", r.yaw0_deg);
                assert!(r.yaw_step_deg.is_none_or(|s| (0.1..=360.0).contains(&s.abs())), "{text}");
            }
            for q in g.rotations() {
                let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                assert!((n - 1.0).abs() < 1e-9, "{text}: |q| = {n}");
            }
        }
    }
}

#[test]
fn the_mutations_reach_acceptance_too() {
    // A corpus whose every mutation is refused would prove little about what is accepted: some
    // mutations of the valid files must still parse (checked by the properties above).
    let text = valid_set().to_json_string();
    let ok = (0..200)
        .filter(|&i| {
            let t = apply(&text, &[Edit::Number(i * 7, i % EXTREMES.len())]);
            CameraSet::from_json_str(&t).is_ok()
        })
        .count();
    assert!(
        ok > 10 && ok < 190,
        "{ok} of 200 single-number mutations accepted"
    );
}
