//! `tsftc cases --write`: a case file with every section a run uses written out — the case's own
//! text (with its comments, the `#:schema` line naming the schema beside it) and, for each of `[scenario]`, `[simulation]` and `[campaign]` it
//! leaves out, that section with the values in force, so a user sees what will run. Parsing the
//! written text gives the same case (tested).

use super::campaign::{relative_defaults, CampaignSection};
use super::Case;
use crate::Error;
use serde::Serialize;

fn ser<T: Serialize>(what: &str, v: &T) -> Result<String, Error> {
    toml::to_string(v).map_err(|e| Error::Failed(format!("writing {what}: {e}")))
}

/// One TOML value on one line (`{ dist = "uniform", low = 0.5, high = 1.5 }`).
fn inline<T: Serialize>(what: &str, v: &T) -> Result<String, Error> {
    let value = toml::Value::try_from(v).map_err(|e| Error::Failed(format!("{what}: {e}")))?;
    Ok(value.to_string())
}

/// The `[campaign]` section in force for a case without one. The plant distributions that
/// follow the case's `[vehicle]` and `[tyre]` are written as comments with their present
/// values, so that editing the vehicle still moves them (an uncommented line fixes them).
fn campaign_text(case: &Case) -> Result<String, Error> {
    let section = CampaignSection::default();
    let mut s = String::from(
        "\n# The Monte Carlo campaign (`tsftc campaign`; with this section `tsftc run` runs it too —\n\
         # delete the section to leave it out). Distributions: { dist = \"fixed\", value },\n\
         # { dist = \"uniform\", low, high }, { dist = \"normal\", mean, std, low?, high? },\n\
         # { dist = \"choice\", options }.\n[campaign]\n",
    );
    s +=
        "# Plant distributions relative to [vehicle] and [tyre] (these are their values for this\n\
          # case; uncomment a line to fix it):\n";
    let why = [
        "U(0.7 μ, μ) of [tyre] mu_peak",
        "N(U, 0.075 U) in [0.8 U, 1.2 U] of [vehicle] speed",
        "U(14/15 m, 1.1 m) of [vehicle] mass",
        "U(14/15 J, 1.1 J) of [vehicle] yaw_inertia",
        "[tyre] shape_c",
        "[tyre] curvature_e",
    ];
    for ((key, dist), why) in relative_defaults(&case.vehicle, &case.tyre).iter().zip(why) {
        s += &format!("# {key} = {}   # {why}\n", inline(key, dist)?);
    }
    let table = toml::Value::try_from(&section)
        .map_err(|e| Error::Failed(format!("writing [campaign]: {e}")))?;
    let toml::Value::Table(table) = table else {
        return Err(Error::Failed("[campaign] is not a table".into()));
    };
    let mut pass = None;
    for (key, value) in &table {
        if key == "pass" {
            pass = Some(value.clone());
            continue;
        }
        s += &format!("{key} = {value}\n");
    }
    if let Some(pass) = pass {
        s +=
            "\n# A run of a law passes when every limit that judges it holds (docs/guide/campaigns.md, pass criteria);\n\
              # max_u = u_max (rad) judges the actuator limit when given.\n[campaign.pass]\n";
        s += &ser("[campaign.pass]", &pass)?;
    }
    Ok(s)
}

/// The case's text with every section that it leaves out written with its values in force.
///
/// # Errors
/// [`Error::Input`] when `text` is not a valid case; [`Error::Failed`] if a section cannot be
/// written as TOML.
pub fn with_every_section(origin: &str, text: &str) -> Result<String, Error> {
    let case = Case::parse(origin, text)?;
    // the schema directive for the file beside its schema (an embedded case names the copy in
    // the repository's docs/)
    let body = match text.split_once('\n') {
        Some((first, rest)) if first.starts_with("#:schema") => rest,
        _ => text,
    };
    let text = format!("{}\n{body}", super::schema::directive());
    let text = text.as_str();
    if case.ts.is_some() {
        // a [ts] case carries its scenario and campaign itself; the vehicle's defaults do
        // not apply to it
        return Ok(text.to_string());
    }
    let raw: toml::Table = toml::from_str(text)
        .map_err(|e| Error::Input(format!("{origin}: {}", e.to_string().trim_end())))?;
    let mut out = text.trim_end().to_string();
    out.push('\n');
    if !raw.contains_key("simulation") {
        #[derive(Serialize)]
        struct W<'a> {
            simulation: &'a super::simulation::SimulationSection,
        }
        out += "\n# How `simulate` and `run` integrate: plant \"nonlinear\" or \"ts\", integrator \"rk4\"\n\
                # (at the scenario step) or \"dp45\" (rtol, atol, sample).\n";
        out += &ser(
            "[simulation]",
            &W {
                simulation: &case.simulation,
            },
        )?;
    }
    match raw.get("campaign") {
        None => out += &campaign_text(&case)?,
        // a [campaign] of the case's own without its pass criteria: write those in force
        Some(toml::Value::Table(c)) if !c.contains_key("pass") => {
            out += "\n# The pass criteria in force for the campaign above (docs/guide/campaigns.md).\n[campaign.pass]\n";
            out += &ser("[campaign.pass]", &case.campaign.pass)?;
        }
        Some(_) => {}
    }
    if !raw.contains_key("scenario") {
        out += "\n# The simulated scenario (here the paper's, METHOD.md §7): the driver's steering\n\
                # (known_input, rad), the disturbance (kN·m) and one fault signal per column of D_f\n\
                # (rad/s); signal kinds in docs/guide/commands.md (Scenarios and signals).\n[scenario]\n";
        let toml::Value::Table(table) = toml::Value::try_from(case.scenario())
            .map_err(|e| Error::Failed(format!("writing [scenario]: {e}")))?
        else {
            return Err(Error::Failed("[scenario] is not a table".into()));
        };
        // scalars first, then one signal per line, as a user writes them
        for (key, value) in table.iter().filter(|(_, v)| !v.is_array()) {
            out += &format!("{key} = {value}\n");
        }
        for (key, value) in table.iter().filter(|(_, v)| v.is_array()) {
            match value.as_array() {
                Some(items) if items.iter().any(|v| v.is_table()) => {
                    out += &format!("{key} = [\n");
                    for item in items {
                        out += &format!("  {item},\n");
                    }
                    out += "]\n";
                }
                _ => out += &format!("{key} = {value}\n"),
            }
        }
    }
    Ok(out)
}
