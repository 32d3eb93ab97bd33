//! `objects.md`: the per-object metrics as a Markdown table, mean last.

use crate::metrics::{MetricsBlock, MetricsReport};

/// A column: its header and how to read its value.
type Column = (&'static str, fn(&MetricsBlock) -> f64);

/// The table's metric columns.
const COLUMNS: [Column; 9] = [
    ("ADD AUC", |b| b.add_auc),
    ("ADD-S AUC", |b| b.adds_auc),
    ("Proj.2D AUC", |b| b.proj2d_auc),
    ("ADD <0.1d", |b| b.add_recall_01d),
    ("ADD-S <0.1d", |b| b.adds_recall_01d),
    ("Proj.2D <5px", |b| b.proj2d_recall_5px),
    ("(5°, 5cm)", |b| b.rete_5deg_5cm),
    ("AR MSSD", |b| b.mssd_ar),
    ("AR MSPD", |b| b.mspd_ar),
];

/// The report as a Markdown table (percentages), one row per object and the mean.
pub fn objects_table(report: &MetricsReport) -> String {
    let header: Vec<&str> = COLUMNS.iter().map(|c| c.0).collect();
    let mut text =
        format!("| object | frames | {} |\n|---|---:|{}\n", header.join(" | "), "---:|".repeat(COLUMNS.len()));
    let row = |name: &str, block: &MetricsBlock| {
        let values: Vec<String> = COLUMNS.iter().map(|c| format!("{:.1}", c.1(block))).collect();
        format!("| {name} | {} | {} |\n", block.frames, values.join(" | "))
    };
    for (name, block) in &report.objects {
        text += &row(name, block);
    }
    text + &row("**mean**", &report.mean)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    #[test]
    fn one_row_per_object_and_the_mean() {
        let block = MetricsBlock { add_auc: 12.345, frames: 3, ..MetricsBlock::default() };
        let report = MetricsReport { objects: BTreeMap::from([("7".to_string(), block.clone())]), mean: block };
        let text = objects_table(&report);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4, "{text}");
        assert!(lines[2].starts_with("| 7 | 3 | 12.3 |"), "{text}");
        assert!(lines[3].starts_with("| **mean** | 3 | 12.3 |"), "{text}");
        assert_eq!(lines[0].matches('|').count(), lines[1].matches('|').count());
    }
}
