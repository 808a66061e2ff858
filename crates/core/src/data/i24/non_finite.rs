//! `NaN` / `Infinity` tokens (which Python's `json` writes) read as `null`.

use std::io::Read;

/// Rewrites the non-JSON tokens `NaN`, `Infinity` and `-Infinity` (which Python's `json`
/// writes) outside strings as `null`, so such samples count as missing values instead of
/// failing the whole file. Error columns after a rewrite on the same line shift slightly.
pub struct NonFiniteAsNull<R> {
    inner: R,
    pending: Vec<u8>,
    out: Vec<u8>,
    out_pos: usize,
    in_string: bool,
    escape: bool,
    eof: bool,
}

const NON_FINITE: [&[u8]; 3] = [b"NaN", b"Infinity", b"-Infinity"];

impl<R: Read> NonFiniteAsNull<R> {
    pub fn new(inner: R) -> Self {
        NonFiniteAsNull {
            inner,
            pending: Vec::new(),
            out: Vec::new(),
            out_pos: 0,
            in_string: false,
            escape: false,
            eof: false,
        }
    }

    fn refill(&mut self) -> std::io::Result<()> {
        self.out.clear();
        self.out_pos = 0;
        while self.out.is_empty() && !(self.eof && self.pending.is_empty()) {
            if !self.eof {
                let mut chunk = [0u8; 1 << 16];
                let n = loop {
                    match self.inner.read(&mut chunk) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                        Err(e) => return Err(e),
                    }
                };
                self.eof = n == 0;
                self.pending.extend_from_slice(&chunk[..n]);
            }
            let buf = &self.pending;
            let mut i = 0;
            while i < buf.len() {
                let b = buf[i];
                if self.in_string {
                    if self.escape {
                        self.escape = false;
                    } else if b == b'\\' {
                        self.escape = true;
                    } else if b == b'"' {
                        self.in_string = false;
                    }
                    self.out.push(b);
                    i += 1;
                    continue;
                }
                match b {
                    b'"' => {
                        self.in_string = true;
                        self.out.push(b);
                        i += 1;
                    }
                    b'N' | b'I' | b'-' => {
                        let rest = &buf[i..];
                        if let Some(t) = NON_FINITE.iter().find(|t| rest.starts_with(t)) {
                            self.out.extend_from_slice(b"null");
                            i += t.len();
                        } else if !self.eof && NON_FINITE.iter().any(|t| t.starts_with(rest)) {
                            break; // the token may continue in the next chunk
                        } else {
                            self.out.push(b);
                            i += 1;
                        }
                    }
                    _ => {
                        self.out.push(b);
                        i += 1;
                    }
                }
            }
            self.pending.drain(..i);
        }
        Ok(())
    }
}

impl<R: Read> Read for NonFiniteAsNull<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.out_pos >= self.out.len() {
            self.refill()?;
        }
        let n = (self.out.len() - self.out_pos).min(buf.len());
        buf[..n].copy_from_slice(&self.out[self.out_pos..self.out_pos + n]);
        self.out_pos += n;
        Ok(n)
    }
}
