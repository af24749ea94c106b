use super::{ArtifactInfo, ArtifactStore, StoreError, check_name};
use async_trait::async_trait;
use std::path::{Path, PathBuf};

/// Jobs under `<root>/jobs/<id>/{input, artifacts/}`; uploads in progress under `<root>/incoming/`.
#[derive(Debug, Clone)]
pub struct LocalStore {
    root: PathBuf,
}

impl LocalStore {
    pub fn open(root: &Path) -> Result<Self, StoreError> {
        for dir in [root.join("jobs"), root.join("incoming"), root.join("uploads")] {
            std::fs::create_dir_all(&dir).map_err(|e| StoreError::io(format!("creating {}", dir.display()), e))?;
        }
        Ok(LocalStore { root: root.to_path_buf() })
    }

    fn job_dir(&self, job: &str) -> Result<PathBuf, StoreError> {
        Ok(self.root.join("jobs").join(check_name(job)?))
    }
}

fn io(context: &str, path: &Path) -> impl FnOnce(std::io::Error) -> StoreError {
    let context = format!("{context} {}", path.display());
    move |e| StoreError::io(context, e)
}

#[async_trait]
impl ArtifactStore for LocalStore {
    fn incoming_path(&self) -> Result<PathBuf, StoreError> {
        Ok(self.root.join("incoming").join(format!("{}.part", uuid::Uuid::new_v4())))
    }

    async fn put_input(&self, job: &str, from: &Path) -> Result<(), StoreError> {
        let dir = self.job_dir(job)?;
        tokio::fs::create_dir_all(&dir).await.map_err(io("creating", &dir))?;
        let to = dir.join("input");
        tokio::fs::rename(from, &to).await.map_err(io("storing", &to))?;
        sync_dir(&dir).await
    }

    async fn input_path(&self, job: &str) -> Result<PathBuf, StoreError> {
        Ok(self.job_dir(job)?.join("input"))
    }

    async fn staging_dir(&self, job: &str, attempt: u32) -> Result<PathBuf, StoreError> {
        let dir = self.job_dir(job)?.join(format!("staging-{attempt}"));
        if tokio::fs::try_exists(&dir).await.unwrap_or(false) {
            tokio::fs::remove_dir_all(&dir).await.map_err(io("clearing", &dir))?;
        }
        tokio::fs::create_dir_all(&dir).await.map_err(io("creating", &dir))?;
        Ok(dir)
    }

    async fn commit_artifacts(&self, job: &str, staged: &Path) -> Result<(), StoreError> {
        let dir = self.job_dir(job)?;
        let live = dir.join("artifacts");
        let old = dir.join("artifacts.old");
        if tokio::fs::try_exists(&old).await.unwrap_or(false) {
            tokio::fs::remove_dir_all(&old).await.map_err(io("removing", &old))?;
        }
        if tokio::fs::try_exists(&live).await.unwrap_or(false) {
            tokio::fs::rename(&live, &old).await.map_err(io("moving aside", &live))?;
        }
        tokio::fs::rename(staged, &live).await.map_err(io("committing", &live))?;
        sync_dir(&dir).await?;
        if tokio::fs::try_exists(&old).await.unwrap_or(false) {
            tokio::fs::remove_dir_all(&old).await.map_err(io("removing", &old))?;
        }
        // Leftovers of earlier attempts that crashed mid-write.
        let mut entries = tokio::fs::read_dir(&dir).await.map_err(io("listing", &dir))?;
        while let Some(entry) = entries.next_entry().await.map_err(io("listing", &dir))? {
            if entry.file_name().to_string_lossy().starts_with("staging-") {
                tokio::fs::remove_dir_all(entry.path()).await.map_err(io("removing", &entry.path()))?;
            }
        }
        Ok(())
    }

    async fn list(&self, job: &str) -> Result<Vec<ArtifactInfo>, StoreError> {
        let dir = self.job_dir(job)?.join("artifacts");
        let mut out = Vec::new();
        let mut entries = match tokio::fs::read_dir(&dir).await {
            Ok(entries) => entries,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
            Err(e) => return Err(StoreError::io(format!("listing {}", dir.display()), e)),
        };
        while let Some(entry) = entries.next_entry().await.map_err(io("listing", &dir))? {
            let meta = entry.metadata().await.map_err(io("reading", &entry.path()))?;
            if meta.is_file() {
                out.push(ArtifactInfo { name: entry.file_name().to_string_lossy().into_owned(), bytes: meta.len() });
            }
        }
        out.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(out)
    }

    async fn artifact_path(&self, job: &str, name: &str) -> Result<Option<PathBuf>, StoreError> {
        let path = self.job_dir(job)?.join("artifacts").join(check_name(name)?);
        Ok(tokio::fs::metadata(&path).await.ok().filter(|m| m.is_file()).map(|_| path))
    }

    async fn delete_job(&self, job: &str) -> Result<(), StoreError> {
        let dir = self.job_dir(job)?;
        match tokio::fs::remove_dir_all(&dir).await {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(StoreError::io(format!("removing {}", dir.display()), e)),
        }
    }

    fn upload_path(&self, upload: &str) -> Result<PathBuf, StoreError> {
        Ok(self.root.join("uploads").join(check_name(upload)?))
    }

    async fn purge_incoming(&self) -> Result<u64, StoreError> {
        let dir = self.root.join("incoming");
        let mut removed = 0;
        let mut entries = tokio::fs::read_dir(&dir).await.map_err(io("listing", &dir))?;
        while let Some(entry) = entries.next_entry().await.map_err(io("listing", &dir))? {
            tokio::fs::remove_file(entry.path()).await.map_err(io("removing", &entry.path()))?;
            removed += 1;
        }
        Ok(removed)
    }
}

/// Makes a rename durable: the directory entry itself is flushed.
async fn sync_dir(dir: &Path) -> Result<(), StoreError> {
    let file = tokio::fs::File::open(dir).await.map_err(io("opening", dir))?;
    file.sync_all().await.map_err(io("syncing", dir))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn commit_replaces_the_whole_set_and_names_are_checked() {
        let root = tempfile::tempdir().expect("tempdir");
        let store = LocalStore::open(root.path()).expect("store");
        let first = store.staging_dir("job1", 1).await.expect("staging");
        std::fs::write(first.join("a.ply"), b"one").expect("write");
        std::fs::write(first.join("b.json"), b"two").expect("write");
        store.commit_artifacts("job1", &first).await.expect("commit");
        let second = store.staging_dir("job1", 2).await.expect("staging");
        std::fs::write(second.join("a.ply"), b"three!").expect("write");
        let stale = store.staging_dir("job1", 3).await.expect("staging");
        store.commit_artifacts("job1", &second).await.expect("commit");
        assert_eq!(store.list("job1").await.expect("list"), vec![ArtifactInfo { name: "a.ply".into(), bytes: 6 }]);
        assert!(!stale.exists(), "leftover staging directories are removed");
        assert!(store.artifact_path("job1", "../input").await.is_err());
        assert!(store.artifact_path("../../etc", "passwd").await.is_err());
        assert_eq!(store.artifact_path("job1", "missing.ply").await.expect("ok"), None);
    }
}
