//! A NAOqi 2.8/2.9 robot's user and password (its `tcps://` port authenticates every client),
//! read from a file or the environment — never from the command line, where the process list
//! and the shell's history would show them. `Debug` never shows the password.

use std::path::Path;

/// The environment variable naming a credentials file.
pub const FILE_ENV: &str = "BEHAVE_NAOQI_CREDENTIALS";
/// The environment variables holding the user and the password themselves.
pub const USER_ENV: &str = "BEHAVE_NAOQI_USER";
pub const PASSWORD_ENV: &str = "BEHAVE_NAOQI_PASSWORD";

/// Why credentials could not be read (one line, naming the file or the variable).
#[derive(Debug, thiserror::Error)]
#[error("{place}: {why}")]
pub struct CredentialsError {
    pub place: String,
    pub why: String,
}

#[derive(Clone, PartialEq, Eq)]
pub struct Credentials {
    pub user: String,
    password: String,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Credentials").field("user", &self.user).field("password", &"***").finish()
    }
}

impl Credentials {
    /// A file with the user on its first line and the password on its second (qilaunch's
    /// format; whitespace around each is dropped), readable by its owner only, as ssh wants of
    /// a key: a password others can read is not one.
    pub fn from_file(path: &Path) -> Result<Credentials, CredentialsError> {
        let bad = |why: String| CredentialsError { place: path.display().to_string(), why };
        let meta = std::fs::metadata(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = meta.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                return Err(bad(format!("readable by others (mode {mode:o}): `chmod 600 {}`", path.display())));
            }
        }
        #[cfg(not(unix))]
        let _ = meta;
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let mut lines = text.lines().map(str::trim);
        let user = lines.next().unwrap_or_default();
        if user.is_empty() {
            return Err(bad("line 1: no user (the file holds the user on its first line, the password on its second)".into()));
        }
        let password = lines.next().unwrap_or_default();
        if password.is_empty() {
            return Err(bad("line 2: no password (the file holds the user on its first line, the password on its second)".into()));
        }
        Ok(Credentials { user: user.to_string(), password: password.to_string() })
    }

    /// From the environment: `BEHAVE_NAOQI_CREDENTIALS` (a file as [`Credentials::from_file`]
    /// reads), else `BEHAVE_NAOQI_USER` and `BEHAVE_NAOQI_PASSWORD`; `None` when none is set.
    pub fn from_env() -> Result<Option<Credentials>, CredentialsError> {
        let var = |name: &str| std::env::var(name).ok().filter(|v| !v.is_empty());
        if let Some(file) = var(FILE_ENV) {
            return Credentials::from_file(Path::new(&file)).map(Some);
        }
        match (var(USER_ENV), std::env::var(PASSWORD_ENV).ok()) {
            (None, None) => Ok(None),
            (Some(user), Some(password)) if !password.is_empty() => Ok(Some(Credentials { user, password })),
            (Some(_), _) => Err(CredentialsError { place: PASSWORD_ENV.into(), why: format!("not set, and {USER_ENV} is") }),
            (None, Some(_)) => Err(CredentialsError { place: USER_ENV.into(), why: format!("not set, and {PASSWORD_ENV} is") }),
        }
    }

    /// The password, for the bridge's environment only.
    pub(crate) fn password(&self) -> &str {
        &self.password
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(text: &str, mode: u32) -> tempfile::NamedTempFile {
        let f = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(f.path(), text).unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(f.path(), std::fs::Permissions::from_mode(mode)).unwrap();
        }
        f
    }

    #[test]
    fn a_file_gives_the_user_and_the_password_and_debug_never_shows_it() {
        let f = file("nao\n  pass word \r\n", 0o600);
        let c = Credentials::from_file(f.path()).unwrap();
        assert_eq!((c.user.as_str(), c.password()), ("nao", "pass word"));
        assert!(!format!("{c:?}").contains("pass word"), "{c:?}");
    }

    #[test]
    fn a_file_without_a_password_or_readable_by_others_is_refused_naming_it() {
        for (text, mode, want) in [
            ("nao\n", 0o600, "line 2: no password"),
            ("\nsecret\n", 0o600, "line 1: no user"),
            ("nao\nsecret\n", 0o644, "readable by others (mode 644)"),
        ] {
            let f = file(text, mode);
            let e = Credentials::from_file(f.path()).unwrap_err().to_string();
            assert!(e.starts_with(&f.path().display().to_string()) && e.contains(want), "{e}");
            assert!(!e.contains("secret"), "{e}");
        }
        let e = Credentials::from_file(Path::new("/nonexistent/creds")).unwrap_err().to_string();
        assert!(e.starts_with("/nonexistent/creds: cannot read"), "{e}");
    }
}
