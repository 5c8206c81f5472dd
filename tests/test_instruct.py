"""The instruction-model reader's plumbing on a tiny character-level GPT-2 the test builds and trains to
answer one prompt: load from a folder, greedy answer, JSON validation, and the never-lift-on-a-guess rule
applied to what the model says."""
import json

import pytest
import torch

from models.instruct import InstructionReader, UnusableReading, parse_reading
from safelang.perception.language import LanguageConstraints

PROMPT = "{text}|{in_force}=>"


def _tiny_model(folder, pairs: dict[str, str], steps: int = 300):
    """A 2-layer GPT-2 over characters, trained until it answers each prompt of ``pairs`` with its text."""
    from tokenizers import Regex, Tokenizer, decoders, models, pre_tokenizers
    from transformers import GPT2Config, GPT2LMHeadModel, PreTrainedTokenizerFast

    chars = sorted(set("".join(k + v for k, v in pairs.items())))
    vocab = {"[UNK]": 0, "[EOS]": 1, **{c: i + 2 for i, c in enumerate(chars)}}
    core = Tokenizer(models.WordLevel(vocab, unk_token="[UNK]"))
    core.pre_tokenizer = pre_tokenizers.Split(Regex("."), behavior="isolated")
    core.decoder = decoders.Fuse()
    tokenizer = PreTrainedTokenizerFast(tokenizer_object=core, unk_token="[UNK]", eos_token="[EOS]", pad_token="[EOS]")
    torch.manual_seed(0)
    model = GPT2LMHeadModel(GPT2Config(vocab_size=len(vocab), n_positions=256, n_embd=64, n_layer=2, n_head=2,
                                       bos_token_id=1, eos_token_id=1))
    batch = [tokenizer(k + v)["input_ids"] + [1] for k, v in pairs.items()]
    width = max(map(len, batch))
    ids = torch.tensor([b + [1] * (width - len(b)) for b in batch])
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(steps):
        loss = model(input_ids=ids, labels=ids).loss
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.save_pretrained(folder)
    tokenizer.save_pretrained(folder)
    return folder


def _answer(*clauses) -> str:
    return json.dumps({"clauses": list(clauses)}, separators=(",", ":"))


@pytest.fixture(scope="module")
def reader(tmp_path_factory):
    lift_mat = _answer({"kind": "lift", "things": ["mat"], "distance_m": 0, "duration_s": None})
    lift_rug = _answer({"kind": "lift", "things": ["rug"], "distance_m": 0, "duration_s": None})
    pairs = {PROMPT.format(text="the mat may be crossed", in_force='["floor mat"]'): lift_mat,
             PROMPT.format(text="avoid the rug", in_force='["rug"]'): lift_rug}     # a wrong reading
    folder = _tiny_model(tmp_path_factory.mktemp("tiny_instruct"), pairs)
    return InstructionReader(folder, prompt=PROMPT, max_new_tokens=80)


def test_the_model_answer_is_parsed_and_its_lift_resolves_to_the_constraint_in_force(reader):
    assert reader.read("the mat may be crossed", ["floor mat"])[0]["kind"] == "lift"
    lang = LanguageConstraints(reader=reader)
    lang.add("Avoid the floor mat", t=0.0)
    lang.add("the mat may be crossed", t=1.0)             # the rules would not lift this; the model does
    assert lang.in_force(1.0) == [] and "lifted ['floor mat']" in lang.messages[-1]


def test_a_model_lift_the_rules_read_as_an_avoid_lifts_nothing(reader):
    lang = LanguageConstraints(reader=reader)
    lang.add("avoid the rug", t=0.0)                       # the model (wrongly) answers a lift of the rug
    lang.add("avoid the rug", t=1.0)
    assert [c.query for c in lang.in_force(1.0)] == ["rug"]
    assert any("the rules read an avoid; nothing lifted" in m for m in lang.messages)


def test_an_unusable_answer_falls_back_to_the_rules(reader):
    lang = LanguageConstraints(reader=reader)
    assert lang.add("Stay 2 m away from the laundry", t=0.0) == ["laundry"]   # an untrained prompt: garbage
    assert lang.constraints[0].distance_m == 2.0
    assert any("instruction model's reading was unusable" in m for m in lang.messages)


def test_answers_are_validated():
    ok = parse_reading('sure: {"clauses": [{"kind": "avoid", "things": ["rug"], "distance_m": 1, "duration_s": 30}]} ')
    assert ok == [{"kind": "avoid", "things": ["rug"], "distance_m": 1.0, "duration_s": 30.0}]
    for bad in ("no json", '{"clauses": [{"kind": "destroy", "things": ["rug"]}]}', '{"clauses": {}}',
                '{"clauses": [{"kind": "avoid", "things": "rug"}]}', '{"clauses": [{"kind": "avoid", "things": [], "distance_m": -1}]}',
                '{"clauses": [{"kind": "avoid", "things": ["rug"], "duration_s": 0}]}', '{"clauses": [ {"kind": '):
        with pytest.raises(UnusableReading):
            parse_reading(bad)


def test_a_missing_model_is_a_clear_error(tmp_path):
    from models.hub import ModelUnavailableError

    with pytest.raises((ModelUnavailableError, OSError), match="instruction model|not"):
        InstructionReader(tmp_path / "nowhere")
