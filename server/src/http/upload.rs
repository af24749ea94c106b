//! Receiving an archive: the body is streamed to a file in the store's incoming area (never held
//! in memory), counted against the upload cap, then validated before a job exists.

use crate::error::ApiError;
use axum::body::Bytes;
use futures_util::{Stream, StreamExt};
use std::path::{Path, PathBuf};
use tokio::io::AsyncWriteExt;

/// A file that is deleted when dropped, unless it was accepted.
pub struct IncomingFile {
    path: Option<PathBuf>,
    pub bytes: u64,
}

impl IncomingFile {
    /// Takes charge of a complete file at `path`: deleted on drop unless accepted.
    pub fn adopt(path: PathBuf, bytes: u64) -> Self {
        IncomingFile { path: Some(path), bytes }
    }

    pub fn path(&self) -> &Path {
        self.path.as_deref().unwrap_or(Path::new(""))
    }

    /// The file was moved into the store: nothing to clean up.
    pub fn accepted(mut self) {
        self.path = None;
    }
}

impl Drop for IncomingFile {
    fn drop(&mut self) {
        if let Some(path) = self.path.take() {
            let _ = std::fs::remove_file(path);
        }
    }
}

/// Streams `body` to `path`, refusing with 413 past `max_bytes`.
pub async fn stream_to_file<S, E>(mut body: S, path: PathBuf, max_bytes: u64) -> Result<IncomingFile, ApiError>
where
    S: Stream<Item = Result<Bytes, E>> + Unpin,
    E: std::fmt::Display,
{
    let mut incoming = IncomingFile { path: Some(path.clone()), bytes: 0 };
    let mut file =
        tokio::fs::File::create(&path).await.map_err(|e| ApiError::internal("creating the upload file", e))?;
    while let Some(chunk) = body.next().await {
        let chunk = chunk
            .map_err(|e| ApiError::bad_request("upload_interrupted", format!("the upload was interrupted: {e}")))?;
        incoming.bytes += chunk.len() as u64;
        if incoming.bytes > max_bytes {
            discard(body).await;
            return Err(ApiError::TooLarge {
                message: format!("the upload is larger than the server's limit of {max_bytes} bytes"),
                details: vec![],
            });
        }
        file.write_all(&chunk).await.map_err(|e| ApiError::internal("writing the upload", e))?;
    }
    file.sync_all().await.map_err(|e| ApiError::internal("syncing the upload", e))?;
    if incoming.bytes == 0 {
        return Err(ApiError::bad_request("upload_empty", "the upload is empty; send a scan archive"));
    }
    Ok(incoming)
}

/// How much of a refused body is read and thrown away so the client, still sending, gets the
/// error response instead of a reset connection. Past this the connection is simply closed.
const DISCARD_BYTES: u64 = 8 << 20;
const DISCARD_TIME: std::time::Duration = std::time::Duration::from_secs(5);

/// Reads and drops what is left of a refused body, within `DISCARD_BYTES` and `DISCARD_TIME`.
pub async fn discard<S, E>(mut body: S)
where
    S: Stream<Item = Result<Bytes, E>> + Unpin,
{
    let mut seen = 0u64;
    let _ = tokio::time::timeout(DISCARD_TIME, async {
        while let Some(Ok(chunk)) = body.next().await {
            seen += chunk.len() as u64;
            if seen > DISCARD_BYTES {
                break;
            }
        }
    })
    .await;
}
