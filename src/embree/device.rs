//! The Embree device: creation (with the user's device config from
//! [`CONFIG_VARIABLE`]), the version check against the vendored bindings, and Embree's
//! error callback turned into Rust errors.

use super::ffi;
use std::ffi::{c_char, c_void, CStr, CString};
use std::fmt;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Arc, Mutex};

/// An error reported by Embree, or a refusal to run against an incompatible library.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EmbreeError {
    /// The library's version differs from the headers the bindings were made from.
    VersionMismatch { bindings: u32, library: u32 },
    /// Embree reported an error through its callback or `rtcGetDeviceError`.
    Api { code: u32, message: String },
    /// The input cannot be given to Embree (too many primitives for 32-bit ids, say).
    Input(String),
}

impl fmt::Display for EmbreeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let version = |v: &u32| format!("{}.{}.{}", v / 10000, v / 100 % 100, v % 100);
        match self {
            EmbreeError::VersionMismatch { bindings, library } => write!(
                f,
                "the linked Embree library is {} but detp's bindings were generated from the \
                 {} headers; rebuild detp (cargo build) against the installed Embree, or \
                 regenerate the bindings with vendor-bindings/generate.sh",
                version(library),
                version(bindings)
            ),
            EmbreeError::Api { code, message } => {
                write!(f, "Embree error {code} ({}): {message}", error_name(*code))
            }
            EmbreeError::Input(message) => write!(f, "Embree input: {message}"),
        }
    }
}

impl std::error::Error for EmbreeError {}

/// The environment variable whose value, when set, is handed to `rtcNewDevice` as its
/// config string: e.g. `isa=sse4.2` forces Embree's SSE4.2 kernels, `threads=1` its own
/// build threads. Results do not depend on the kernels (see [`super::Hit`]); this is how
/// that is tested, and how a run is pinned to what an older node can do.
pub const CONFIG_VARIABLE: &str = "DETP_EMBREE_CONFIG";

/// The kernel sets `isa=` may name (Embree 3 and 4 spellings). Embree itself takes any
/// other word silently as SSE2, which would make a typo look like a pinned run.
const KNOWN_ISAS: [&str; 7] = [
    "sse2",
    "sse4.2",
    "avx",
    "avx2",
    "avx512",
    "avx512knl",
    "avx512skx",
];

/// The device config the user set in [`CONFIG_VARIABLE`], if any.
fn user_config() -> Result<Option<CString>, EmbreeError> {
    let Some(value) = std::env::var_os(CONFIG_VARIABLE) else {
        return Ok(None);
    };
    let text = value
        .into_string()
        .map_err(|_| EmbreeError::Input(format!("{CONFIG_VARIABLE} is not valid UTF-8")))?;
    for setting in text.split(',') {
        if let Some((key, isa)) = setting.split_once('=') {
            let key = key.trim();
            if (key == "isa" || key == "max_isa") && !KNOWN_ISAS.contains(&isa.trim()) {
                return Err(EmbreeError::Input(format!(
                    "{CONFIG_VARIABLE}: {key}={} is not one of Embree's kernel sets ({})",
                    isa.trim(),
                    KNOWN_ISAS.join(", ")
                )));
            }
        }
    }
    CString::new(text)
        .map(Some)
        .map_err(|_| EmbreeError::Input(format!("{CONFIG_VARIABLE} holds a NUL character")))
}

fn error_name(code: u32) -> &'static str {
    match ffi::RTCError(code) {
        ffi::RTCError::RTC_ERROR_NONE => "none",
        ffi::RTCError::RTC_ERROR_UNKNOWN => "unknown",
        ffi::RTCError::RTC_ERROR_INVALID_ARGUMENT => "invalid argument",
        ffi::RTCError::RTC_ERROR_INVALID_OPERATION => "invalid operation",
        ffi::RTCError::RTC_ERROR_OUT_OF_MEMORY => "out of memory",
        ffi::RTCError::RTC_ERROR_UNSUPPORTED_CPU => "unsupported CPU",
        ffi::RTCError::RTC_ERROR_CANCELLED => "cancelled",
        _ => "unlisted",
    }
}

/// What the device callbacks write into; boxed so its address is stable.
struct DeviceSink {
    first: Mutex<Option<EmbreeError>>,
    /// Bytes Embree holds now, as its memory monitor reports them, and the most since
    /// the last reset.
    memory: AtomicI64,
    peak: AtomicI64,
}

struct DeviceInner {
    raw: ffi::RTCDevice,
    sink: Box<DeviceSink>,
    version: u32,
}

// SAFETY: an RTCDevice is a handle to Embree's internally synchronised device; Embree
// documents its API as thread-safe for distinct objects and for concurrent queries. The
// error sink is behind a Mutex.
unsafe impl Send for DeviceInner {}
// SAFETY: see `Send`; shared references only call thread-safe Embree functions.
unsafe impl Sync for DeviceInner {}

impl Drop for DeviceInner {
    fn drop(&mut self) {
        // SAFETY: `raw` came from rtcNewDevice and this is the last owner (scenes hold an
        // Arc to this inner value, so none outlives it).
        unsafe { ffi::rtcReleaseDevice(self.raw) }
    }
}

/// A shared handle to one Embree device. Cheap to clone.
#[derive(Clone)]
pub struct Device {
    inner: Arc<DeviceInner>,
}

unsafe extern "C" fn on_error(user: *mut c_void, code: ffi::RTCError, message: *const c_char) {
    // SAFETY: `user` is the `DeviceSink` registered in `Device::new`, boxed inside the
    // device's inner value, which outlives every callback of that device.
    let sink = unsafe { &*(user as *const DeviceSink) };
    let message = if message.is_null() {
        String::new()
    } else {
        // SAFETY: Embree passes a NUL-terminated string valid for the callback's duration.
        unsafe { CStr::from_ptr(message) }
            .to_string_lossy()
            .into_owned()
    };
    if let Ok(mut first) = sink.first.lock() {
        first.get_or_insert(EmbreeError::Api {
            code: code.0,
            message,
        });
    }
}

unsafe extern "C" fn on_memory(user: *mut c_void, bytes: isize, _post: bool) -> bool {
    // SAFETY: as in `on_error`: `user` is the device's boxed sink.
    let sink = unsafe { &*(user as *const DeviceSink) };
    let now = sink.memory.fetch_add(bytes as i64, Ordering::Relaxed) + bytes as i64;
    sink.peak.fetch_max(now, Ordering::Relaxed);
    true
}

impl Device {
    /// Creates a device, configured by [`CONFIG_VARIABLE`] when it is set, and checks
    /// that the linked library matches the bindings' major.minor version (the layout of
    /// `RTCHit` and the query context depend on it).
    pub fn new() -> Result<Device, EmbreeError> {
        let config = user_config()?;
        let config_pointer = config.as_ref().map_or(std::ptr::null(), |c| c.as_ptr());
        // SAFETY: the config is null (the default configuration) or a NUL-terminated
        // string that outlives the call; Embree parses it during the call only.
        let raw = unsafe { ffi::rtcNewDevice(config_pointer) };
        if raw.is_null() {
            // SAFETY: rtcGetDeviceError accepts a null device and then reports the error
            // of the last failed device creation on this thread.
            let code = unsafe { ffi::rtcGetDeviceError(std::ptr::null_mut()) };
            if let Some(c) = &config {
                return Err(EmbreeError::Input(format!(
                    "Embree refused the device config {CONFIG_VARIABLE}={:?} (error {}: {})",
                    c.to_string_lossy(),
                    code.0,
                    error_name(code.0)
                )));
            }
            return Err(EmbreeError::Api {
                code: code.0,
                message: "rtcNewDevice failed".into(),
            });
        }
        let sink = Box::new(DeviceSink {
            first: Mutex::new(None),
            memory: AtomicI64::new(0),
            peak: AtomicI64::new(0),
        });
        // SAFETY: `raw` is live; the user pointer is the boxed sink, kept alive with the
        // device in `DeviceInner`, and no callback can run once rtcReleaseDevice (in its
        // Drop) has returned.
        unsafe {
            let user = &*sink as *const DeviceSink as *mut c_void;
            ffi::rtcSetDeviceErrorFunction(raw, Some(on_error), user);
            ffi::rtcSetDeviceMemoryMonitorFunction(raw, Some(on_memory), user);
        };
        // SAFETY: `raw` is live and the property is a plain integer query.
        let version = unsafe {
            ffi::rtcGetDeviceProperty(raw, ffi::RTCDeviceProperty::RTC_DEVICE_PROPERTY_VERSION)
        } as u32;
        let device = Device {
            inner: Arc::new(DeviceInner { raw, sink, version }),
        };
        let bindings = ffi::RTC_VERSION;
        if version / 100 != bindings / 100 {
            return Err(EmbreeError::VersionMismatch {
                bindings,
                library: version,
            });
        }
        Ok(device)
    }

    /// The linked library's version, as Embree encodes it (3.13.5 is 31305).
    pub fn version(&self) -> u32 {
        self.inner.version
    }

    /// The version as text, e.g. `3.13.5`.
    pub fn version_string(&self) -> String {
        let v = self.inner.version;
        format!("{}.{}.{}", v / 10000, v / 100 % 100, v % 100)
    }

    /// The version of the Embree headers the vendored bindings were generated from, e.g.
    /// `3.13.5`; the library must match its major.minor ([`Device::new`]).
    pub fn bindings_version_string() -> String {
        let v = ffi::RTC_VERSION;
        format!("{}.{}.{}", v / 10000, v / 100 % 100, v % 100)
    }

    /// The widest ray packet the linked library traces natively on this CPU: 16 with
    /// AVX-512, 8 with AVX/AVX2, 4 with SSE: the SIMD width of the kernels Embree chose.
    /// `None` when the library was built without ray packets.
    pub fn simd_width(&self) -> Option<u32> {
        let supported = |property| {
            // SAFETY: the device is live and the property is a plain integer query.
            unsafe { ffi::rtcGetDeviceProperty(self.inner.raw, property) != 0 }
        };
        [
            (
                16,
                ffi::RTCDeviceProperty::RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED,
            ),
            (
                8,
                ffi::RTCDeviceProperty::RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED,
            ),
            (
                4,
                ffi::RTCDeviceProperty::RTC_DEVICE_PROPERTY_NATIVE_RAY4_SUPPORTED,
            ),
        ]
        .into_iter()
        .find(|&(_, property)| supported(property))
        .map(|(width, _)| width)
    }

    /// Which of Embree's kernel sets this device traces with: the `isa=` of
    /// [`CONFIG_VARIABLE`] when set, else the widest this CPU runs (Embree picks by the
    /// CPU), with the library's version, e.g. `Embree 3.13.5, avx2`. Parts of a sharded run
    /// record it, so that a merge can say when its shards ran different kernels.
    pub fn kernels(&self) -> String {
        let configured = std::env::var(CONFIG_VARIABLE).ok().and_then(|c| {
            c.split(',').find_map(|s| {
                let (key, value) = s.split_once('=')?;
                (key.trim() == "isa").then(|| value.trim().to_string())
            })
        });
        let detected = if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
        {
            "avx512"
        } else if std::arch::is_x86_feature_detected!("avx2") {
            "avx2"
        } else if std::arch::is_x86_feature_detected!("avx") {
            "avx"
        } else if std::arch::is_x86_feature_detected!("sse4.2") {
            "sse4.2"
        } else {
            "sse2"
        };
        format!(
            "Embree {}, {}",
            self.version_string(),
            configured.as_deref().unwrap_or(detected)
        )
    }

    /// Bytes Embree holds on this device now (its memory monitor's running total): BVHs,
    /// buffers and build scratch.
    pub fn memory_bytes(&self) -> u64 {
        self.inner.sink.memory.load(Ordering::Relaxed).max(0) as u64
    }

    /// The most bytes Embree held on this device since [`Device::reset_memory_peak`].
    pub fn memory_peak_bytes(&self) -> u64 {
        self.inner.sink.peak.load(Ordering::Relaxed).max(0) as u64
    }

    /// Starts a new peak from the bytes held now.
    pub fn reset_memory_peak(&self) {
        let now = self.inner.sink.memory.load(Ordering::Relaxed);
        self.inner.sink.peak.store(now, Ordering::Relaxed);
    }

    pub(super) fn raw(&self) -> ffi::RTCDevice {
        self.inner.raw
    }

    /// Returns (and clears) the first error Embree reported since the last check.
    pub(super) fn take_error(&self) -> Result<(), EmbreeError> {
        // SAFETY: the device is live; this reads and clears its per-thread error code.
        let code = unsafe { ffi::rtcGetDeviceError(self.inner.raw) };
        let reported = self.inner.sink.first.lock().ok().and_then(|mut e| e.take());
        match reported {
            Some(error) => Err(error),
            None if code != ffi::RTCError::RTC_ERROR_NONE => Err(EmbreeError::Api {
                code: code.0,
                message: "reported by rtcGetDeviceError".into(),
            }),
            None => Ok(()),
        }
    }
}
