use std::fmt;

/// A failure of the command line, with its exit code: 2 for bad input (file, key, value),
/// 1 for a stage that ran and failed (infeasible design, certificate not verified, solver).
#[derive(Debug)]
pub enum CliError {
    /// Bad input; the message names the file, the key and the reason. Exit code 2.
    Input(String),
    /// A stage failed on good input. Exit code 1.
    Failed(String),
}

impl CliError {
    /// The process exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Input(_) => 2,
            CliError::Failed(_) => 1,
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CliError::Input(s) | CliError::Failed(s) => f.write_str(s),
        }
    }
}

impl std::error::Error for CliError {}

impl From<synth::SynthError> for CliError {
    fn from(e: synth::SynthError) -> Self {
        match e {
            synth::SynthError::Dimension { .. }
            | synth::SynthError::NonFinite { .. }
            | synth::SynthError::Invalid { .. } => CliError::Input(e.to_string()),
            _ => CliError::Failed(e.to_string()),
        }
    }
}
