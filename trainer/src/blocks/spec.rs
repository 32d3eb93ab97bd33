//! The original's block configuration strings, parsed into block specs (the
//! original `latentfusion/modules/blocks.py: create_blocks`, `modules/unet.py: BaseUNet`).
//!
//! `"a,D,b,U,c"` lists channel widths; the first is the input width, every further width is one
//! block from the previous width, and a `D` (`U`) makes the *next* block downsample ×0.5 (upsample
//! ×2) after its convolutions. A U-Net string has a down list and an up list separated by `:`.

use std::ops::Range;

use serde::{Deserialize, Serialize};

/// Resampling at the end of a block (original `Interpolate`, bilinear / trilinear,
/// `align_corners = false`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Resample {
    /// No resampling.
    Keep,
    /// ×0.5 (token `D`).
    Down,
    /// ×2 (token `U`).
    Up,
}

impl Resample {
    /// Spatial side after this resampling; `None` when a downsampling meets an odd or zero side.
    pub fn side(self, side: usize) -> Option<usize> {
        match self {
            Resample::Keep => Some(side),
            Resample::Down => (side > 0 && side.is_multiple_of(2)).then_some(side / 2),
            Resample::Up => Some(side * 2),
        }
    }

    /// Change of the resolution level (log2 of the scale): −1, 0 or +1.
    fn level(self) -> i32 {
        match self {
            Resample::Keep => 0,
            Resample::Down => -1,
            Resample::Up => 1,
        }
    }
}

/// One block: `channels_in → channels_out`, then `resample` (skip channels not included).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlockSpec {
    /// Input width (without any skip connection).
    pub channels_in: usize,
    /// Output width.
    pub channels_out: usize,
    /// Resampling after the two convolutions.
    pub resample: Resample,
}

/// How the blocks of a stack are built: the original's two conv → LReLU → PixelNorm stages, or one
/// stage (about half the step time) and/or no PixelNorm (not in the original).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlockStyle {
    /// Convolution stages per block: 2 (the original) or 1.
    pub convs: usize,
    /// PixelNorm after every stage's LReLU (the original: yes).
    pub pixel_norm: bool,
}

impl BlockStyle {
    /// The original's block (`latentfusion/modules/blocks.py: Block`).
    pub const ORIGINAL: BlockStyle = BlockStyle { convs: 2, pixel_norm: true };
}

impl Default for BlockStyle {
    fn default() -> Self {
        Self::ORIGINAL
    }
}

/// A plain block stack: an input width and the blocks that follow it (empty for `"256"`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StackSpec {
    /// Input width (the first number of the string).
    pub channels: usize,
    /// The blocks, in order.
    pub blocks: Vec<BlockSpec>,
    /// How every block is built (the string does not say: [`BlockStyle::ORIGINAL`] when parsed).
    #[serde(default)]
    pub style: BlockStyle,
}

/// A U-Net: the down stack, then the up stack (skips: [`UNetSpec::skip_blocks`]).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct UNetSpec {
    /// Encoder blocks (before `:`).
    pub down: StackSpec,
    /// Decoder blocks (after `:`).
    pub up: StackSpec,
}

/// A malformed block configuration string.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SpecError {
    /// Nothing to parse.
    #[error("empty block config")]
    Empty,
    /// A token that is neither a positive width nor `D`/`U`.
    #[error("token {token:?} is neither a positive channel count nor D or U")]
    BadToken {
        /// The offending token.
        token: String,
    },
    /// The list does not start with the input width.
    #[error("must start with the input width, found {token:?}")]
    NoInputWidth {
        /// The first token.
        token: String,
    },
    /// `D`/`U` not followed by a width, or two of them in a row.
    #[error("a D or U must be followed by a channel count (at token {index})")]
    DanglingResample {
        /// Index of the token after which a width was expected.
        index: usize,
    },
    /// A U-Net string without exactly one `:`.
    #[error("a U-Net config needs exactly one ':' between the down and up lists, found {found}")]
    Colons {
        /// Number of `:` found.
        found: usize,
    },
    /// The up list does not start at the down list's output width.
    #[error("the up list starts at width {up_in} but the down list ends at width {down_out}")]
    Junction {
        /// Output width of the down list.
        down_out: usize,
        /// Input width of the up list.
        up_in: usize,
    },
    /// A skip connection joins tensors of different widths or resolutions.
    #[error(
        "up block {block} takes a skip of width {skip} at level {skip_level} but its input has width {input} at level {input_level}"
    )]
    Skip {
        /// Up-block index.
        block: usize,
        /// Width of the skipped down output.
        skip: usize,
        /// Width of the up block's input.
        input: usize,
        /// Resolution level (log2 scale) of the skipped down output.
        skip_level: i32,
        /// Resolution level of the up block's input.
        input_level: i32,
    },
}

impl StackSpec {
    /// Parses `"64,D,128,U,256"`.
    pub fn parse(config: &str) -> Result<Self, SpecError> {
        let mut tokens = config.split(',').map(str::trim);
        let first = tokens.next().filter(|t| !t.is_empty()).ok_or(SpecError::Empty)?;
        let channels = width(first).ok_or_else(|| SpecError::NoInputWidth { token: first.to_owned() })?;
        let (mut blocks, mut resample, mut last) = (Vec::new(), None, channels);
        for (index, token) in tokens.enumerate() {
            let next = match token {
                "D" => Some(Resample::Down),
                "U" => Some(Resample::Up),
                _ => None,
            };
            match (next, resample) {
                (Some(_), Some(_)) => return Err(SpecError::DanglingResample { index }),
                (Some(_), None) => resample = next,
                (None, _) => {
                    let channels_out = width(token).ok_or_else(|| SpecError::BadToken { token: token.to_owned() })?;
                    let resample = resample.take().unwrap_or(Resample::Keep);
                    blocks.push(BlockSpec { channels_in: last, channels_out, resample });
                    last = channels_out;
                }
            }
        }
        match resample {
            Some(_) => Err(SpecError::DanglingResample { index: config.split(',').count() - 1 }),
            None => Ok(StackSpec { channels, blocks, style: BlockStyle::ORIGINAL }),
        }
    }

    /// A stack without blocks (the original's `"none"`) of the given width.
    pub fn empty(channels: usize) -> Self {
        StackSpec { channels, blocks: Vec::new(), style: BlockStyle::ORIGINAL }
    }

    /// The same stack with blocks of `style`.
    pub fn with_style(self, style: BlockStyle) -> Self {
        StackSpec { style, ..self }
    }

    /// Output width.
    pub fn channels_out(&self) -> usize {
        self.blocks.last().map_or(self.channels, |b| b.channels_out)
    }

    /// Spatial side after the stack, for an input of side `side`; `Err(s)` when a block would halve
    /// an odd or zero side `s`.
    pub fn output_side(&self, side: usize) -> Result<usize, usize> {
        self.blocks.iter().try_fold(side, |s, b| b.resample.side(s).ok_or(s))
    }

    /// Resolution level (log2 scale relative to the input) after each block.
    fn levels(&self, start: i32) -> Vec<i32> {
        self.blocks
            .iter()
            .scan(start, |level, b| {
                *level += b.resample.level();
                Some(*level)
            })
            .collect()
    }
}

impl UNetSpec {
    /// Parses `"64,D,128:128,U,64"` and checks the junction and every skip connection.
    pub fn parse(config: &str) -> Result<Self, SpecError> {
        let parts: Vec<&str> = config.split(':').collect();
        let [down, up] = parts[..] else {
            return Err(SpecError::Colons { found: parts.len() - 1 });
        };
        let spec = UNetSpec { down: StackSpec::parse(down)?, up: StackSpec::parse(up)? };
        if spec.down.channels_out() != spec.up.channels {
            return Err(SpecError::Junction { down_out: spec.down.channels_out(), up_in: spec.up.channels });
        }
        spec.check_skips()?;
        Ok(spec)
    }

    /// The same U-Net with blocks of `style` in both halves.
    pub fn with_style(self, style: BlockStyle) -> Self {
        UNetSpec { down: self.down.with_style(style), up: self.up.with_style(style) }
    }

    /// Up blocks that concatenate a skip: indices `1 .. min(#down, #up)`. Up block `i` takes the output
    /// of down block `#down − 1 − i` (the original stores down outputs newest-first and takes index i).
    pub fn skip_blocks(&self) -> Range<usize> {
        1..self.down.blocks.len().min(self.up.blocks.len()).max(1)
    }

    /// Input width.
    pub fn channels_in(&self) -> usize {
        self.down.channels
    }

    /// Output width.
    pub fn channels_out(&self) -> usize {
        self.up.channels_out()
    }

    /// Spatial side of the output for an input of side `side` (errors as [`StackSpec::output_side`]).
    pub fn output_side(&self, side: usize) -> Result<usize, usize> {
        self.up.output_side(self.down.output_side(side)?)
    }

    /// The skipped tensor must have the up block's input width and resolution.
    fn check_skips(&self) -> Result<(), SpecError> {
        let down_levels = self.down.levels(0);
        let bottom = down_levels.last().copied().unwrap_or(0);
        let up_levels = self.up.levels(bottom);
        for block in self.skip_blocks() {
            let source = self.down.blocks.len() - 1 - block;
            let (skip, input) = (self.down.blocks[source].channels_out, self.up.blocks[block].channels_in);
            let (skip_level, input_level) = (down_levels[source], up_levels[block - 1]);
            if skip != input || skip_level != input_level {
                return Err(SpecError::Skip { block, skip, input, skip_level, input_level });
            }
        }
        Ok(())
    }
}

/// A positive channel count.
fn width(token: &str) -> Option<usize> {
    token.parse().ok().filter(|&w| w > 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(channels_in: usize, channels_out: usize, resample: Resample) -> BlockSpec {
        BlockSpec { channels_in, channels_out, resample }
    }

    #[test]
    fn stack_parses_widths_and_resampling_of_next_block() {
        use Resample::*;
        let spec = StackSpec::parse("64,D,128,U,256,256").expect("valid");
        assert_eq!(spec.channels, 64);
        assert_eq!(spec.blocks, [block(64, 128, Down), block(128, 256, Up), block(256, 256, Keep)]);
        assert_eq!(spec.channels_out(), 256);
        assert_eq!(spec.output_side(16), Ok(16));
        assert_eq!(spec.output_side(5), Err(5), "the first block would halve 5");
        assert_eq!(StackSpec::parse("256").expect("valid"), StackSpec::empty(256));
    }

    #[test]
    fn train_sh_pixel_encoder_gives_documented_blocks_and_one_skip() {
        use Resample::*;
        let spec = UNetSpec::parse("64,D,128,D,196,D,256,D,512,D,512,D,512:512,U,512,U,256").expect("valid");
        let down = [(64, 128), (128, 196), (196, 256), (256, 512), (512, 512), (512, 512)];
        let expected: Vec<_> = down.iter().map(|&(i, o)| block(i, o, Down)).collect();
        assert_eq!(spec.down.blocks, expected);
        assert_eq!(spec.up.blocks, [block(512, 512, Up), block(512, 256, Up)]);
        assert_eq!(spec.skip_blocks(), 1..2);
        assert_eq!(spec.output_side(256), Ok(16));
        assert_eq!((spec.channels_in(), spec.channels_out()), (64, 256));
    }

    #[test]
    fn paper_pixel_decoder_gives_documented_blocks_and_skips() {
        let spec = UNetSpec::parse("256,D,512,D,512,D,512:512,U,512,U,512,U,256,U,128,U,64,U,32").expect("valid");
        assert_eq!(spec.down.blocks.len(), 3);
        assert_eq!(spec.up.blocks.len(), 6);
        assert_eq!(spec.skip_blocks(), 1..3);
        assert_eq!(spec.output_side(16), Ok(128));
        let train_sh = UNetSpec::parse("256,D,512,D,512:512,U,512,U,512,U,256,U,196,U,128,U,64").expect("valid");
        assert_eq!(train_sh.skip_blocks(), 1..2);
        assert_eq!(train_sh.output_side(16), Ok(256));
    }

    #[test]
    fn single_down_or_up_block_has_no_skips() {
        assert!(UNetSpec::parse("8,D,16:16,U,8").expect("valid").skip_blocks().is_empty());
    }

    #[test]
    fn malformed_strings_are_rejected_with_the_reason() {
        assert_eq!(StackSpec::parse(""), Err(SpecError::Empty));
        assert_eq!(StackSpec::parse("D,64"), Err(SpecError::NoInputWidth { token: "D".into() }));
        assert_eq!(StackSpec::parse("64,X"), Err(SpecError::BadToken { token: "X".into() }));
        assert_eq!(StackSpec::parse("64,0"), Err(SpecError::BadToken { token: "0".into() }));
        assert_eq!(StackSpec::parse("64,D,D,32"), Err(SpecError::DanglingResample { index: 1 }));
        assert_eq!(StackSpec::parse("64,32,U"), Err(SpecError::DanglingResample { index: 2 }));
        assert_eq!(UNetSpec::parse("64,32"), Err(SpecError::Colons { found: 0 }));
        assert_eq!(UNetSpec::parse("64,D,32:16,U,8"), Err(SpecError::Junction { down_out: 32, up_in: 16 }));
        // Up block 1 would concatenate the 128-wide down output to its 64-wide input.
        let err = UNetSpec::parse("64,D,128,D,256:256,U,64,U,32").expect_err("skip width mismatch");
        assert!(matches!(err, SpecError::Skip { block: 1, skip: 128, input: 64, .. }), "{err:?}");
    }
}
