//! Back into burn: the surrogate scalar `Σ_p p · ∂L/∂p` over every parameter `p`, whose
//! gradient is exactly the loss's, so burn's AdamW steps the network as it would after its own
//! backward.

use burn::prelude::*;

use super::decoder::{Partial, QueryGrads};
use super::encoder::EncoderGrad;
use crate::transformer::banded::{BandedTransformer, QueryLayer};

/// `Σ p · g`, the surrogate term of one parameter.
fn term<const D: usize>(p: Tensor<D>, g: Vec<f32>) -> Tensor<1> {
    let dims = p.dims();
    let device = p.device();
    (p * Tensor::<D>::from_data(TensorData::new(g, dims), &device)).sum()
}

/// The surrogate terms of a linear layer.
fn linear_terms(terms: &mut Vec<Tensor<1>>, l: &burn::nn::Linear, dw: Vec<f32>, db: Vec<f32>) {
    terms.push(term(l.weight.val(), dw));
    if let Some(b) = &l.bias {
        terms.push(term(b.val(), db));
    }
}

/// The surrogate terms of a layer norm.
fn norm_terms(terms: &mut Vec<Tensor<1>>, n: &burn::nn::LayerNorm, dg: Vec<f32>, db: Vec<f32>) {
    terms.push(term(n.gamma.val(), dg));
    if let Some(b) = &n.beta {
        terms.push(term(b.val(), db));
    }
}

impl BandedTransformer {
    /// The surrogate of a batch's gradients: every parameter times its gradient, summed in
    /// the module's order from the learned queries on.
    pub(super) fn surrogate(
        &self,
        layer: &QueryLayer,
        query: QueryGrads,
        total: Partial,
        enc: EncoderGrad,
    ) -> Tensor<1> {
        let attn = &layer.attention;
        let mut terms = Vec::new();
        norm_terms(&mut terms, &layer.norm, query.d_gamma_q, query.d_beta_q);
        linear_terms(&mut terms, &attn.query, query.d_wq, query.d_bq);
        linear_terms(&mut terms, &attn.key, query.d_wk, query.d_bk);
        linear_terms(&mut terms, &attn.value, total.d_wv, total.d_bv);
        linear_terms(&mut terms, &attn.output, total.d_wo, total.d_bo);
        terms.push(term(attn.lag_bias.val(), total.d_bias));
        norm_terms(&mut terms, &self.head_norm, total.d_gamma_h, total.d_beta_h);
        linear_terms(&mut terms, &self.head, total.d_wh, total.d_bh);
        linear_terms(&mut terms, &self.embed, enc.embed.w, enc.embed.b);
        for (l, g) in self.encoder.iter().zip(enc.layers) {
            let a = &l.attention;
            norm_terms(
                &mut terms,
                &l.norm_attention,
                g.norm_attention.gamma,
                g.norm_attention.beta,
            );
            linear_terms(&mut terms, &a.query, g.query.w, g.query.b);
            linear_terms(&mut terms, &a.key, g.key.w, g.key.b);
            linear_terms(&mut terms, &a.value, g.value.w, g.value.b);
            linear_terms(&mut terms, &a.output, g.output.w, g.output.b);
            terms.push(term(a.lag_bias.val(), g.lag_bias));
            norm_terms(&mut terms, &l.norm_ff, g.norm_ff.gamma, g.norm_ff.beta);
            linear_terms(&mut terms, &l.ff.linear_inner, g.inner.w, g.inner.b);
            linear_terms(&mut terms, &l.ff.linear_outer, g.outer.w, g.outer.b);
        }
        norm_terms(
            &mut terms,
            &self.encoder_norm,
            enc.norm.gamma,
            enc.norm.beta,
        );
        let sur = term(self.queries.val(), query.d_q);
        terms.into_iter().fold(sur, |a, b| a + b)
    }
}
