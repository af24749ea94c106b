use std::fmt;

/// One thing wrong with an input, located as precisely as the format allows.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Problem {
    /// The file inside the archive (or the uploaded file), when the problem belongs to one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// Where in the file: `line 12`, `byte 4096`, `stations[1].pose`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub at: Option<String>,
    pub message: String,
}

impl Problem {
    pub fn new(message: impl Into<String>) -> Self {
        Problem { file: None, at: None, message: message.into() }
    }

    pub fn in_file(file: impl Into<String>, message: impl Into<String>) -> Self {
        Problem { file: Some(file.into()), at: None, message: message.into() }
    }

    pub fn at(mut self, at: impl Into<String>) -> Self {
        self.at = Some(at.into());
        self
    }

    /// Sets the file when the problem does not name one yet.
    pub fn or_file(mut self, file: &str) -> Self {
        self.file.get_or_insert_with(|| file.to_string());
        self
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.file, &self.at) {
            (Some(file), Some(at)) => write!(f, "{file} ({at}): {}", self.message),
            (Some(file), None) => write!(f, "{file}: {}", self.message),
            (None, Some(at)) => write!(f, "{at}: {}", self.message),
            (None, None) => f.write_str(&self.message),
        }
    }
}

/// Why an input could not be read.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    /// The input is malformed or inconsistent; every problem found is listed.
    #[error("{}", join(.0))]
    Invalid(Vec<Problem>),
    /// The input is larger than the configured limits allow (a zip bomb, a header claiming
    /// billions of points, too many entries).
    #[error("{0}")]
    TooLarge(Problem),
    /// The file system failed underneath us; not the user's fault.
    #[error("{context}: {source}")]
    Io { context: String, source: std::io::Error },
}

fn join(problems: &[Problem]) -> String {
    match problems {
        [one] => one.to_string(),
        many => {
            format!("{} problems: {}", many.len(), many.iter().map(Problem::to_string).collect::<Vec<_>>().join("; "))
        }
    }
}

impl FormatError {
    pub fn invalid(problem: Problem) -> Self {
        FormatError::Invalid(vec![problem])
    }

    pub fn io(context: impl Into<String>, source: std::io::Error) -> Self {
        FormatError::Io { context: context.into(), source }
    }

    /// The problems to show a user (empty for I/O failures, which are not theirs).
    pub fn problems(&self) -> Vec<Problem> {
        match self {
            FormatError::Invalid(p) => p.clone(),
            FormatError::TooLarge(p) => vec![p.clone()],
            FormatError::Io { .. } => Vec::new(),
        }
    }

    /// Names the file on every problem that does not name one yet.
    pub fn in_file(self, file: &str) -> Self {
        match self {
            FormatError::Invalid(ps) => FormatError::Invalid(ps.into_iter().map(|p| p.or_file(file)).collect()),
            FormatError::TooLarge(p) => FormatError::TooLarge(p.or_file(file)),
            io => io,
        }
    }
}
