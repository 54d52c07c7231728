//! Scenario files (TOML).
/// Placeholder.
pub struct Scenario;
impl Scenario {
    /// Placeholder.
    pub fn protocol(&self, _r: usize) -> crate::protocol::Protocol { crate::protocol::table2(1) }
}
/// Placeholder.
pub fn parse(_t: &str) -> Result<Scenario, String> { Err("todo".into()) }
