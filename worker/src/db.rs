//! Opening the jobs database: SQLite in WAL mode with `synchronous=FULL` (an accepted upload
//! survives power loss), a busy timeout, and the embedded migrations applied.

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous};
use std::path::Path;
use std::time::Duration;

/// Opens (creating if needed) and migrates the database at `path`.
pub async fn open(path: &Path) -> anyhow::Result<SqlitePool> {
    use anyhow::Context;
    let options = SqliteConnectOptions::new()
        .filename(path)
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Full)
        .busy_timeout(Duration::from_secs(10))
        .foreign_keys(true);
    let pool = SqlitePoolOptions::new()
        .max_connections(4)
        .connect_with(options)
        .await
        .with_context(|| format!("opening the jobs database {}", path.display()))?;
    sqlx::migrate!("../migrations").run(&pool).await.context("migrating the jobs database")?;
    Ok(pool)
}
