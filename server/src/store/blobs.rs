//! Which stored files nothing refers to any more: the garbage collection of `blob` rows.
//!
//! Every table that names a blob does so through a foreign key to `blob (sha256)`, so the
//! references are read from the schema itself (`pragma_foreign_key_list`) rather than listed
//! here: a table added by a later migration is covered without touching this module.
//! `derived_image` is a cache (contrast/gamma variants of a frame, figures of a result), so its
//! rows whose source nothing else refers to go first; then every blob without any reference.
//!
//! The queries are built at run time from the schema's own table and column names, which is
//! why they are not `query!` macros.

use sqlx::{Row, SqliteConnection};

/// The cache table whose rows are dropped with their source.
const CACHE_TABLE: &str = "derived_image";
/// Its column naming the source blob.
const CACHE_SOURCE: &str = "source_sha256";

/// A column that refers to `blob (sha256)`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BlobReference {
    pub table: String,
    pub column: String,
}

/// A blob row removed by [`collect`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Collected {
    pub sha256: String,
    pub size_bytes: i64,
}

/// What [`collect`] removed.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Collection {
    /// Cache rows dropped because their source went unreferenced.
    pub derived: u64,
    /// Blob rows no longer referred to; their files can be deleted once committed.
    pub blobs: Vec<Collected>,
}

/// Every (table, column) with a foreign key to `blob`, from the schema, in name order.
pub async fn references(conn: &mut SqliteConnection) -> Result<Vec<BlobReference>, sqlx::Error> {
    let rows = sqlx::query(
        "SELECT m.name AS tbl, p.\"from\" AS col
           FROM sqlite_master m, pragma_foreign_key_list(m.name) p
          WHERE m.type = 'table' AND p.\"table\" = 'blob'
          ORDER BY m.name, p.\"from\"",
    )
    .fetch_all(&mut *conn)
    .await?;
    rows.iter()
        .map(|r| {
            Ok(BlobReference {
                table: r.try_get("tbl")?,
                column: r.try_get("col")?,
            })
        })
        .collect()
}

/// `NOT EXISTS (…)` for every reference in `refs`, against the value `target`.
fn unreferenced(refs: &[&BlobReference], target: &str) -> String {
    refs.iter()
        .map(|r| {
            format!(
                "NOT EXISTS (SELECT 1 FROM \"{t}\" x WHERE x.\"{c}\" = {target})",
                t = r.table.replace('"', "\"\""),
                c = r.column.replace('"', "\"\""),
            )
        })
        .collect::<Vec<_>>()
        .join(" AND ")
}

/// Removes, inside the caller's write transaction, the cache rows whose source nothing else
/// refers to and then every blob row that nothing refers to. The files are the caller's to
/// delete, after the commit.
pub async fn collect(conn: &mut SqliteConnection) -> Result<Collection, sqlx::Error> {
    let refs = references(conn).await?;
    let mut out = Collection::default();
    let outside_cache: Vec<&BlobReference> =
        refs.iter().filter(|r| r.table != CACHE_TABLE).collect();
    if !outside_cache.is_empty() && refs.iter().any(|r| r.table == CACHE_TABLE) {
        // A cached image can be the source of another; repeat until nothing more goes.
        loop {
            let sql = format!(
                "DELETE FROM \"{CACHE_TABLE}\" WHERE {}",
                unreferenced(
                    &outside_cache,
                    &format!("\"{CACHE_TABLE}\".\"{CACHE_SOURCE}\"")
                )
            );
            // Names from the schema itself, quoted: nothing from a request reaches the text.
            let n = sqlx::query(sqlx::AssertSqlSafe(sql))
                .execute(&mut *conn)
                .await?
                .rows_affected();
            out.derived += n;
            if n == 0 {
                break;
            }
        }
    }
    let all: Vec<&BlobReference> = refs.iter().collect();
    let condition = if all.is_empty() {
        "1".to_owned()
    } else {
        unreferenced(&all, "b.sha256")
    };
    // The foreign keys (ON DELETE RESTRICT) refuse the delete if a reference was missed.
    let rows = sqlx::query(sqlx::AssertSqlSafe(format!(
        "DELETE FROM blob AS b WHERE {condition} RETURNING sha256, size_bytes"
    )))
    .fetch_all(&mut *conn)
    .await?;
    for r in &rows {
        out.blobs.push(Collected {
            sha256: r.try_get("sha256")?,
            size_bytes: r.try_get("size_bytes")?,
        });
    }
    Ok(out)
}

/// Every recorded blob's hash.
pub async fn all(conn: &mut SqliteConnection) -> Result<Vec<String>, sqlx::Error> {
    sqlx::query_scalar("SELECT sha256 FROM blob ORDER BY sha256")
        .fetch_all(conn)
        .await
}

#[cfg(test)]
mod tests {
    use sqlx::Row;

    use super::*;
    use crate::store::Db;

    /// Every text column that holds a blob hash (`sha256` or `…_sha256`) is a foreign key to
    /// `blob`, so [`collect`] sees it: a table storing a hash without the key would have its
    /// files collected from under it. (The accounts' `…_sha256` columns are hashes of secrets,
    /// stored as BLOB, not file names.)
    #[tokio::test]
    async fn every_blob_hash_column_is_a_reference() {
        let dir = tempfile::tempdir().unwrap();
        let db = Db::open(&dir.path().join("nodus.db")).await.unwrap();
        db.migrate().await.unwrap();
        let mut tx = db.begin_write().await.unwrap();
        let refs = references(&mut tx).await.unwrap();
        let columns = sqlx::query(
            "SELECT m.name AS tbl, c.name AS col, upper(c.type) AS ty
               FROM sqlite_master m, pragma_table_info(m.name) c
              WHERE m.type = 'table' AND m.name <> 'blob'
                AND (c.name = 'sha256' OR c.name LIKE '%\\_sha256' ESCAPE '\\')",
        )
        .fetch_all(&mut *tx)
        .await
        .unwrap();
        let mut text = 0;
        for c in &columns {
            let (table, column, ty): (String, String, String) =
                (c.get("tbl"), c.get("col"), c.get("ty"));
            if ty == "BLOB" {
                continue;
            }
            text += 1;
            assert!(
                refs.contains(&BlobReference {
                    table: table.clone(),
                    column: column.clone()
                }),
                "{table}.{column} holds a blob hash without a foreign key to blob"
            );
        }
        assert_eq!(text, refs.len(), "{refs:?}");
        assert!(refs.len() >= 10, "{refs:?}");
        tx.rollback().await.unwrap();
    }
}
