//! Files the tools write: PNG images, NumPy arrays and JSON statistics, all written atomically
//! (to a temporary file beside the target, then renamed), so a failure leaves no partial file;
//! [`job`] is the one export chain (`zeno render` and the editor's export).

pub mod atomic;
pub mod job;
pub mod legend;
pub mod npy;
pub mod png;
