//! Resumable uploads: an upload resource that takes byte ranges in order (a retried range is
//! idempotent), then is committed as a job. The bytes live in the artifact store's upload area;
//! this records how far each upload got.

use crate::clock::{Clock, rfc3339};
use crate::queue::QueueError;
use sqlx::Row;
use sqlx::sqlite::SqlitePool;
use std::sync::Arc;

#[derive(Debug, Clone, PartialEq, serde::Serialize, utoipa::ToSchema)]
pub struct Upload {
    pub id: String,
    #[serde(skip)]
    pub tenant: String,
    pub total_bytes: u64,
    /// Bytes received so far, from the start: the next range must begin at or before this.
    pub received: u64,
    pub file_name: Option<String>,
    #[schema(value_type = Object)]
    pub config: serde_json::Value,
    pub created_at: String,
    pub updated_at: String,
}

#[derive(Clone)]
pub struct UploadStore {
    pool: SqlitePool,
    clock: Arc<dyn Clock>,
}

fn from_row(r: &sqlx::sqlite::SqliteRow) -> Result<Upload, QueueError> {
    let config: String = r.try_get("config")?;
    Ok(Upload {
        id: r.try_get("id")?,
        tenant: r.try_get("tenant")?,
        total_bytes: r.try_get::<i64, _>("total_bytes")? as u64,
        received: r.try_get::<i64, _>("received")? as u64,
        file_name: r.try_get("file_name")?,
        config: serde_json::from_str(&config).map_err(|e| QueueError::Data(e.to_string()))?,
        created_at: rfc3339(r.try_get("created_at")?),
        updated_at: rfc3339(r.try_get("updated_at")?),
    })
}

impl UploadStore {
    pub fn new(pool: SqlitePool, clock: Arc<dyn Clock>) -> Self {
        UploadStore { pool, clock }
    }

    pub async fn create(
        &self,
        tenant: &str,
        total_bytes: u64,
        file_name: Option<&str>,
        config: &serde_json::Value,
    ) -> Result<Upload, QueueError> {
        let now = self.clock.now_ms();
        let row = sqlx::query(
            "INSERT INTO uploads (id, tenant, total_bytes, config, file_name, created_at, updated_at) VALUES (?, ?, ?, ?, ?, ?, ?) RETURNING *",
        )
        .bind(uuid::Uuid::now_v7().to_string())
        .bind(tenant)
        .bind(total_bytes as i64)
        .bind(config.to_string())
        .bind(file_name)
        .bind(now)
        .bind(now)
        .fetch_one(&self.pool)
        .await?;
        from_row(&row)
    }

    pub async fn get(&self, tenant: &str, id: &str) -> Result<Option<Upload>, QueueError> {
        let row = sqlx::query("SELECT * FROM uploads WHERE id = ? AND tenant = ?")
            .bind(id)
            .bind(tenant)
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(from_row).transpose()
    }

    pub async fn open_count(&self, tenant: &str) -> Result<u64, QueueError> {
        Ok(sqlx::query_scalar::<_, i64>("SELECT COUNT(*) FROM uploads WHERE tenant = ?")
            .bind(tenant)
            .fetch_one(&self.pool)
            .await? as u64)
    }

    /// Records that bytes up to `end` (exclusive) are written; never moves `received` back.
    pub async fn advance(&self, id: &str, end: u64) -> Result<(), QueueError> {
        sqlx::query("UPDATE uploads SET received = MAX(received, ?), updated_at = ? WHERE id = ?")
            .bind(end as i64)
            .bind(self.clock.now_ms())
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    pub async fn remove(&self, id: &str) -> Result<(), QueueError> {
        sqlx::query("DELETE FROM uploads WHERE id = ?").bind(id).execute(&self.pool).await?;
        Ok(())
    }

    /// Uploads not touched since `before_ms`.
    pub async fn stale(&self, before_ms: i64) -> Result<Vec<String>, QueueError> {
        let rows =
            sqlx::query("SELECT id FROM uploads WHERE updated_at < ?").bind(before_ms).fetch_all(&self.pool).await?;
        rows.iter().map(|r| r.try_get::<String, _>("id").map_err(QueueError::from)).collect()
    }
}
