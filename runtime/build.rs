//! The BC encoders of `intel_tex_2` are prebuilt ISPC kernels with a C++
//! runtime dependency that the crate does not declare: link the C++ library.

fn main() {
    let target = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    if target == "linux" || target == "android" {
        println!("cargo:rustc-link-lib=stdc++");
    } else if target == "macos" || target == "ios" {
        println!("cargo:rustc-link-lib=c++");
    }
}
