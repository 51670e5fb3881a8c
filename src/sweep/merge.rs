//! Merging shards: the tables of one sweep, checked to hold every run id exactly once.

use std::path::{Path, PathBuf};

use super::table::{RunRow, Table, TableMeta};
use super::{SweepError, read_parquet};

/// Ids as short text: `3, 7-9, 12`, the first `limit` runs of them.
fn ranges(ids: &[u64], limit: usize) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < ids.len() && parts.len() < limit {
        let start = ids[i];
        let mut end = start;
        while i + 1 < ids.len() && ids[i + 1] == end + 1 {
            i += 1;
            end = ids[i];
        }
        parts.push(if end == start {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    if i < ids.len() {
        parts.push("...".into());
    }
    parts.join(", ")
}

/// Read the shards at `paths` and merge them into one table in run-id order. Errors: a file
/// that is not a table, tables of different sweeps, or run ids missing or duplicated (the
/// error names them, and the files that hold a duplicate).
pub fn merge(paths: &[PathBuf]) -> Result<Table, SweepError> {
    let Some(first_path) = paths.first() else {
        return Err(SweepError::Table("merge needs at least one table".into()));
    };
    let mut tables: Vec<(&Path, Table)> = Vec::with_capacity(paths.len());
    for p in paths {
        tables.push((p, read_parquet(p)?));
    }
    let first = &tables[0].1;
    let (fingerprint, total, inputs) = (
        first.meta.fingerprint,
        first.meta.total_runs,
        first.inputs.clone(),
    );
    for (p, t) in &tables[1..] {
        if t.meta.fingerprint != fingerprint || t.meta.total_runs != total || t.inputs != inputs {
            return Err(SweepError::Table(format!(
                "{} and {} come from different sweeps (fingerprints {:016x} and {:016x})",
                first_path.display(),
                p.display(),
                fingerprint,
                t.meta.fingerprint
            )));
        }
    }
    let spec = first.meta.spec.clone();

    // How often each run id was found.
    let mut found: Vec<u32> = vec![0; usize::try_from(total).unwrap_or(0)];
    let mut outside = Vec::new();
    for (_, t) in &tables {
        for r in &t.rows {
            match found.get_mut(r.run as usize) {
                Some(n) => *n = n.saturating_add(1),
                None => outside.push(r.run),
            }
        }
    }
    let missing: Vec<u64> = (0..total).filter(|&id| found[id as usize] == 0).collect();
    let duplicated: Vec<u64> = (0..total).filter(|&id| found[id as usize] > 1).collect();
    outside.sort_unstable();
    let mut problems = Vec::new();
    if !missing.is_empty() {
        problems.push(format!(
            "{} of {total} runs missing: {}",
            missing.len(),
            ranges(&missing, 20)
        ));
    }
    if !duplicated.is_empty() {
        let files: Vec<String> = tables
            .iter()
            .filter(|(_, t)| {
                t.rows
                    .iter()
                    .any(|r| duplicated.binary_search(&r.run).is_ok())
            })
            .map(|(p, _)| p.display().to_string())
            .collect();
        problems.push(format!(
            "{} runs more than once: {} (in {})",
            duplicated.len(),
            ranges(&duplicated, 20),
            files.join(", ")
        ));
    }
    if !outside.is_empty() {
        problems.push(format!(
            "{} run ids beyond the sweep's {total}: {}",
            outside.len(),
            ranges(&outside, 20)
        ));
    }
    if !problems.is_empty() {
        return Err(SweepError::Incomplete(format!(
            "merge: {}",
            problems.join("; ")
        )));
    }

    let mut rows: Vec<RunRow> = tables.into_iter().flat_map(|(_, t)| t.rows).collect();
    rows.sort_by_key(|r| r.run);
    Ok(Table {
        inputs,
        rows,
        meta: TableMeta {
            fingerprint,
            total_runs: total,
            shard: None,
            spec,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::ranges;

    #[test]
    fn ranges_compress_runs_of_ids() {
        assert_eq!(ranges(&[1, 2, 3, 7, 9, 10], 10), "1-3, 7, 9-10");
        assert_eq!(ranges(&[1, 3, 5, 7], 2), "1, 3, ...");
        assert_eq!(ranges(&[], 5), "");
    }
}
