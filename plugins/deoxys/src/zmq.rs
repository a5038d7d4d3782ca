//! The part of libzmq's C API this plugin uses (PUB/SUB, non-blocking send and receive),
//! opened at run time from the system library (Debian's `libzmq5`, the reference
//! implementation the franka-interface itself links).
//!
//! Why not the `zmq` crate: its `zmq-sys` build script compiles a vendored libzmq from C++
//! source (≈ 49 CPU-seconds on these machines, plus a second TOML stack for `system-deps`) in
//! every build of the workspace, for the nine functions below. Opening the library when the
//! plugin starts keeps the workspace buildable without any C library, and a machine without
//! libzmq gets a clear error naming the package to install, at `seebelow check`.

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::sync::Arc;

use libloading::Library;

/// `ZMQ_PUB`.
pub const PUB: c_int = 1;
/// `ZMQ_SUB`.
pub const SUB: c_int = 2;
const SUBSCRIBE: c_int = 6;
const LINGER: c_int = 17;
const SNDHWM: c_int = 23;
const RCVHWM: c_int = 24;
const DONTWAIT: c_int = 1;
const EAGAIN: c_int = 11;

type CtxNew = unsafe extern "C" fn() -> *mut c_void;
type CtxTerm = unsafe extern "C" fn(*mut c_void) -> c_int;
type SocketFn = unsafe extern "C" fn(*mut c_void, c_int) -> *mut c_void;
type CloseFn = unsafe extern "C" fn(*mut c_void) -> c_int;
type EndpointFn = unsafe extern "C" fn(*mut c_void, *const c_char) -> c_int;
type SetSockOpt = unsafe extern "C" fn(*mut c_void, c_int, *const c_void, usize) -> c_int;
type SendFn = unsafe extern "C" fn(*mut c_void, *const c_void, usize, c_int) -> c_int;
type RecvFn = unsafe extern "C" fn(*mut c_void, *mut c_void, usize, c_int) -> c_int;
type ErrnoFn = unsafe extern "C" fn() -> c_int;
type StrErrorFn = unsafe extern "C" fn(c_int) -> *const c_char;

/// A libzmq error: the call and libzmq's message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Error(pub String);

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The loaded library and its functions.
struct Api {
    ctx_new: CtxNew,
    ctx_term: CtxTerm,
    socket: SocketFn,
    close: CloseFn,
    bind: EndpointFn,
    connect: EndpointFn,
    setsockopt: SetSockOpt,
    send: SendFn,
    recv: RecvFn,
    errno: ErrnoFn,
    strerror: StrErrorFn,
    _lib: Library,
}

impl Api {
    fn load(path: &str) -> Result<Api, Error> {
        // SAFETY: loading libzmq runs its initialisers, which have no preconditions.
        let lib = unsafe { Library::new(path) }.map_err(|e| {
            Error(format!(
                "cannot open libzmq `{path}` ({e}); install it (Debian: `apt-get install libzmq5`) or set `libzmq` to its path"
            ))
        })?;
        macro_rules! sym {
            ($name:literal) => {
                // SAFETY: the symbol is libzmq's, with the C signature of the field it fills
                // (zmq.h, stable across libzmq 4.x); the library outlives the pointer (`_lib`).
                *unsafe { lib.get($name) }
                    .map_err(|e| Error(format!("libzmq `{path}` lacks {}: {e}", $name)))?
            };
        }
        Ok(Api {
            ctx_new: sym!("zmq_ctx_new"),
            ctx_term: sym!("zmq_ctx_term"),
            socket: sym!("zmq_socket"),
            close: sym!("zmq_close"),
            bind: sym!("zmq_bind"),
            connect: sym!("zmq_connect"),
            setsockopt: sym!("zmq_setsockopt"),
            send: sym!("zmq_send"),
            recv: sym!("zmq_recv"),
            errno: sym!("zmq_errno"),
            strerror: sym!("zmq_strerror"),
            _lib: lib,
        })
    }

    fn error(&self, what: &str) -> Error {
        // SAFETY: zmq_errno takes no arguments; zmq_strerror returns a static C string.
        let message = unsafe {
            let code = (self.errno)();
            CStr::from_ptr((self.strerror)(code))
                .to_string_lossy()
                .into_owned()
        };
        Error(format!("{what}: {message}"))
    }
}

/// The context pointer; terminated when the context and its last socket are gone.
struct Ctx {
    api: Api,
    raw: *mut c_void,
}

// SAFETY: a libzmq context is thread-safe (zmq.h).
unsafe impl Send for Ctx {}
// SAFETY: as above: every libzmq context call may come from any thread.
unsafe impl Sync for Ctx {}

impl Drop for Ctx {
    fn drop(&mut self) {
        // SAFETY: no socket of the context is left (each holds the `Arc` this is the last of),
        // so zmq_ctx_term returns at once.
        unsafe { (self.api.ctx_term)(self.raw) };
    }
}

/// A libzmq context.
pub struct Context(Arc<Ctx>);

impl Context {
    /// Opens libzmq at `path` and makes a context.
    pub fn new(path: &str) -> Result<Context, Error> {
        let api = Api::load(path)?;
        // SAFETY: zmq_ctx_new has no preconditions.
        let raw = unsafe { (api.ctx_new)() };
        if raw.is_null() {
            return Err(api.error("zmq_ctx_new"));
        }
        Ok(Context(Arc::new(Ctx { api, raw })))
    }

    /// A socket of `kind` ([`PUB`] or [`SUB`]), with linger 0 (closing never waits).
    pub fn socket(&self, kind: c_int) -> Result<Socket, Error> {
        // SAFETY: the context is live (held by `self`).
        let raw = unsafe { (self.0.api.socket)(self.0.raw, kind) };
        if raw.is_null() {
            return Err(self.0.api.error("zmq_socket"));
        }
        let s = Socket {
            ctx: self.0.clone(),
            raw,
        };
        s.set_int(LINGER, 0)?;
        Ok(s)
    }
}

/// A libzmq socket (used from one thread at a time, as libzmq requires).
pub struct Socket {
    ctx: Arc<Ctx>,
    raw: *mut c_void,
}

// SAFETY: a socket may move between threads when it is not used from two at once (zmq.h);
// `&mut self` on every call ensures that.
unsafe impl Send for Socket {}

impl Socket {
    fn set(&self, option: c_int, value: &[u8]) -> Result<(), Error> {
        // SAFETY: `value` is a valid buffer of the given length for the call's duration.
        let rc = unsafe {
            (self.ctx.api.setsockopt)(self.raw, option, value.as_ptr().cast(), value.len())
        };
        if rc == 0 {
            Ok(())
        } else {
            Err(self.ctx.api.error("zmq_setsockopt"))
        }
    }

    fn set_int(&self, option: c_int, value: c_int) -> Result<(), Error> {
        self.set(option, &value.to_ne_bytes())
    }

    fn endpoint(&self, f: EndpointFn, what: &str, endpoint: &str) -> Result<(), Error> {
        let c = CString::new(endpoint)
            .map_err(|_| Error(format!("{what} {endpoint}: contains a NUL byte")))?;
        // SAFETY: `c` is a NUL-terminated string that outlives the call.
        let rc = unsafe { f(self.raw, c.as_ptr()) };
        if rc == 0 {
            Ok(())
        } else {
            Err(self.ctx.api.error(&format!("{what} {endpoint}")))
        }
    }

    /// Binds to `endpoint` (`tcp://*:5555`).
    pub fn bind(&mut self, endpoint: &str) -> Result<(), Error> {
        self.endpoint(self.ctx.api.bind, "bind", endpoint)
    }

    /// Connects to `endpoint` (`tcp://172.16.0.8:5556`).
    pub fn connect(&mut self, endpoint: &str) -> Result<(), Error> {
        self.endpoint(self.ctx.api.connect, "connect", endpoint)
    }

    /// Subscribes to every message (SUB).
    pub fn subscribe_all(&mut self) -> Result<(), Error> {
        self.set(SUBSCRIBE, b"")
    }

    /// The high-water marks: messages queued per direction before libzmq drops (PUB) or
    /// stops reading (SUB).
    pub fn set_hwm(&mut self, messages: c_int) -> Result<(), Error> {
        self.set_int(SNDHWM, messages)?;
        self.set_int(RCVHWM, messages)
    }

    /// Queues one message without blocking; false when the queue is full (PUB drops it).
    pub fn send(&mut self, bytes: &[u8]) -> Result<bool, Error> {
        // SAFETY: `bytes` is valid for the call; libzmq copies it before returning.
        let rc =
            unsafe { (self.ctx.api.send)(self.raw, bytes.as_ptr().cast(), bytes.len(), DONTWAIT) };
        if rc >= 0 {
            return Ok(true);
        }
        // SAFETY: as in `Api::error`.
        match unsafe { (self.ctx.api.errno)() } {
            EAGAIN => Ok(false),
            _ => Err(self.ctx.api.error("zmq_send")),
        }
    }

    /// The next queued message, without blocking (`None`: nothing queued). A message longer
    /// than `buf` is an error.
    pub fn recv<'b>(&mut self, buf: &'b mut [u8]) -> Result<Option<&'b [u8]>, Error> {
        // SAFETY: `buf` is a valid writable buffer of the given length for the call.
        let rc =
            unsafe { (self.ctx.api.recv)(self.raw, buf.as_mut_ptr().cast(), buf.len(), DONTWAIT) };
        if rc < 0 {
            // SAFETY: as in `Api::error`.
            return match unsafe { (self.ctx.api.errno)() } {
                EAGAIN => Ok(None),
                _ => Err(self.ctx.api.error("zmq_recv")),
            };
        }
        let n = rc as usize;
        if n > buf.len() {
            return Err(Error(format!(
                "zmq_recv: a {n}-byte message exceeds the {}-byte buffer",
                buf.len()
            )));
        }
        Ok(Some(&buf[..n]))
    }
}

impl Drop for Socket {
    fn drop(&mut self) {
        // SAFETY: the socket is live and not used after this.
        unsafe { (self.ctx.api.close)(self.raw) };
    }
}
