//! The canonical JSON form of a model spec: written key by key, so that renaming a Rust field
//! cannot change a run id; it reads back as the same spec.

use super::*;
use serde_json::{Value as Json, json};

impl ModelSpec {
    /// The canonical form: every parameter, defaults filled in, `arch` included.
    pub fn to_json(&self) -> Json {
        match self {
            ModelSpec::Tcn(t) => {
                let mut m = json!({
                    "arch": "tcn",
                    "channels": t.channels,
                    "kernel": t.kernel,
                    "dilations": t.dilations,
                    "dropout": t.dropout,
                    "weight-norm": t.weight_norm,
                });
                // Absent for the default kernel, so older specs keep their ids.
                if t.train_kernel != TrainKernel::Fused {
                    m["train-kernel"] = json!(t.train_kernel.name());
                }
                training_json(&t.training, &mut m);
                m
            }
            ModelSpec::Transformer(t) => {
                let mut m = json!({
                    "arch": "transformer",
                    "d-model": t.d_model,
                    "heads": t.heads,
                    "encoder-layers": t.encoder_layers,
                    "decoder-layers": t.decoder_layers,
                    "feedforward": t.feedforward,
                    "dropout": t.dropout,
                    "input-window": t.input_window,
                });
                // Absent for the per-window design, so older specs keep their ids.
                if t.design != TransformerDesign::PerWindow {
                    m["design"] = json!(t.design.name());
                }
                // Absent for the default kernel, as for the TCN.
                if t.train_kernel != TrainKernel::Fused {
                    m["train-kernel"] = json!(t.train_kernel.name());
                }
                training_json(&t.training, &mut m);
                m
            }
            ModelSpec::RandomForest(f) => json!({
                "arch": "random-forest",
                "trees": f.trees,
                "window": f.window,
                "min-samples-leaf": f.min_samples_leaf,
                "min-samples-split": f.min_samples_split,
                "max-depth": f.max_depth,
                "max-features": match f.max_features {
                    MaxFeatures::Sqrt => json!("sqrt"),
                    MaxFeatures::Log2 => json!("log2"),
                    MaxFeatures::All => json!("all"),
                    MaxFeatures::Count(n) => json!(n),
                },
                "bootstrap": f.bootstrap,
                "features": f.features.iter().map(|s| s.name()).collect::<Vec<_>>(),
            }),
        }
    }
}

fn training_json(t: &Training, m: &mut Json) {
    if let Json::Object(m) = m {
        m.insert("lr".into(), json!(t.lr));
        m.insert("weight-decay".into(), json!(t.weight_decay));
        m.insert("epochs".into(), json!(t.epochs));
        m.insert("batch".into(), json!(t.batch));
        m.insert("crop".into(), json!(t.crop));
        m.insert("max-steps-per-epoch".into(), json!(t.max_steps_per_epoch));
        m.insert("grad-clip".into(), json!(t.grad_clip));
        // Written so that a spec that says what it said before this key existed keeps its ids.
        match t.validation {
            Validation::None => {
                m.insert("val-users".into(), json!(0));
            }
            Validation::Users(n) => {
                m.insert("val-users".into(), json!(n));
                if t.validation.loss_per_user() {
                    m.insert("val-loss".into(), json!("per-user"));
                }
            }
            Validation::Share(share) => {
                m.insert("validation".into(), json!({ "share": share }));
            }
        }
        if t.min_epochs > 1 {
            m.insert("min-epochs".into(), json!(t.min_epochs));
        }
        m.insert("patience".into(), json!(t.patience));
        m.insert("min-delta".into(), json!(t.min_delta));
        m.insert(
            "augment".into(),
            json!({"offset-deg": t.augment.offset_deg, "gain": t.augment.gain}),
        );
    }
}
