//! The `.joint` parser: a cursor over the bytes written for this one layout, that knows where
//! it is (frame, body, joint, field) for every error, with its own fast float reading.

use super::*;

/// Exact powers of ten in f64 (10^22 is the largest that is exact).
pub(super) const POW10: [f64; 23] =
    [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22];

/// The leading ASCII digits of `bytes` appended to `acc` (wrapping: callers only trust the
/// value for at most 19 digits in all), and how many there were.
pub(super) fn digits(bytes: &[u8], mut acc: u64) -> (u64, usize) {
    let mut n = 0;
    for &c in bytes {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            break;
        }
        acc = acc.wrapping_mul(10).wrapping_add(d as u64);
        n += 1;
    }
    (acc, n)
}

/// mantissa × 10^exp10 as a correctly rounded f32, when that is cheap to get exactly (Clinger's
/// fast path): mantissa ≤ 2^53 and |exp10| ≤ 22 give the correctly rounded f64 with one
/// operation; rounding that to f32 is then correct unless it lies exactly halfway between two
/// f32 (any f32 midpoint strictly between the decimal and its f64 would be a closer f64), in
/// which case — and for f32 subnormals — `None` sends the caller to the general algorithm.
pub(super) fn fast_f32(mantissa: u64, exp10: i32, negative: bool) -> Option<f32> {
    if mantissa > 1 << 53 || exp10.unsigned_abs() > 22 {
        return None;
    }
    let m = mantissa as f64;
    let x = if exp10 >= 0 { m * POW10[exp10 as usize] } else { m / POW10[(-exp10) as usize] };
    // An f64 halfway between two normal f32 has exactly bit 28 set in its low 29 bits.
    if (x.to_bits() & 0x1FFF_FFFF) == 0x1000_0000 || (x != 0.0 && x < f32::MIN_POSITIVE as f64) {
        return None;
    }
    let f = x as f32;
    Some(if negative { -f } else { f })
}

/// The parser: a cursor over the bytes that knows the current frame, body, joint and field.
///
/// It is written for this one layout (arrays of slots of bodies of joints) rather than through a
/// generic JSON tree, which makes it several times faster than a generic parser; anything it
/// does not know (other fields, any JSON value) is skipped by a complete JSON skipper.
pub(super) struct Parser<'a> {
    bytes: &'a [u8],
    pos: usize,
    place: Place,
}

/// Nesting beyond this inside an ignored field is refused (no stack overflow on hostile input).
pub(super) const MAX_DEPTH: usize = 128;

/// What is wrong at the parser's position (the place is added by [`Parser::located`]).
#[derive(Debug)]
pub(super) struct Why(String);

pub(super) type Parse<T> = Result<T, Why>;

impl<'a> Parser<'a> {
    pub(super) fn new(bytes: &'a [u8]) -> Parser<'a> {
        Parser { bytes, pos: 0, place: Place::default() }
    }

    /// The error with the place and the position.
    pub(super) fn located(&self, Why(message): Why) -> Malformed {
        let upto = &self.bytes[..self.pos.min(self.bytes.len())];
        let line = upto.iter().filter(|&&b| b == b'\n').count() + 1;
        let column = upto.iter().rev().take_while(|&&b| b != b'\n').count() + 1;
        Malformed {
            place: self.place,
            message: format!("{message} (line {line}, column {column})"),
            cut_short_at: self.cut_short().then_some(self.bytes.len()),
        }
    }

    /// Whether the error is the file ending inside a value: nothing after the position but
    /// whitespace, a lone `-` or the start of `null`, `true` or `false` (a number or string cut
    /// short already leaves the position at the end). Any other text there is a different fault.
    fn cut_short(&self) -> bool {
        let rest = self.bytes[self.pos.min(self.bytes.len())..].trim_ascii_end();
        rest.is_empty() || rest == b"-" || [&b"null"[..], b"true", b"false"].iter().any(|w| w.len() > rest.len() && w.starts_with(rest))
    }

    fn ws(&mut self) {
        while let Some(&b) = self.bytes.get(self.pos) {
            if b == b' ' || b == b'\n' || b == b'\r' || b == b'\t' {
                self.pos += 1;
            } else {
                break;
            }
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.bytes.get(self.pos).copied()
    }

    fn eof(what: &str) -> String {
        format!("the file ends early (EOF while parsing {what})")
    }

    fn found(&self) -> &'static str {
        match self.bytes.get(self.pos) {
            None => "the end of the file",
            Some(b'"') => "a string",
            Some(b'{') => "an object",
            Some(b'[') => "an array",
            Some(b't') | Some(b'f') => "a boolean",
            Some(b'n') => "null",
            Some(b'-' | b'0'..=b'9') => "a number",
            Some(_) => "an invalid character",
        }
    }

    fn expect(&mut self, byte: u8, what: &str) -> Parse<()> {
        match self.peek() {
            Some(b) if b == byte => {
                self.pos += 1;
                Ok(())
            }
            None => Err(Why(Self::eof(what))),
            Some(_) => Err(Why(format!("expected `{}` in {what}, found {}", byte as char, self.found()))),
        }
    }

    /// After an element of a list: `true` if another follows, `false` at `close`.
    fn more(&mut self, close: u8, what: &str) -> Parse<bool> {
        match self.peek() {
            Some(b',') => {
                self.pos += 1;
                Ok(true)
            }
            Some(b) if b == close => {
                self.pos += 1;
                Ok(false)
            }
            None => Err(Why(Self::eof(what))),
            Some(_) => Err(Why(format!("expected `,` or `{}` in {what}, found {}", close as char, self.found()))),
        }
    }

    fn literal(&mut self, word: &[u8]) -> bool {
        if self.bytes[self.pos..].starts_with(word) {
            self.pos += word.len();
            true
        } else {
            false
        }
    }

    /// A string's raw bytes between the quotes (escapes left in), and whether it had any.
    fn raw_string(&mut self) -> Parse<(&'a [u8], bool)> {
        self.expect(b'"', "a string")?;
        let start = self.pos;
        let mut escaped = false;
        loop {
            let rest = &self.bytes[self.pos.min(self.bytes.len())..];
            let Some(i) = rest.iter().position(|&b| b == b'"' || b == b'\\' || b < 0x20) else {
                self.pos = self.bytes.len();
                return Err(Why(Self::eof("a string")));
            };
            self.pos += i;
            match self.bytes[self.pos] {
                b'"' => {
                    self.pos += 1;
                    return Ok((&self.bytes[start..self.pos - 1], escaped));
                }
                b'\\' => {
                    escaped = true;
                    self.pos += 2;
                }
                _ => return Err(Why("control character inside a string".into())),
            }
        }
    }

    fn string(&mut self) -> Parse<String> {
        let start = self.pos;
        let (raw, escaped) = self.raw_string()?;
        if escaped {
            // Rare: let serde_json apply the escapes exactly.
            return serde_json::from_slice(&self.bytes[start..self.pos]).map_err(|e| Why(format!("invalid string: {e}")));
        }
        std::str::from_utf8(raw).map(str::to_owned).map_err(|_| Why("string is not UTF-8".into()))
    }

    /// A JSON number as f32 (correctly rounded); NaN, infinities and overflow are refused.
    pub(super) fn number(&mut self) -> Parse<f32> {
        self.ws();
        let start = self.pos;
        let b = self.bytes;
        let mut p = start;
        let negative = b.get(p) == Some(&b'-');
        if negative {
            p += 1;
        }
        // Scan per the JSON grammar, gathering the digits into one integer on the way.
        let (mantissa, n_int) = digits(&b[p..], 0);
        p += n_int;
        if n_int == 0 {
            return Err(Why(match b.get(start) {
                Some(b'N' | b'I' | b'-') => {
                    let word: String =
                        b[start..].iter().take(9).take_while(|c| c.is_ascii_alphanumeric() || **c == b'-').map(|&c| c as char).collect();
                    format!("invalid number `{word}`: a coordinate must be a finite number")
                }
                _ => format!("invalid type: expected a number, found {}", self.found()),
            }));
        }
        let (mut mantissa, mut n_digits, mut exp10) = (mantissa, n_int, 0i32);
        if b.get(p) == Some(&b'.') {
            p += 1;
            let (m, n_frac) = digits(&b[p..], mantissa);
            if n_frac == 0 {
                self.pos = p;
                return Err(Why("invalid number: digits expected after `.`".into()));
            }
            p += n_frac;
            mantissa = m;
            n_digits += n_frac;
            exp10 = -(n_frac as i32);
        }
        if matches!(b.get(p), Some(b'e' | b'E')) {
            p += 1;
            let negative_exp = b.get(p) == Some(&b'-');
            if matches!(b.get(p), Some(b'+' | b'-')) {
                p += 1;
            }
            let (e, n_exp) = digits(&b[p..], 0);
            if n_exp == 0 {
                self.pos = p;
                return Err(Why("invalid number: digits expected in the exponent".into()));
            }
            p += n_exp;
            // Beyond 4 exponent digits the value is 0 or out of range anyway: leave it to std.
            let e = if n_exp > 4 { 99_999 } else { e as i32 };
            exp10 += if negative_exp { -e } else { e };
        }
        // Up to 19 digits fit in a u64 exactly; longer numbers take the general algorithm.
        let fast = if n_digits <= 19 { fast_f32(mantissa, exp10, negative) } else { None };
        let v = match fast {
            Some(v) => v,
            None => {
                // The scanned bytes are ASCII digits, signs, `.` and `e`: always UTF-8.
                let text = std::str::from_utf8(&b[start..p]).unwrap_or("");
                text.parse().map_err(|_| Why(format!("invalid number `{text}`")))?
            }
        };
        if !v.is_finite() {
            let text = String::from_utf8_lossy(&b[start..p]);
            return Err(Why(format!("{text} is not a finite coordinate (out of range)")));
        }
        self.pos = p;
        Ok(v)
    }

    /// Skips any JSON value.
    fn skip_value(&mut self, depth: usize) -> Parse<()> {
        if depth > MAX_DEPTH {
            return Err(Why(format!("nested more than {MAX_DEPTH} levels deep")));
        }
        match self.peek() {
            None => Err(Why(Self::eof("a value"))),
            Some(b'{') => {
                self.pos += 1;
                if self.peek() == Some(b'}') {
                    self.pos += 1;
                    return Ok(());
                }
                loop {
                    self.raw_string()?;
                    self.expect(b':', "an object")?;
                    self.skip_value(depth + 1)?;
                    if !self.more(b'}', "an object")? {
                        return Ok(());
                    }
                }
            }
            Some(b'[') => {
                self.pos += 1;
                if self.peek() == Some(b']') {
                    self.pos += 1;
                    return Ok(());
                }
                loop {
                    self.skip_value(depth + 1)?;
                    if !self.more(b']', "an array")? {
                        return Ok(());
                    }
                }
            }
            Some(b'"') => self.raw_string().map(|_| ()),
            Some(b'-' | b'0'..=b'9') => self.number().map(|_| ()),
            Some(_) => {
                if self.literal(b"true") || self.literal(b"false") || self.literal(b"null") {
                    Ok(())
                } else {
                    Err(Why(format!("expected a value, found {}", self.found())))
                }
            }
        }
    }

    pub(super) fn file(&mut self) -> Parse<JointFile> {
        if self.peek() != Some(b'[') {
            return Err(Why(format!("expected a JSON array of frames, found {}", self.found())));
        }
        self.pos += 1;
        let mut frames = Vec::with_capacity(256);
        if self.peek() == Some(b']') {
            self.pos += 1;
        } else {
            loop {
                self.place = Place { frame: Some(frames.len()), ..Place::default() };
                frames.push(self.frame()?);
                self.place = Place::default();
                if !self.more(b']', "the array of frames")? {
                    break;
                }
            }
        }
        if self.peek().is_some() {
            return Err(Why(format!("unexpected {} after the array of frames", self.found())));
        }
        Ok(JointFile { frames })
    }

    fn frame(&mut self) -> Parse<Frame> {
        if self.peek() != Some(b'[') {
            return Err(Why(format!("invalid type: expected an array of {SLOTS} body slots, found {}", self.found())));
        }
        self.pos += 1;
        let mut frame = Frame::default();
        let mut n = 0usize;
        if self.peek() != Some(b']') {
            loop {
                self.place.body = Some(n);
                let body = self.slot()?;
                if n < SLOTS {
                    frame.bodies[n] = body;
                }
                n += 1;
                self.place.body = None;
                if !self.more(b']', "a frame")? {
                    break;
                }
            }
        } else {
            self.pos += 1;
        }
        if n != SLOTS {
            return Err(Why(format!("has {n} body slots, expected {SLOTS}")));
        }
        Ok(frame)
    }

    fn slot(&mut self) -> Parse<Option<Box<Body>>> {
        match self.peek() {
            Some(b'n') if self.literal(b"null") => Ok(None),
            Some(b'{') => self.body().map(|b| Some(Box::new(b))),
            None => Err(Why(Self::eof("a frame"))),
            Some(_) => Err(Why(format!("invalid type: expected null or a body object, found {}", self.found()))),
        }
    }

    fn body(&mut self) -> Parse<Body> {
        self.expect(b'{', "a body")?;
        let mut body_type = None;
        let mut joints = None;
        if self.peek() == Some(b'}') {
            self.pos += 1;
        } else {
            loop {
                let key = self.key()?;
                self.expect(b':', "a body")?;
                match key {
                    b"joints" => {
                        self.place.field = Some("joints");
                        joints = Some(self.joints()?);
                        self.place.field = None;
                        self.place.joint = None;
                    }
                    b"type" => {
                        self.place.field = Some("type");
                        body_type = match self.peek() {
                            Some(b'"') => Some(self.string()?),
                            _ => {
                                let start = self.pos;
                                self.skip_value(1)?;
                                let raw = String::from_utf8_lossy(&self.bytes[start..self.pos]).into_owned();
                                (raw != "null").then_some(raw)
                            }
                        };
                        self.place.field = None;
                    }
                    _ => self.skip_value(1)?,
                }
                if !self.more(b'}', "a body")? {
                    break;
                }
            }
        }
        let Some(joints) = joints else {
            return Err(Why("body has no `joints`".into()));
        };
        Ok(Body { body_type, joints })
    }

    /// An object key (escapes in keys are kept raw: no known key has any).
    fn key(&mut self) -> Parse<&'a [u8]> {
        match self.peek() {
            Some(b'"') => self.raw_string().map(|(k, _)| k),
            None => Err(Why(Self::eof("an object"))),
            Some(_) => Err(Why(format!("expected a field name, found {}", self.found()))),
        }
    }

    fn joints(&mut self) -> Parse<[Joint; JOINTS]> {
        if self.peek() != Some(b'[') {
            return Err(Why(format!("invalid type: expected an array of {JOINTS} joints, found {}", self.found())));
        }
        self.pos += 1;
        let mut joints = [Joint::default(); JOINTS];
        let mut n = 0usize;
        if self.peek() == Some(b']') {
            self.pos += 1;
        } else {
            loop {
                self.place.joint = Some(n);
                let joint = self.joint()?;
                if n < JOINTS {
                    joints[n] = joint;
                }
                n += 1;
                if !self.more(b']', "the joints")? {
                    break;
                }
            }
        }
        self.place.joint = None;
        if n != JOINTS {
            return Err(Why(format!("body has {n} joints, expected {JOINTS}")));
        }
        Ok(joints)
    }

    /// The usual layout, `{"x":…,"y":…,"z":…,"depthX":…,"depthY":…,"colorX":…,"colorY":…}`
    /// (any whitespace), read without a general key lookup; anything else goes back to the
    /// general path, which also reports errors.
    fn canonical_joint(&mut self) -> Option<Joint> {
        const KEYS: [&[u8]; 7] = [b"\"x\"", b"\"y\"", b"\"z\"", b"\"depthX\"", b"\"depthY\"", b"\"colorX\"", b"\"colorY\""];
        let save = self.pos;
        let mut v = [0.0f32; 7];
        for (i, (slot, key)) in v.iter_mut().zip(KEYS).enumerate() {
            let open = if i == 0 { b'{' } else { b',' };
            let ok = self.peek() == Some(open)
                && {
                    self.pos += 1;
                    self.ws();
                    self.bytes[self.pos..].starts_with(key)
                }
                && {
                    self.pos += key.len();
                    self.peek() == Some(b':')
                }
                && {
                    self.pos += 1;
                    self.number().map(|x| *slot = x).is_ok()
                };
            if !ok {
                self.pos = save;
                return None;
            }
        }
        if self.peek() != Some(b'}') {
            self.pos = save;
            return None;
        }
        self.pos += 1;
        Some(Joint { x: v[0], y: v[1], z: v[2], depth_x: v[3], depth_y: v[4], color_x: v[5], color_y: v[6] })
    }

    fn joint(&mut self) -> Parse<Joint> {
        if self.peek() != Some(b'{') {
            return Err(Why(format!("invalid type: expected a joint object with x, y, z, found {}", self.found())));
        }
        if let Some(j) = self.canonical_joint() {
            return Ok(j);
        }
        self.pos += 1;
        let mut j = Joint::default();
        let mut seen = [false; 3];
        if self.peek() == Some(b'}') {
            self.pos += 1;
        } else {
            loop {
                let key = self.key()?;
                self.expect(b':', "a joint")?;
                let (name, slot): (&'static str, Option<&mut f32>) = match key {
                    b"x" => ("x", Some(&mut j.x)),
                    b"y" => ("y", Some(&mut j.y)),
                    b"z" => ("z", Some(&mut j.z)),
                    b"depthX" => ("depthX", Some(&mut j.depth_x)),
                    b"depthY" => ("depthY", Some(&mut j.depth_y)),
                    b"colorX" => ("colorX", Some(&mut j.color_x)),
                    b"colorY" => ("colorY", Some(&mut j.color_y)),
                    _ => ("", None),
                };
                match slot {
                    Some(slot) => {
                        self.place.field = Some(name);
                        *slot = self.number()?;
                        self.place.field = None;
                        match name {
                            "x" => seen[0] = true,
                            "y" => seen[1] = true,
                            "z" => seen[2] = true,
                            _ => {}
                        }
                    }
                    None => self.skip_value(1)?,
                }
                if !self.more(b'}', "a joint")? {
                    break;
                }
            }
        }
        for (ok, name) in seen.iter().zip(["x", "y", "z"]) {
            if !ok {
                self.place.field = Some(name);
                return Err(Why(format!("missing field `{name}`")));
            }
        }
        Ok(j)
    }
}

impl JointFile {
    /// Reads and parses a `.joint` file.
    pub fn read(path: &Path) -> Result<JointFile, FormatError> {
        let bytes = std::fs::read(path).map_err(|source| FormatError::Io { path: path.to_path_buf(), source })?;
        Self::parse(&bytes).map_err(|error| FormatError::Invalid { path: path.to_path_buf(), error: Box::new(error) })
    }

    /// Parses the bytes of a `.joint` file. The error names the place and the cause.
    pub fn parse(bytes: &[u8]) -> Result<JointFile, Malformed> {
        if bytes.iter().all(|b| b.is_ascii_whitespace()) {
            return Err(Malformed { place: Place::default(), message: "file is empty".into(), cut_short_at: None });
        }
        let mut parser = Parser::new(bytes);
        parser.file().map_err(|message| parser.located(message))
    }
}
