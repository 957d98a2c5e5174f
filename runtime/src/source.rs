//! Reading source files: the size limit, UTF-8, and user modules found next
//! to the file that imports them (`use foo;` reads `foo.ptn`).

use crate::error::Error;
use patina_compiler::parser::MAX_SOURCE_LEN;
use patina_compiler::{Compilation, ModuleLoader};
use std::io::Read;
use std::path::{Path, PathBuf};

/// Finds user modules in one directory.
struct FileLoader {
    dir: PathBuf,
}

impl ModuleLoader for FileLoader {
    fn load(&mut self, name: &str) -> Result<Option<(String, String)>, String> {
        let path = self.dir.join(format!("{name}.ptn"));
        if !path.exists() {
            return Ok(None);
        }
        read_source(&path).map(|text| Some((path.display().to_string(), text))).map_err(|e| e.to_string())
    }
}

/// An IO error about `path`; `message` names it.
fn io(path: &Path, message: String) -> Error {
    Error::Io { path: path.to_path_buf(), message }
}

/// Reads a source file of at most `MAX_SOURCE_LEN` bytes.
fn read_bytes(path: &Path) -> Result<Vec<u8>, Error> {
    let file = std::fs::File::open(path).map_err(|e| io(path, format!("cannot read {}: {e}", path.display())))?;
    let mut bytes = Vec::new();
    file.take(MAX_SOURCE_LEN as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| io(path, format!("cannot read {}: {e}", path.display())))?;
    if bytes.len() > MAX_SOURCE_LEN {
        return Err(io(path, format!("{} is larger than the limit of {MAX_SOURCE_LEN} bytes", path.display())));
    }
    Ok(bytes)
}

/// Reads a file of at most `limit` bytes.
pub(crate) fn read_limited(path: &Path, limit: u64) -> Result<Vec<u8>, Error> {
    let file = std::fs::File::open(path).map_err(|e| io(path, format!("cannot read {}: {e}", path.display())))?;
    let mut bytes = Vec::new();
    file.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| io(path, format!("cannot read {}: {e}", path.display())))?;
    if bytes.len() as u64 > limit {
        return Err(io(path, format!("{} is larger than the limit of {limit} bytes", path.display())));
    }
    Ok(bytes)
}

/// A user module's text: UTF-8, or an error that says where it is not.
fn read_source(path: &Path) -> Result<String, Error> {
    String::from_utf8(read_bytes(path)?).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        io(path, format!("{} is not valid UTF-8 (first bad byte at offset {at})", path.display()))
    })
}

/// Checks the source file at `path` as `patina check` does, with user
/// modules read from its directory. The result holds every diagnostic; an
/// error value means the file could not be read at all (a missing file, a
/// directory). A file over the size limit is a compilation with one E0005
/// diagnostic, one that is not UTF-8 one with E0009.
pub fn check_file(path: &Path) -> Result<Compilation, Error> {
    let len = std::fs::metadata(path).map_err(|e| io(path, format!("cannot read {}: {e}", path.display())))?.len();
    if path.is_dir() {
        return Err(io(path, format!("{} is a directory, not a source file", path.display())));
    }
    if len > MAX_SOURCE_LEN as u64 {
        return Ok(Compilation::source_too_large(&path.display().to_string(), len));
    }
    let bytes = read_bytes(path)?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut loader = FileLoader { dir };
    // Bytes that are not UTF-8 are a diagnostic (E0009) at the first bad byte.
    Ok(patina_compiler::check_bytes(&path.display().to_string(), &bytes, &mut loader))
}
