"""Tiny random-weight models built on the fly, saved with save_pretrained and loaded back like real ones."""
from __future__ import annotations

import json
from pathlib import Path


def _byte_chars() -> list[str]:
    """The 256 printable stand-ins byte-level BPE uses for bytes (as in GPT-2/CLIP)."""
    bs = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + list(range(ord("®"), ord("ÿ") + 1))
    cs, n = bs[:], 0
    for b in range(256):
        if b not in bs:
            bs.append(b)
            cs.append(256 + n)
            n += 1
    return [chr(c) for c in cs]


def write_clip_tokenizer(folder: Path) -> Path:
    """A CLIP tokenizer over single characters plus a few merges; ``<|endoftext|>`` gets the highest id."""
    from transformers import CLIPTokenizer

    chars = _byte_chars()
    merges = ["r u", "ru g</w>", "t a", "p e</w>", "c a", "u t", "i o", "o n</w>"]
    tokens = chars + [c + "</w>" for c in chars] + [a + b for a, b in (m.split() for m in merges)]
    tokens = list(dict.fromkeys(tokens)) + ["<|startoftext|>", "<|endoftext|>"]
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "vocab.json").write_text(json.dumps({t: i for i, t in enumerate(tokens)}))
    (folder / "merges.txt").write_text("#version: 0.2\n" + "\n".join(merges) + "\n")
    tok = CLIPTokenizer(str(folder / "vocab.json"), str(folder / "merges.txt"), pad_token="!", model_max_length=16)
    assert tok.convert_tokens_to_ids("<|endoftext|>") == len(tokens) - 1
    return folder


def build_tiny_owlv2(folder: Path, seed: int = 0) -> Path:
    """A 2-layer, 32-wide OWLv2 with a 64 × 64 input and its processor, saved to ``folder``."""
    import torch
    from transformers import (CLIPTokenizer, Owlv2Config, Owlv2ForObjectDetection, Owlv2ImageProcessor,
                              Owlv2Processor)

    write_clip_tokenizer(folder / "tokenizer")
    tokenizer = CLIPTokenizer(str(folder / "tokenizer" / "vocab.json"), str(folder / "tokenizer" / "merges.txt"),
                              pad_token="!", model_max_length=16)
    vocab = len(tokenizer)
    config = Owlv2Config(
        text_config=dict(vocab_size=vocab, hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                         num_attention_heads=4, max_position_embeddings=16, eos_token_id=vocab - 1,
                         bos_token_id=vocab - 2, pad_token_id=tokenizer.pad_token_id),
        vision_config=dict(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=4,
                           image_size=64, patch_size=16),
        projection_dim=32)
    torch.manual_seed(seed)
    model = Owlv2ForObjectDetection(config).eval()
    image_processor = Owlv2ImageProcessor(size={"height": 64, "width": 64})
    processor = Owlv2Processor(image_processor=image_processor, tokenizer=tokenizer)
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder
