//! Marks the cross-check inputs that are missing here (`tests/common/missing_cfg.rs` at the
//! workspace root), so that the command-line tests that need them are ignored with the reason.

#[path = "../../tests/common/missing_cfg.rs"]
mod missing_cfg;

fn main() {
    missing_cfg::emit(std::path::Path::new(env!("CARGO_MANIFEST_DIR")));
}
