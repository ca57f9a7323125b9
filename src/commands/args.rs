//! Options several commands share.

use crate::bus::BusProfile;
use crate::bus::profile::ProfileError;
use std::path::PathBuf;

/// The `--bus PROFILE` option, shared by every command that speaks to a bus.
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct BusArgs {
    /// Bus profile (TOML) mapping the plant onto a DBC (default: the compiled-in
    /// hil-config/bus/rollplant.toml on dbc/rollplant.dbc).
    #[arg(long = "bus", value_name = "PROFILE")]
    pub profile: Option<PathBuf>,
}

impl BusArgs {
    /// Loads the profile these options name.
    pub fn load(&self) -> Result<BusProfile, ProfileError> {
        BusProfile::load(self.profile.as_deref())
    }
}
