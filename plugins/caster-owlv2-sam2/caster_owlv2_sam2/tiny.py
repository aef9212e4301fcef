"""Tiny OWLv2 and SAM 2 models built in code and saved with ``save_pretrained``, for tests and
contract checks. They exercise the loading and the mechanics, not the quality.

- **SAM 2**: random weights (seeded); its masks are noise.
- **OWLv2**: random vision tower and box head (seeded): its boxes are noise, near its patch
  grid. Its *text* path is set by hand so that it behaves like a detector with a vocabulary:
  a query made only of :data:`KNOWN_WORDS` (the words of caster's tiny scene,
  ``caster_core.testing.fixtures.TINY_DESCRIPTIONS``, and its object names) scores about 0.999
  on every box, with a little image-dependent spread; a query with any other word (``"a green
  giraffe"``) scores under 0.01. How: the tokenizer knows the known words as whole tokens
  (character tokens otherwise); each character token carries a flag the one attention layer
  averages into the end-of-text token that OWLv2 pools; the flag turns the query embedding
  away from the image class embedding, which is nearly constant.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["save_tiny_owlv2", "save_tiny_sam2", "KNOWN_WORDS", "TINY_OWLV2_IMAGE_SIZE", "TINY_SAM2_IMAGE_SIZE"]

TINY_OWLV2_IMAGE_SIZE = 64  # 8 px patches: 64 boxes
TINY_SAM2_IMAGE_SIZE = 64  # low-resolution masks of 16 x 16


def _known_words() -> tuple[str, ...]:
    from caster_core.testing.fixtures import TINY_DESCRIPTIONS

    words = {word for text in TINY_DESCRIPTIONS.values() for word in text.lower().split()} | set(TINY_DESCRIPTIONS)
    return tuple(sorted(words | {"a", "an", "the"}))


KNOWN_WORDS: tuple[str, ...] = _known_words()
"""The words the tiny OWLv2 "knows": a query made of them only is found on every box."""


def _vocab_and_merges(words: tuple[str, ...]) -> tuple[dict[str, int], list[tuple[str, str]], set[str]]:
    """CLIP's layout cut down: printable ASCII characters (and their word-final ``</w>``
    forms), the known words as whole tokens through left-to-right merges, the specials last.
    ``<|endoftext|>`` has the largest id (OWLv2 pools the text at the argmax of the ids) and
    ``!`` is 0 (OWLv2 reads a query whose first id is 0 as padding; its tokenizer pads with
    ``!``). Returns the vocabulary, the merges and the known words' tokens."""
    chars = [chr(code) for code in range(33, 127)]
    vocab = {c: i for i, c in enumerate(chars)}
    vocab.update({c + "</w>": len(chars) + i for i, c in enumerate(chars)})
    merges: list[tuple[str, str]] = []
    known: set[str] = set()
    for word in words:
        pieces = list(word[:-1]) + [word[-1] + "</w>"]
        merged = pieces[0]
        for piece in pieces[1:]:
            pair = (merged, piece)
            merged = merged + piece
            if pair not in merges:
                merges.append(pair)
            vocab.setdefault(merged, len(vocab))
        known.add(merged)
    vocab["<|startoftext|>"] = len(vocab)
    vocab["<|endoftext|>"] = len(vocab)
    return vocab, merges, known


def save_tiny_owlv2(folder: Path, seed: int = 0) -> Path:
    """Save a tiny OWLv2 detector (one-layer text and vision towers of width 16, 64 px input,
    the hand-set text path of the module docstring), its tokenizer and image processor config
    into ``folder``."""
    import torch
    from transformers import CLIPTokenizer, Owlv2Config, Owlv2ForObjectDetection
    from transformers.utils import logging

    logging.disable_progress_bar()
    torch.manual_seed(seed)
    vocab, merges, known = _vocab_and_merges(KNOWN_WORDS)
    tokenizer = CLIPTokenizer(vocab=vocab, merges=merges, pad_token="!", model_max_length=16)
    for word in KNOWN_WORDS:  # each known word is one token, else the merges are wrong
        if len(tokenizer.tokenize(word)) != 1:
            raise RuntimeError(f"tiny OWLv2 tokenizer: {word!r} is {tokenizer.tokenize(word)}, not one token")
    width = 16
    config = Owlv2Config(
        text_config={
            "vocab_size": len(vocab), "hidden_size": width, "intermediate_size": 32, "num_hidden_layers": 1,
            "num_attention_heads": 1, "max_position_embeddings": 16, "pad_token_id": 0,
            "bos_token_id": vocab["<|startoftext|>"], "eos_token_id": vocab["<|endoftext|>"],
        },
        vision_config={
            "hidden_size": width, "intermediate_size": 32, "num_hidden_layers": 1, "num_attention_heads": 2,
            "image_size": TINY_OWLV2_IMAGE_SIZE, "patch_size": 8,
        },
        projection_dim=width,
    )
    model = Owlv2ForObjectDetection(config).eval()
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        text = model.owlv2.text_model
        # token embeddings: zero-mean random in dims 2.., 0 in dims 0 and 1; a character token
        # (not a known word, not a special) also carries the flag 4 in dim 0
        rest = torch.randn(len(vocab), width - 2, generator=generator)
        rest -= rest.mean(dim=1, keepdim=True)
        embedding = torch.zeros(len(vocab), width)
        embedding[:, 2:] = rest
        flagged = [i for token, i in vocab.items() if token not in known and not token.startswith("<|")]
        embedding[flagged, 0] = 4.0
        end = vocab["<|endoftext|>"]
        embedding[end] = 0.0
        embedding[end, 1], embedding[end, 2] = 1.0, -1.0  # the pooled token: dim 1 unless flagged tokens came before
        text.embeddings.token_embedding.weight.copy_(embedding)
        text.embeddings.position_embedding.weight.zero_()
        layer = text.encoder.layers[0]
        for projection in (layer.self_attn.q_proj, layer.self_attn.k_proj):  # uniform attention over the tokens so far
            projection.weight.zero_()
            projection.bias.zero_()
        for projection, gain in ((layer.self_attn.v_proj, 1.0), (layer.self_attn.out_proj, 16.0)):  # carry the flag (dim 0) only
            projection.weight.zero_()
            projection.bias.zero_()
            projection.weight[0, 0] = gain
        layer.mlp.fc2.weight.zero_()
        layer.mlp.fc2.bias.zero_()
        projection = torch.zeros(width, width)
        projection[0, 0] = projection[1, 1] = 1.0
        model.owlv2.text_projection.weight.copy_(projection)
        # image class embeddings: nearly constant along dim 1 (a little image-dependent spread);
        # logit = (cosine - 0.65) * 20: 7 for a known query, under -6 with a flagged token
        head = model.class_head
        head.dense0.weight.mul_(0.01)
        head.dense0.bias.zero_()
        head.dense0.bias[1] = 1.0
        head.logit_shift.weight.zero_()
        head.logit_shift.bias.fill_(-0.65)
        head.logit_scale.weight.zero_()
        head.logit_scale.bias.fill_(19.0)  # elu(19) + 1 = 20
        # boxes near the patch grid's cells, moved a little by the picture
        model.box_head.dense2.weight.mul_(0.05)
    folder = Path(folder)
    model.save_pretrained(folder)
    tokenizer.save_pretrained(folder)
    # written by hand: Owlv2ImageProcessor needs torchvision (or scipy for the PIL one) to be built
    (folder / "preprocessor_config.json").write_text(json.dumps({
        "image_processor_type": "Owlv2ImageProcessor", "processor_class": "Owlv2Processor",
        "size": {"height": TINY_OWLV2_IMAGE_SIZE, "width": TINY_OWLV2_IMAGE_SIZE},
        "do_pad": True, "do_rescale": True, "rescale_factor": 1 / 255, "do_normalize": True,
        "image_mean": [0.48145466, 0.4578275, 0.40821073], "image_std": [0.26862954, 0.26130258, 0.27577711],
    }, indent=2))
    return folder


def save_tiny_sam2(folder: Path, seed: int = 0) -> Path:
    """Save a tiny SAM 2 model (a 4-stage Hiera of widths 8..64, 64 px input, width-16 prompt
    encoder and mask decoder) and its image processor config into ``folder``."""
    import torch
    from transformers import (
        Sam2Config,
        Sam2HieraDetConfig,
        Sam2MaskDecoderConfig,
        Sam2Model,
        Sam2PromptEncoderConfig,
        Sam2VisionConfig,
    )
    from transformers.utils import logging

    logging.disable_progress_bar()
    torch.manual_seed(seed)
    size = TINY_SAM2_IMAGE_SIZE
    backbone = Sam2HieraDetConfig(
        hidden_size=8, num_attention_heads=1, image_size=[size, size],
        window_positional_embedding_background_size=[2, 2], blocks_per_stage=[1, 1, 2, 1],
        embed_dim_per_stage=[8, 16, 32, 64], num_attention_heads_per_stage=[1, 1, 1, 1],
        # a stage's first block pools with the previous stage's window halved: windows >= 2 there;
        # the global-attention block is not a pooling one (window 0 cannot be halved)
        window_size_per_stage=[4, 4, 4, 2], global_attention_blocks=[3],
    )
    vision = Sam2VisionConfig(
        backbone_config=backbone, backbone_channel_list=[64, 32, 16, 8],
        backbone_feature_sizes=[[size // 4, size // 4], [size // 8, size // 8], [size // 16, size // 16]], fpn_hidden_size=16,
    )
    config = Sam2Config(
        vision_config=vision,
        prompt_encoder_config=Sam2PromptEncoderConfig(hidden_size=16, image_size=size, patch_size=16, mask_input_channels=4),
        mask_decoder_config=Sam2MaskDecoderConfig(hidden_size=16, mlp_dim=32, num_attention_heads=2, iou_head_hidden_dim=16),
    )
    model = Sam2Model(config).eval()
    folder = Path(folder)
    model.save_pretrained(folder)
    # written by hand: Sam2ImageProcessor needs torchvision to be built
    (folder / "preprocessor_config.json").write_text(json.dumps({
        "image_processor_type": "Sam2ImageProcessorFast", "processor_class": "Sam2Processor",
        "size": {"height": size, "width": size}, "mask_size": {"height": size // 4, "width": size // 4},
        "do_resize": True, "do_rescale": True, "rescale_factor": 1 / 255, "do_normalize": True,
        "image_mean": [0.485, 0.456, 0.406], "image_std": [0.229, 0.224, 0.225],
    }, indent=2))
    return folder
