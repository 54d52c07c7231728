//! Where the shared real data lives for the tests of every crate:
//! `../shared/data` beside the project (as CI lays it out).

use std::path::PathBuf;

/// The path of `rel` under the shared data folder. Panics with a message
/// naming the file when it is missing: a test that needs the data must fail,
/// not skip.
#[doc(hidden)]
pub fn path(rel: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(rel);
    assert!(
        p.exists(),
        "test data {} is missing: the tests need ../shared/data beside the project (see shared/data/README.md)",
        p.display()
    );
    p
}
