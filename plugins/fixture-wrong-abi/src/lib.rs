//! A library built "for another ABI version": it exports the version symbol with a version
//! the host does not speak, so loading it must fail with a message naming both versions.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

/// Claims the next ABI version.
#[unsafe(no_mangle)]
pub extern "C" fn seebelow_abi_version() -> u32 {
    seebelow_sdk::abi::ABI_VERSION + 1
}

/// Never reached by a correct host: it must stop at the version check.
#[unsafe(no_mangle)]
pub extern "C" fn seebelow_library() -> *const seebelow_sdk::abi::LibraryDescriptor {
    std::ptr::null()
}
