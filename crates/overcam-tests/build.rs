//! Marks the cross-check inputs that are missing here (`tests/common/missing_cfg.rs`).

#[path = "../../tests/common/missing_cfg.rs"]
mod missing_cfg;

fn main() {
    missing_cfg::emit(std::path::Path::new(env!("CARGO_MANIFEST_DIR")));
}
