//! The `cnn` baseline: a ResNet-18-style regressor. A 7×7 stride-2 stem with BatchNorm and a
//! 3×3 max-pool, four stages of two basic residual blocks (widths w, 2w, 4w, 8w; stages 2–4
//! halve the map, with a 1×1 projection on the shortcut), global average pooling and a linear
//! layer to the joints. He et al.'s ResNet-18 is this layout with w = 64 at 224²; the paper's
//! ResNet-50 row is scaled here to w = 16 at 128², which a laptop CPU trains in minutes.

use crate::argn::model::{BatchNorm, Builder, Conv, Linear};
use crate::argn::ops;
use crate::argn::ArgnError;
use candle::Tensor;

/// Two 3×3 convolutions with BatchNorm and a residual shortcut.
struct BasicBlock {
    conv1: Conv,
    norm1: BatchNorm,
    conv2: Conv,
    norm2: BatchNorm,
    /// 1×1 projection (and its norm) when the block changes width or resolution.
    shortcut: Option<(Conv, BatchNorm)>,
}

impl BasicBlock {
    fn new(
        b: &mut Builder,
        name: &str,
        cin: usize,
        cout: usize,
        stride: usize,
    ) -> Result<Self, ArgnError> {
        let shortcut = if stride != 1 || cin != cout {
            Some((
                Conv::new(b, &format!("{name}.down.conv"), cin, cout, 1, stride, false)?,
                BatchNorm::new(b, &format!("{name}.down.norm"), cout)?,
            ))
        } else {
            None
        };
        Ok(BasicBlock {
            conv1: Conv::new(b, &format!("{name}.conv1"), cin, cout, 3, stride, false)?,
            norm1: BatchNorm::new(b, &format!("{name}.norm1"), cout)?,
            conv2: Conv::new(b, &format!("{name}.conv2"), cout, cout, 3, 1, false)?,
            norm2: BatchNorm::new(b, &format!("{name}.norm2"), cout)?,
            shortcut,
        })
    }

    fn forward(&self, x: &Tensor, train: bool) -> candle::Result<Tensor> {
        let h = self.norm1.forward(&self.conv1.forward(x)?, train)?.relu()?;
        let h = self.norm2.forward(&self.conv2.forward(&h)?, train)?;
        let skip = match &self.shortcut {
            Some((conv, norm)) => norm.forward(&conv.forward(x)?, train)?,
            None => x.clone(),
        };
        (h + skip)?.relu()
    }
}

/// The ResNet-18-style regressor.
pub(crate) struct ResNet {
    stem: Conv,
    stem_norm: BatchNorm,
    blocks: Vec<BasicBlock>,
    head: Linear,
}

impl ResNet {
    /// `cin` input channels, base width `w`, `out` outputs.
    pub(crate) fn new(
        b: &mut Builder,
        cin: usize,
        w: usize,
        out: usize,
    ) -> Result<Self, ArgnError> {
        let stem = Conv::new(b, "stem.conv", cin, w, 7, 2, false)?;
        let stem_norm = BatchNorm::new(b, "stem.norm", w)?;
        let mut blocks = vec![];
        let mut c = w;
        for stage in 0..4 {
            let cout = w << stage;
            for j in 0..2 {
                let stride = if stage > 0 && j == 0 { 2 } else { 1 };
                let name = format!("stage{}.block{j}", stage + 1);
                blocks.push(BasicBlock::new(b, &name, c, cout, stride)?);
                c = cout;
            }
        }
        let head = Linear::new(b, "head", c, out)?;
        Ok(ResNet {
            stem,
            stem_norm,
            blocks,
            head,
        })
    }

    /// `(B, out)` for a normalised `(B, cin, S, S)` batch; `train` uses and updates the
    /// BatchNorm batch statistics.
    pub(crate) fn forward(&self, x: &Tensor, train: bool) -> candle::Result<Tensor> {
        let x = self
            .stem_norm
            .forward(&self.stem.forward(x)?, train)?
            .relu()?;
        let mut x = ops::max_pool2d(&x)?;
        for block in &self.blocks {
            x = block.forward(&x, train)?;
        }
        self.head.forward(&x.mean((2, 3))?)
    }
}
