//! `GET /api/v1/recordings/{file}`: download one recording of the data
//! folder, streamed in chunks (never read whole into memory). The name must
//! be a plain `.mcap` file name; the resolved path must still lie in the
//! data folder after symlinks are followed, so no request can read outside
//! it. The active run's file is refused (409) while it is being written.

use super::WebState;
use axum::body::Body;
use axum::extract::{Path, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};
use std::path::{Path as FsPath, PathBuf};
use tokio::io::AsyncReadExt;

/// Bytes read per chunk of the response.
const CHUNK: usize = 64 * 1024;

/// Why a recording cannot be served.
#[derive(Debug, thiserror::Error)]
pub enum DownloadError {
    /// Not a plain `.mcap` file name.
    #[error("file = {0:?} must be a plain file name ending in .mcap (no folders)")]
    BadName(String),
    /// No such file in the data folder.
    #[error("no recording {name:?} in the data folder {dir}")]
    NotFound {
        /// The name asked for.
        name: String,
        /// The data folder.
        dir: String,
    },
    /// The name resolves outside the data folder (a symlink).
    #[error("file = {0:?} resolves outside the data folder")]
    Outside(String),
    /// The active run is still writing it.
    #[error("recording {0:?} belongs to the active run and is still being written; stop the run first")]
    Active(String),
    /// The file could not be opened or read.
    #[error("reading recording {name:?}: {source}")]
    Io {
        /// The name asked for.
        name: String,
        /// What failed.
        source: std::io::Error,
    },
}

impl DownloadError {
    fn code(&self) -> StatusCode {
        match self {
            DownloadError::BadName(_) => StatusCode::UNPROCESSABLE_ENTITY,
            DownloadError::NotFound { .. } => StatusCode::NOT_FOUND,
            DownloadError::Outside(_) => StatusCode::FORBIDDEN,
            DownloadError::Active(_) => StatusCode::CONFLICT,
            DownloadError::Io { .. } => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }
}

impl IntoResponse for DownloadError {
    fn into_response(self) -> Response {
        let body: Value = json!({"error": self.to_string(), "field": "file"});
        (self.code(), axum::Json(body)).into_response()
    }
}

/// Whether `name` is a plain `.mcap` file name: no separators, no leading
/// dot, nothing but letters, digits and `-_.+:`.
pub fn plain_name(name: &str) -> bool {
    name.len() > ".mcap".len()
        && name.len() <= 255
        && name.ends_with(".mcap")
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | '+' | ':'))
}

/// The path of recording `name` in `dir`, checked: a plain name, an
/// existing regular file, and inside `dir` once both are canonical.
pub fn resolve(dir: &FsPath, name: &str) -> Result<PathBuf, DownloadError> {
    if !plain_name(name) {
        return Err(DownloadError::BadName(name.to_string()));
    }
    let not_found = || DownloadError::NotFound {
        name: name.to_string(),
        dir: dir.display().to_string(),
    };
    let root = dir.canonicalize().map_err(|_| not_found())?;
    let path = root.join(name).canonicalize().map_err(|_| not_found())?;
    if path.parent() != Some(root.as_path()) {
        return Err(DownloadError::Outside(name.to_string()));
    }
    if !path.is_file() {
        return Err(not_found());
    }
    Ok(path)
}

/// The handler.
pub async fn recording(State(s): State<WebState>, Path(name): Path<String>) -> Result<Response, DownloadError> {
    let dir = s
        .mgr
        .overrides()
        .data_dir
        .clone()
        .unwrap_or_else(|| s.mgr.config().config.recording.data_dir.clone());
    let path = resolve(&dir, &name)?;
    let active = s.mgr.runs().0.and_then(|r| r.recording).map(PathBuf::from);
    if active.and_then(|p| p.canonicalize().ok()).as_deref() == Some(path.as_path()) {
        return Err(DownloadError::Active(name));
    }
    let io = |source| DownloadError::Io {
        name: name.clone(),
        source,
    };
    let file = tokio::fs::File::open(&path).await.map_err(io)?;
    let len = file.metadata().await.map_err(io)?.len();
    let chunks = futures_util::stream::unfold(Some(file), |file| async move {
        let mut file = file?;
        let mut buf = vec![0u8; CHUNK];
        match file.read(&mut buf).await {
            Ok(0) => None,
            Ok(n) => {
                buf.truncate(n);
                Some((Ok::<_, std::io::Error>(buf), Some(file)))
            }
            Err(e) => Some((Err(e), None)),
        }
    });
    let mut r = Body::from_stream(chunks).into_response();
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/octet-stream"),
    );
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(len));
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{name}\"")) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_that_could_leave_the_folder_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        std::fs::create_dir(&data).unwrap();
        std::fs::write(data.join("run-1.mcap"), b"mcap").unwrap();
        std::fs::write(dir.path().join("secret.mcap"), b"no").unwrap();
        std::os::unix::fs::symlink(dir.path().join("secret.mcap"), data.join("link.mcap")).unwrap();
        std::fs::create_dir(data.join("sub.mcap")).unwrap();

        assert_eq!(
            resolve(&data, "run-1.mcap").unwrap(),
            data.join("run-1.mcap").canonicalize().unwrap()
        );
        for bad in [
            "../secret.mcap",
            "..%2Fsecret.mcap",
            "/etc/passwd",
            ".mcap",
            ".hidden.mcap",
            "run-1.txt",
            "a/b.mcap",
            "a\\b.mcap",
            "",
        ] {
            assert!(matches!(resolve(&data, bad), Err(DownloadError::BadName(_))), "{bad}");
        }
        assert!(matches!(resolve(&data, "link.mcap"), Err(DownloadError::Outside(_))));
        assert!(matches!(
            resolve(&data, "sub.mcap"),
            Err(DownloadError::NotFound { .. })
        ));
        assert!(matches!(
            resolve(&data, "gone.mcap"),
            Err(DownloadError::NotFound { .. })
        ));
        let e = resolve(&data, "gone.mcap").unwrap_err();
        assert_eq!(e.code(), StatusCode::NOT_FOUND);
        assert!(e.to_string().contains("gone.mcap"), "{e}");
    }
}
