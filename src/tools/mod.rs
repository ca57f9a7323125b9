//! Tools around the loop, above the plant: `rollplant jitter` (the loop against cyclictest), the
//! cyclictest runner and parser, SVG histograms, and the virtual-bus workload they measure.
//! Nothing in the loop machinery ([`crate::rt`]) or the plant depends on them.

mod cyclictest;
pub mod jitter;
mod svg;
mod virtual_bench;

pub use cyclictest::{CyclictestRun, CyclictestSettings};
pub use svg::write_svg_histograms;
pub use virtual_bench::virtual_bench_workload;
