//! The python3 the bridges run on (libqi, pylsl, MediaPipe): whether it has what a bridge needs.

/// Whether `python3` here can import `modules` (`Err`: the import's last line, or why python3
/// did not run).
pub fn python_has(modules: &str) -> Result<(), String> {
    let o = std::process::Command::new("python3").args(["-c", &format!("import {modules}")]).output();
    match o {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => Err(String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("import failed").to_string()),
        Err(e) => Err(format!("python3: {e}")),
    }
}
