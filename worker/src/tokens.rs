//! API tokens: each belongs to a tenant, is shown once when created, and is stored only as its
//! SHA-256, so a copy of the database does not leak working credentials.

use crate::clock::{Clock, rfc3339};
use crate::queue::QueueError;
use sha2::{Digest, Sha256};
use sqlx::Row;
use sqlx::sqlite::SqlitePool;
use std::sync::Arc;

#[derive(Clone)]
pub struct TokenStore {
    pool: SqlitePool,
    clock: Arc<dyn Clock>,
}

/// A token as listed (never the secret).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TokenInfo {
    pub id: String,
    pub tenant: String,
    pub name: String,
    pub created_at: String,
    pub revoked_at: Option<String>,
}

/// Tokens start with this, so they are recognisable in logs and secret scanners.
pub const TOKEN_PREFIX: &str = "sf_";

fn hash(token: &str) -> String {
    hex::encode(Sha256::digest(token.as_bytes()))
}

impl TokenStore {
    pub fn new(pool: SqlitePool, clock: Arc<dyn Clock>) -> Self {
        TokenStore { pool, clock }
    }

    /// Creates a token for `tenant`; returns its id and the secret (shown once).
    pub async fn create(&self, tenant: &str, name: &str) -> Result<(String, String), QueueError> {
        if tenant.is_empty() || !tenant.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_') {
            return Err(QueueError::Data(format!("tenant {tenant:?} must be letters, digits, '-' or '_'")));
        }
        let id = uuid::Uuid::new_v4().simple().to_string()[..12].to_string();
        let secret = format!("{TOKEN_PREFIX}{}{}", uuid::Uuid::new_v4().simple(), uuid::Uuid::new_v4().simple());
        sqlx::query("INSERT INTO tokens (id, tenant, name, hash, created_at) VALUES (?, ?, ?, ?, ?)")
            .bind(&id)
            .bind(tenant)
            .bind(name)
            .bind(hash(&secret))
            .bind(self.clock.now_ms())
            .execute(&self.pool)
            .await?;
        Ok((id, secret))
    }

    /// The tenant of a valid, unrevoked token.
    pub async fn tenant_of(&self, secret: &str) -> Result<Option<String>, QueueError> {
        let row = sqlx::query("SELECT tenant FROM tokens WHERE hash = ? AND revoked_at IS NULL")
            .bind(hash(secret))
            .fetch_optional(&self.pool)
            .await?;
        Ok(row.map(|r| r.get("tenant")))
    }

    pub async fn list(&self) -> Result<Vec<TokenInfo>, QueueError> {
        let rows = sqlx::query("SELECT id, tenant, name, created_at, revoked_at FROM tokens ORDER BY created_at")
            .fetch_all(&self.pool)
            .await?;
        Ok(rows
            .iter()
            .map(|r| TokenInfo {
                id: r.get("id"),
                tenant: r.get("tenant"),
                name: r.get("name"),
                created_at: rfc3339(r.get("created_at")),
                revoked_at: r.get::<Option<i64>, _>("revoked_at").map(rfc3339),
            })
            .collect())
    }

    /// Revokes by id; `false` when there is no such active token.
    pub async fn revoke(&self, id: &str) -> Result<bool, QueueError> {
        let done = sqlx::query("UPDATE tokens SET revoked_at = ? WHERE id = ? AND revoked_at IS NULL")
            .bind(self.clock.now_ms())
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected() == 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_token_maps_to_its_tenant_until_revoked_and_is_stored_hashed() {
        let dir = tempfile::tempdir().expect("tempdir");
        let pool = crate::db::open(&dir.path().join("jobs.db")).await.expect("db");
        let tokens = TokenStore::new(pool.clone(), Arc::new(crate::SystemClock));
        let (id, secret) = tokens.create("acme", "cafm").await.expect("create");
        assert!(secret.starts_with(TOKEN_PREFIX) && secret.len() > 60);
        assert_eq!(tokens.tenant_of(&secret).await.expect("lookup").as_deref(), Some("acme"));
        assert_eq!(tokens.tenant_of("sf_wrong").await.expect("lookup"), None);
        let stored: Vec<String> = sqlx::query_scalar("SELECT hash FROM tokens").fetch_all(&pool).await.expect("rows");
        assert!(stored.iter().all(|h| h.len() == 64 && !h.contains(&secret[3..])));
        assert!(tokens.revoke(&id).await.expect("revoke"));
        assert_eq!(tokens.tenant_of(&secret).await.expect("lookup"), None);
        assert!(!tokens.revoke(&id).await.expect("revoke twice"));
        assert!(tokens.create("bad tenant!", "").await.is_err());
    }
}
