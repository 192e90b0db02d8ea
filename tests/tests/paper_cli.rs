//! `rgmp paper` end to end at the smallest sizes: all five tables laid out like the paper's,
//! every cell of ours a measured number, the trials written, the plot drawn, and `--resume`
//! redoing nothing.

use rgmp_tests::{run_err, run_ok};

/// Every `| ... |` row of the table under the heading that starts with `heading`.
fn table_rows<'a>(md: &'a str, heading: &str) -> Vec<Vec<&'a str>> {
    let start = md
        .find(heading)
        .unwrap_or_else(|| panic!("{heading} missing:\n{md}"));
    md[start..]
        .lines()
        .skip(1)
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .map(|l| l.trim_matches('|').split('|').map(str::trim).collect())
        .collect()
}

/// A cell of ours: "m ± h" with both numbers in [0, 1] (then, maybe, the paper's in brackets).
fn is_measured(cell: &str) -> bool {
    let ours = cell.split(" [").next().unwrap_or_default();
    let Some((m, h)) = ours.split_once(" ± ") else {
        return false;
    };
    let (Ok(m), Ok(h)) = (m.parse::<f64>(), h.parse::<f64>()) else {
        return false;
    };
    (0.0..=1.0).contains(&m) && (0.0..=1.0).contains(&h)
}

#[test]
fn paper_writes_all_five_tables_of_measured_cells_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "paper", "--quick", "--demos", "4", "--epochs", "1", "--trials", "1", "--out", "p",
    ];
    let out = run_ok(dir.path(), &args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("paper.md"), "{stdout}");
    let p = dir.path().join("p");
    let md = std::fs::read_to_string(p.join("paper.md")).unwrap();
    // (heading, rows, columns of ours per row after the label columns)
    let layout = [
        ("## Table 1", 8, 2, 15),
        ("## Table 2", 5, 1, 5),
        ("## Table 3", 4, 2, 6),
        ("## Table 4", 4, 3, 4),
        ("## Table 5", 2, 1, 5),
    ];
    for (heading, rows, labels, cells) in layout {
        let t = table_rows(&md, heading);
        // The header, the separator, then the rows.
        assert_eq!(t.len(), rows + 2, "{heading}:\n{md}");
        for row in &t[2..] {
            assert!(row.len() >= labels + cells, "{heading}: {row:?}");
            let ours = &row[labels..labels + cells];
            for (i, cell) in ours.iter().enumerate() {
                // Acc_t (the middle of each Acc_s / Acc_t / Acc triple of Tables 1 and 3) is
                // undefined, "—", exactly when no trial got the right skill.
                let triples = cells % 3 == 0 && cells > 5;
                if triples && i % 3 == 1 && cell.starts_with('—') {
                    assert!(ours[i - 1].starts_with("0.00 ±"), "{heading}: {row:?}");
                    continue;
                }
                assert!(
                    is_measured(cell),
                    "{heading}: {cell:?} is not measured, in {row:?}"
                );
            }
        }
    }
    // The paper's figures sit beside ours, in brackets: e.g. its RGMP Fanta 0.98 in Table 2.
    let t2 = table_rows(&md, "## Table 2");
    let argn = t2.iter().find(|r| r[0].starts_with("ARGN")).unwrap();
    assert!(argn[1].ends_with("[0.98]"), "{argn:?}");
    assert!(p.join("table5.png").is_file());
    // The Rerun recording holds every cell's trial outcomes; each cell has its timeline file.
    let paths = rgmp_rerun::entity_paths(&p.join("paper.rrd")).unwrap();
    assert!(
        paths
            .iter()
            .any(|e| e.trim_start_matches('/') == "paper/t2/argn/s0/executed"),
        "{paths:?}"
    );
    let traces = std::fs::read_to_string(p.join("cells/t2__argn__s0.traces.jsonl")).unwrap();
    assert_eq!(traces.lines().count(), 4, "one line per trial of 4 objects");
    let trials = std::fs::read_to_string(p.join("trials.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(trials.lines().next().unwrap()).unwrap();
    assert!(
        first["cell"].is_string() && first["trial"]["scene_seed"].is_u64(),
        "{first}"
    );

    // Resuming a finished run measures nothing again.
    let again = run_ok(dir.path(), &[&args[..], &["--resume"]].concat());
    let log = String::from_utf8_lossy(&again.stderr);
    assert!(
        !log.contains("training ") && !log.contains("evaluating "),
        "{log}"
    );
    assert_eq!(std::fs::read_to_string(p.join("paper.md")).unwrap(), md);
    // Other settings are refused on resume.
    let err = run_err(
        dir.path(),
        &["paper", "--quick", "--demos", "5", "--out", "p", "--resume"],
    );
    assert!(err.contains("other settings"), "{err}");
}
