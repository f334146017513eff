//! Writing the generated protocol as a dataset folder, with its manifest.

use super::{SynthConfig, activity_names, generate};

/// Generates the protocol and writes it as the dataset `name` under `dir` (sequence files, then
/// the manifest, marked synthetic, with the generator's settings).
pub fn write(
    dir: &std::path::Path,
    name: &str,
    cfg: &SynthConfig,
) -> Result<crate::Manifest, crate::DataError> {
    use crate::manifest::{MANIFEST_FORMAT, Manifest, Source};
    let seqs = generate(cfg).map_err(crate::DataError::Config)?;
    let settings = [
        ("users", cfg.users.to_string()),
        ("seed", cfg.seed.to_string()),
        ("rate_hz", cfg.rate_hz.to_string()),
        (
            "generator",
            format!("gaitcast-data {}", env!("CARGO_PKG_VERSION")),
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let manifest = Manifest {
        format: MANIFEST_FORMAT,
        name: name.to_string(),
        description: "Synthetic paper protocol (Sec. IV-D): three routes x exosuit on/off per user"
            .to_string(),
        source: Source {
            kind: "synthetic".to_string(),
            path: None,
            citation: None,
            settings,
            synthetic: true,
        },
        rate_hz: cfg.rate_hz,
        features: crate::schema::thigh_features(),
        classes: crate::Class::ALL
            .iter()
            .map(|c| c.name().to_string())
            .collect(),
        label_rule: "route sections from a label switch pressed with a human delay; standing at \
                     start and end kept, labelled excluded"
            .to_string(),
        activity_codes: activity_names()
            .into_iter()
            .map(|(k, v)| (k, v.to_string()))
            .collect(),
        sequences: Vec::new(),
        rejected: Vec::new(),
        fingerprint: String::new(),
    };
    crate::store::write_dataset(dir, manifest, &seqs)
}
