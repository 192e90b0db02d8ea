//! The `transformer` baseline: a small ViT regressor (Dosovitskiy et al.). The image is cut
//! into an 8×8 grid of patches (16 px at 128²), each embedded linearly with a learned position
//! embedding; four pre-norm transformer blocks (four heads of multi-head self-attention, then a
//! GELU MLP of twice the width) mix the 64 tokens; their mean, normalised, goes through a
//! linear layer to the joints. No class token: mean pooling is as good for regression and
//! one token cheaper.

use super::layers::{linear_nd, TokenNorm};
use crate::argn::model::{Builder, Conv, Init, Linear};
use crate::argn::ArgnError;
use candle::{Tensor, Var, D};

/// Patches per side of the token grid.
pub(crate) const GRID: usize = 8;
/// Transformer blocks.
const DEPTH: usize = 4;
/// Attention heads per block.
const HEADS: usize = 4;
/// MLP width, as a multiple of the token dimension.
const MLP_RATIO: usize = 2;

struct Block {
    norm1: TokenNorm,
    qkv: Linear,
    proj: Linear,
    norm2: TokenNorm,
    fc1: Linear,
    fc2: Linear,
    heads: usize,
}

impl Block {
    fn new(b: &mut Builder, name: &str, d: usize) -> Result<Self, ArgnError> {
        Ok(Block {
            norm1: TokenNorm::new(b, &format!("{name}.norm1"), d)?,
            qkv: Linear::new(b, &format!("{name}.attn.qkv"), d, 3 * d)?,
            proj: Linear::new(b, &format!("{name}.attn.proj"), d, d)?,
            norm2: TokenNorm::new(b, &format!("{name}.norm2"), d)?,
            fc1: Linear::new(b, &format!("{name}.mlp.fc1"), d, MLP_RATIO * d)?,
            fc2: Linear::new(b, &format!("{name}.mlp.fc2"), MLP_RATIO * d, d)?,
            heads: HEADS,
        })
    }

    /// `(B, N, D)` tokens to `(B, N, D)`.
    fn forward(&self, x: &Tensor) -> candle::Result<Tensor> {
        let (bsz, n, d) = x.dims3()?;
        let (h, dh) = (self.heads, d / self.heads);
        let qkv = linear_nd(&self.qkv, &self.norm1.forward(x)?)?
            .reshape((bsz, n, 3, h, dh))?
            .permute((2, 0, 3, 1, 4))?; // (3, B, H, N, dh)
        let q = qkv.get(0)?.contiguous()?;
        let k = qkv.get(1)?.contiguous()?;
        let v = qkv.get(2)?.contiguous()?;
        let scores = (q.matmul(&k.t()?.contiguous()?)? / (dh as f64).sqrt())?;
        let attn = candle_nn::ops::softmax(&scores, D::Minus1)?;
        let mixed = attn
            .matmul(&v)?
            .transpose(1, 2)?
            .contiguous()?
            .reshape((bsz, n, d))?;
        let x = (x + linear_nd(&self.proj, &mixed)?)?;
        let hidden = linear_nd(&self.fc1, &self.norm2.forward(&x)?)?.gelu()?;
        x + linear_nd(&self.fc2, &hidden)?
    }
}

/// The ViT regressor.
pub(crate) struct Vit {
    /// The patch embedding: a convolution with kernel and stride the patch size.
    embed: Conv,
    /// `(N, D)` learned position embedding.
    position: Var,
    blocks: Vec<Block>,
    norm: TokenNorm,
    head: Linear,
}

impl Vit {
    /// `cin` input channels, `side`² input, token dimension `d`, `out` outputs.
    pub(crate) fn new(
        b: &mut Builder,
        cin: usize,
        side: usize,
        d: usize,
        out: usize,
    ) -> Result<Self, ArgnError> {
        let patch = side / GRID;
        let embed = Conv::new(b, "embed", cin, d, patch, patch, true)?.with_pad(0);
        let position = b.param("position", &[GRID * GRID, d], Init::Uniform(0.02))?;
        let blocks = (0..DEPTH)
            .map(|i| Block::new(b, &format!("block{i}"), d))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Vit {
            embed,
            position,
            blocks,
            norm: TokenNorm::new(b, "norm", d)?,
            head: Linear::new(b, "head", d, out)?,
        })
    }

    /// `(B, out)` for a normalised `(B, cin, S, S)` batch.
    pub(crate) fn forward(&self, x: &Tensor) -> candle::Result<Tensor> {
        let e = self.embed.forward(x)?; // (B, D, 8, 8)
        let (bsz, d, gh, gw) = e.dims4()?;
        let mut t = e
            .reshape((bsz, d, gh * gw))?
            .transpose(1, 2)?
            .contiguous()?
            .broadcast_add(&self.position)?;
        for block in &self.blocks {
            t = block.forward(&t)?;
        }
        self.head.forward(&self.norm.forward(&t.mean(1)?)?)
    }
}
