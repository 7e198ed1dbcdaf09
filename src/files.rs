//! The one way this program reads an input file (a scenario, a sweep, a robot description, a
//! mesh, a texture, a calibration, a dataset's tables, a sweep's trial records): a regular file
//! only, read within a limit that is counted as it is read. A size from `metadata()` is not
//! trusted: a device or a FIFO reports 0 bytes and then yields gigabytes or blocks forever, and
//! a file can grow between the check and the read. And the one check of an XML document's
//! nesting, before a recursive parser sees it.

use std::io::Read;
use std::path::Path;

fn refused(message: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, message)
}

/// What a file that is not a regular file is, for an error message.
fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    let t = meta.file_type();
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO (a named pipe)";
        }
        if t.is_char_device() || t.is_block_device() {
            return "a device";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    if t.is_dir() {
        "a folder"
    } else {
        "not a regular file"
    }
}

/// The metadata of `path` (links followed) when it is a regular file; an error that says what
/// it is otherwise (`ErrorKind::NotFound` when it is missing).
pub(crate) fn regular_file(path: &Path, what: &str) -> std::io::Result<std::fs::Metadata> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(refused(format!("it is {}, not a regular file; {what} is read from a file", kind_of(&meta))));
    }
    Ok(meta)
}

/// The bytes of the regular file `path`, at most `max_bytes` of them: a larger file is refused
/// with its size and the limit, whatever its metadata said, and a device, a FIFO or a folder is
/// refused before anything is read from it.
pub(crate) fn read_bytes(path: &Path, what: &str, max_bytes: u64) -> std::io::Result<Vec<u8>> {
    regular_file(path, what)?;
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        // Should a FIFO be put at the path after the check, opening it does not wait for a writer.
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NONBLOCK);
    }
    let file = options.open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(refused(format!("it is {}, not a regular file; {what} is read from a file", kind_of(&meta))));
    }
    let too_large = |size: String| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("the file is {size} bytes; {what} is at most {max_bytes} bytes"),
        )
    };
    if meta.len() > max_bytes {
        return Err(too_large(meta.len().to_string()));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(max_bytes.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(format!("more than {max_bytes}")));
    }
    Ok(bytes)
}

/// The text of the regular file `path` (UTF-8, a leading byte-order mark dropped), at most
/// `max_bytes`: see [`read_bytes`].
pub(crate) fn read_text(path: &Path, what: &str, max_bytes: u64) -> std::io::Result<String> {
    let bytes = read_bytes(path, what, max_bytes)?;
    let mut text = String::from_utf8(bytes).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("it is not UTF-8 text (byte {} is not valid): save it as UTF-8", e.utf8_error().valid_up_to()),
        )
    })?;
    if text.starts_with('\u{feff}') {
        text.drain(..'\u{feff}'.len_utf8());
    }
    Ok(text)
}

/// The deepest nesting of elements an XML document this program reads may have. Robot
/// descriptions nest 4 deep, COLLADA files some 10 to 20; parsers recurse once per level, so a
/// document nested thousands deep would overflow a thread's stack.
pub const MAX_XML_DEPTH: usize = 100;

/// The offset just past the `>` that closes the markup `rest` starts with, scanning from `from`:
/// a `>` inside a quoted value does not close it, nor (with `brackets`, a declaration's internal
/// subset) one inside square brackets.
fn markup_end(rest: &[u8], from: usize, brackets: bool) -> Option<usize> {
    let (mut depth, mut quote) = (0i64, None);
    for (k, &c) in rest.iter().enumerate().skip(from) {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, b'"' | b'\'') => quote = Some(c),
            (None, b'[') if brackets => depth += 1,
            (None, b']') if brackets => depth -= 1,
            (None, b'>') if depth <= 0 => return Some(k + 1),
            _ => {}
        }
    }
    None
}

/// Why `text` cannot be handed to a recursive XML parser, if it cannot: elements nested more
/// than `max_depth` deep. Comments, CDATA, processing instructions, the document type and quoted
/// attribute values are skipped as XML defines them; anything malformed is left to the parser.
pub fn xml_nesting_problem(text: &[u8], max_depth: usize) -> Option<String> {
    let find = |from: usize, pat: &[u8]| text[from..].windows(pat.len()).position(|w| w == pat).map(|p| from + p);
    let (mut i, mut depth, mut line) = (0usize, 0usize, 1usize);
    while i < text.len() {
        match text[i] {
            b'\n' => {
                line += 1;
                i += 1;
                continue;
            }
            b'<' => {}
            _ => {
                i += 1;
                continue;
            }
        }
        let rest = &text[i..];
        let skip_to = |pat: &[u8]| find(i, pat).map(|p| p + pat.len());
        let end = if rest.starts_with(b"<!--") {
            skip_to(b"-->")
        } else if rest.starts_with(b"<![CDATA[") {
            skip_to(b"]]>")
        } else if rest.starts_with(b"<?") {
            skip_to(b"?>")
        } else if rest.starts_with(b"<!") {
            // A declaration (the document type): its internal subset is in brackets.
            markup_end(rest, 2, true).map(|e| i + e)
        } else {
            // A tag: to its '>', outside quoted attribute values.
            let end = markup_end(rest, 1, false).map(|e| i + e);
            if let Some(e) = end {
                if rest.get(1) == Some(&b'/') {
                    depth = depth.saturating_sub(1);
                } else if text[e - 2] != b'/' {
                    depth += 1;
                    if depth > max_depth {
                        return Some(format!(
                            "its elements are nested more than {max_depth} deep (at line {line}); no robot \
                             description or mesh file needs that many levels"
                        ));
                    }
                }
            }
            end
        };
        let end = end?;
        line += text[i..end].iter().filter(|&&c| c == b'\n').count();
        i = end;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nesting_is_counted_as_xml_defines_it() {
        let ok = br#"<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "<b><b><b>">]><r a="<x>"><!-- <c><c><c> --><![CDATA[<d><d>]]><e/><f></f></r>"#;
        assert_eq!(xml_nesting_problem(ok, 2), None);
        assert_eq!(xml_nesting_problem(b"<r><a><b/></a></r>", 2), None);
        let deep = xml_nesting_problem(b"<r>\n<a>\n<b>\n<c/></b></a></r>", 2).unwrap();
        assert!(deep.contains("more than 2 deep (at line 3)"), "{deep}");
        let bomb = format!("<r>{}{}</r>", "<a>".repeat(1_000_000), "</a>".repeat(1_000_000));
        assert!(xml_nesting_problem(bomb.as_bytes(), MAX_XML_DEPTH).is_some());
    }

    #[test]
    fn only_regular_files_are_read_and_within_their_limit() {
        let dir = std::env::temp_dir().join(format!("stereo-servo-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("a.txt");
        std::fs::write(&f, "\u{feff}name = 1\n").unwrap();
        assert_eq!(read_text(&f, "a scenario file", 100).unwrap(), "name = 1\n");
        let e = read_text(&f, "a scenario file", 4).unwrap_err().to_string();
        assert!(e.contains("is at most 4 bytes"), "{e}");
        let e = read_text(&dir, "a scenario file", 4).unwrap_err().to_string();
        assert!(e.contains("a folder, not a regular file"), "{e}");
        // A device reports 0 bytes and never ends.
        let e = read_bytes(Path::new("/dev/zero"), "a mesh file", 1 << 20).unwrap_err().to_string();
        assert!(e.contains("a device"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
