//! What a run gives back to people: summaries, the time series as CSV, plots, and the paper
//! reproduction table.

mod csv;
mod plot;
mod reproduce;
mod spread;
mod text;

pub use csv::{csv_header, parse_csv_row, write_csv, write_csv_row};
pub use plot::{Dash, Limit, Panel, Series, plot_panels, run_panels};
pub use reproduce::{PAPER_CASES, PaperCase, ReproducedCase, reproduce, write_figures};
pub use spread::{Histogram, Point, Scatter, plot_histograms, plot_scatters};
pub use text::reproduce_table;
