"""Language: the R2R tokenizer, vocabularies (build, encode/decode, files, hashes) and word vectors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from langnav.errors import DataError
from langnav.text import tokenize
from langnav.text.embeddings import embedding_matrix, glove_package_vectors, load_vectors, train_word2vec
from langnav.text.vocab import BOS, EOS, PAD, SPECIALS, UNK, Tokenizer, VocabularyMismatch, pad_batch
from tests.helpers.paths import REPO

TEXTS = [
    "Walk past the sofa, then stop.",
    "Walk into the kitchen and stop.",
    "Turn left and walk past the table.",
    "Go up the stairs, then turn left.",
]


# ----- tokenize -------------------------------------------------------------------------------
def test_tokenize_r2r_convention():
    assert tokenize("Walk past the sofa, then stop.") == ["walk", "past", "the", "sofa", ",", "then", "stop", "."]


def test_tokenize_lower_cases_and_splits_every_punctuation_mark():
    assert tokenize("  Go UP the 2nd stairs!!  Don't stop ") == ["go", "up", "the", "2nd", "stairs", "!", "!", "don", "'", "t", "stop"]
    assert tokenize("") == []
    assert tokenize(" \t\n ") == []


# ----- Tokenizer.build ------------------------------------------------------------------------
def test_build_puts_specials_first_in_order():
    tok = Tokenizer.build(TEXTS, min_count=1)
    assert tok.tokens[:4] == [PAD, UNK, EOS, BOS]
    assert (tok.pad_id, tok.unk_id, tok.eos_id, tok.bos_id) == (0, 1, 2, 3)


def test_build_min_count_rule_and_frequency_order():
    # counts: the 4, walk 3, stop 2, left 2, past 2, then 2, turn 2, "," 2, "." 4, and 2, others 1
    tok = Tokenizer.build(TEXTS, min_count=2)
    words = tok.tokens[len(SPECIALS):]
    counts: dict[str, int] = {}
    for t in TEXTS:
        for w in tokenize(t):
            counts[w] = counts.get(w, 0) + 1
    assert set(words) == {w for w, c in counts.items() if c >= 2}
    assert "sofa" not in tok.index and "kitchen" not in tok.index  # seen once
    # most frequent first, ties broken alphabetically
    assert words == sorted(words, key=lambda w: (-counts[w], w))
    assert words[:2] == [".", "the"]


def test_build_min_count_boundary_is_inclusive():
    tok = Tokenizer.build(["a a a b b c"], min_count=3)
    assert tok.tokens[len(SPECIALS):] == ["a"]
    tok = Tokenizer.build(["a a a b b c"], min_count=2)
    assert tok.tokens[len(SPECIALS):] == ["a", "b"]


def test_build_max_size_counts_the_specials():
    tok = Tokenizer.build(TEXTS, min_count=1, max_size=6)
    assert len(tok) == 6
    assert tok.tokens[4:] == [".", "the"]


# ----- encode / decode -----------------------------------------------------------------------
def test_encode_decode_round_trip():
    tok = Tokenizer.build(TEXTS, min_count=1)
    text = "Walk past the sofa, then stop."
    ids = tok.encode(text)
    assert ids[-1] == tok.eos_id
    assert len(ids) == len(tokenize(text)) + 1
    assert tok.decode(ids) == "walk past the sofa , then stop ."
    assert tokenize(tok.decode(ids)) == tokenize(text)


def test_decode_stops_at_eos_and_skips_padding_and_bos():
    tok = Tokenizer.build(TEXTS, min_count=1)
    walk, stop = tok.index["walk"], tok.index["stop"]
    assert tok.decode([tok.bos_id, walk, stop, tok.eos_id, walk, walk]) == "walk stop"
    assert tok.decode([walk, stop, tok.eos_id, tok.pad_id, tok.pad_id]) == "walk stop"
    assert tok.decode(np.array([walk, tok.pad_id, stop])) == "walk stop"


def test_unknown_words_become_unk():
    tok = Tokenizer.build(TEXTS, min_count=1)
    ids = tok.encode("walk past the piano")
    assert ids == [tok.index["walk"], tok.index["past"], tok.index["the"], tok.unk_id, tok.eos_id]
    assert tok.decode(ids) == "walk past the <UNK>"


def test_truncation_keeps_eos():
    tok = Tokenizer.build(TEXTS, min_count=1)
    text = "Walk past the sofa, then stop."
    ids = tok.encode(text, max_length=4)
    assert len(ids) == 4
    assert ids == tok.encode(text)[:3] + [tok.eos_id]
    assert tok.encode(text, max_length=1) == [tok.eos_id]
    # a short text is not padded or cut
    assert tok.encode("stop", max_length=10) == [tok.index["stop"], tok.eos_id]
    # without EOS the limit is all words
    assert tok.encode(text, max_length=4, eos=False) == tok.encode(text)[:4]


def test_pad_batch():
    padded, lengths = pad_batch([[5, 6, 2], [7, 2], []])
    assert padded == [[5, 6, 2], [7, 2, 0], [0, 0, 0]]
    assert lengths == [3, 2, 0]


# ----- files and hashes ----------------------------------------------------------------------
def test_save_load_round_trip_keeps_tokens_and_hash(tmp_path: Path):
    tok = Tokenizer.build(TEXTS, min_count=1)
    path = tmp_path / "vocab.txt"
    tok.save(path)
    assert path.read_text().splitlines()[:4] == list(SPECIALS)
    back = Tokenizer.load(path)
    assert back.tokens == tok.tokens
    assert back.hash == tok.hash
    back.check(tok.hash)  # does not raise
    assert back.encode(TEXTS[0]) == tok.encode(TEXTS[0])


def test_other_vocabulary_has_other_hash_and_check_raises():
    tok = Tokenizer.build(TEXTS, min_count=1)
    other = Tokenizer.build(TEXTS, min_count=2)
    reordered = Tokenizer(list(SPECIALS) + list(reversed(tok.tokens[4:])))
    assert len({tok.hash, other.hash, reordered.hash}) == 3
    with pytest.raises(VocabularyMismatch, match="run/best.pt") as info:
        other.check(tok.hash, file="run/best.pt")
    assert tok.hash in str(info.value) and other.hash in str(info.value)
    with pytest.raises(VocabularyMismatch):
        reordered.check(tok.hash)


def test_shipped_procedural_vocabulary_loads():
    vocab = REPO / "vocab" / "procedural.txt"
    tok = Tokenizer.load(vocab)
    assert tok.tokens[:4] == list(SPECIALS)
    assert "hallway" in tok.index


@pytest.mark.parametrize(
    "lines, fault",
    [
        (["the", "walk"], "must start with"),
        (["<PAD>", "<EOS>", "<UNK>", "<BOS>", "the"], "must start with"),
        (["<PAD>", "<UNK>", "<EOS>", "<BOS>", "the", "walk", "the"], "duplicate token 'the'"),
    ],
    ids=["no-specials", "specials-out-of-order", "duplicate"],
)
def test_malformed_vocabulary_file_names_the_file(tmp_path: Path, lines, fault):
    path = tmp_path / "bad_vocab.txt"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=fault) as info:
        Tokenizer.load(path)
    assert info.value.file == str(path)
    assert str(path) in str(info.value)


def test_missing_vocabulary_file_names_the_file(tmp_path: Path):
    path = tmp_path / "nope.txt"
    with pytest.raises(DataError) as info:
        Tokenizer.load(path)
    assert str(path) in str(info.value)


# ----- embeddings ----------------------------------------------------------------------------
COMMON = "walk into the kitchen and turn left at the table , then go up the stairs and stop in the bedroom next to the door ."


@pytest.fixture(scope="module")
def glove():
    return glove_package_vectors(limit=20000)


def test_glove_package_vectors(glove):
    assert glove.vector_size == 50
    assert "kitchen" in glove.key_to_index
    v = glove["kitchen"]
    assert v.shape == (50,) and np.isfinite(v).all() and np.abs(v).sum() > 0
    # related words are closer than unrelated ones
    assert glove.similarity("kitchen", "bedroom") > glove.similarity("kitchen", "economy")


def test_glove_limit_gives_exactly_that_many_words(glove):
    # BUG (langnav/text/embeddings.py, glove_package_vectors): KeyedVectors(count=len(words)) pre-allocates
    # len(words) empty slots and add_vectors then appends the words after them, so the result holds
    # 2x the rows, the first half with key None and zero vectors.
    assert len(glove) == 20000
    assert glove.index_to_key[0] == "the"
    assert all(isinstance(k, str) for k in glove.index_to_key)
    assert glove.vectors.shape == (20000, 50)


def test_embedding_matrix_coverage_of_common_words(glove):
    tok = Tokenizer.build([COMMON, "a piano with a zzqxv"], min_count=1)
    matrix, coverage = embedding_matrix(tok, glove, seed=0)
    assert matrix.shape == (len(tok), 50)
    assert matrix.dtype == np.float32
    assert coverage > 0.9
    assert coverage < 1.0  # "zzqxv" is no English word
    assert np.all(matrix[tok.pad_id] == 0)
    np.testing.assert_array_equal(matrix[tok.index["kitchen"]], glove["kitchen"])
    # a word GloVe lacks starts random but not zero
    assert np.abs(matrix[tok.index["zzqxv"]]).sum() > 0
    # same seed, same matrix
    np.testing.assert_array_equal(embedding_matrix(tok, glove, seed=0)[0], matrix)


WORDS = ["walk", "kitchen", "stop"]
VECTORS = np.array([[0.5, -1.0, 2.0, 0.25], [1.5, 0.0, -2.5, 3.0], [-0.125, 4.0, 0.75, -1.0]], dtype=np.float32)


def _check_vectors(kv):
    assert kv.vector_size == 4
    assert sorted(kv.key_to_index) == sorted(WORDS)
    for w, v in zip(WORDS, VECTORS):
        np.testing.assert_allclose(kv[w], v, rtol=1e-6)


def test_load_word2vec_text_file(tmp_path: Path):
    path = tmp_path / "vectors.txt"
    path.write_text("3 4\n" + "".join(f"{w} {' '.join(str(x) for x in v)}\n" for w, v in zip(WORDS, VECTORS)))
    _check_vectors(load_vectors(path))


def test_load_glove_text_file_without_header(tmp_path: Path):
    path = tmp_path / "glove.txt"
    path.write_text("".join(f"{w} {' '.join(str(x) for x in v)}\n" for w, v in zip(WORDS, VECTORS)))
    _check_vectors(load_vectors(path))


def _gensim_kv():
    from gensim.models import KeyedVectors

    kv = KeyedVectors(vector_size=4)
    kv.add_vectors(WORDS, VECTORS)
    return kv


def test_load_binary_word2vec_file(tmp_path: Path):
    path = tmp_path / "vectors.bin"
    _gensim_kv().save_word2vec_format(str(path), binary=True)
    assert b"\x00" in path.read_bytes() or not path.read_bytes().isascii()  # really binary
    _check_vectors(load_vectors(path))
    # explicit binary=True works whatever the file is called
    other = tmp_path / "vectors.w2v"
    other.write_bytes(path.read_bytes())
    _check_vectors(load_vectors(other, binary=True))


@pytest.mark.parametrize("name, binary", [("vectors.bin.gz", True), ("vectors.txt.gz", False)])
def test_load_gzipped_vector_files(tmp_path: Path, name, binary):
    # BUG (langnav/text/embeddings.py, load_vectors): a gzipped file (e.g. the word2vec
    # GoogleNews-vectors-negative300.bin.gz, which gensim reads directly) fails: the suffix test only
    # knows ".bin", and the header sniffing opens the compressed bytes as UTF-8 text.
    path = tmp_path / name
    _gensim_kv().save_word2vec_format(str(path), binary=binary)
    _check_vectors(load_vectors(path))


def test_train_word2vec_gives_vectors_for_the_words():
    texts = ["Walk into the kitchen and stop.", "Turn left at the sofa, then stop.", "Walk past the kitchen table."] * 4
    wv = train_word2vec(texts, dim=16, epochs=5, seed=0)
    assert wv.vector_size == 16
    expected = {w for t in texts for w in tokenize(t)}
    assert set(wv.key_to_index) == expected
    assert np.isfinite(wv["kitchen"]).all() and np.abs(wv["kitchen"]).sum() > 0
    again = train_word2vec(texts, dim=16, epochs=5, seed=0)
    np.testing.assert_allclose(again["kitchen"], wv["kitchen"], rtol=1e-5, atol=1e-6)
    tok = Tokenizer.build(texts, min_count=1)
    assert embedding_matrix(tok, wv)[1] == 1.0


def test_load_vectors_missing_file(tmp_path: Path):
    path = tmp_path / "missing.txt"
    with pytest.raises(DataError, match="not found") as info:
        load_vectors(path)
    assert info.value.file == str(path)


@pytest.mark.parametrize(
    "name, content",
    [
        ("words.txt", b"hello world\nfoo bar baz\n"),
        ("binary_junk.txt", bytes(range(256)) * 4),
        ("short.txt", b"3 4\nwalk 1 2 3 4\n"),
        ("bad_dim.txt", b"2 4\nwalk 1 2 3\nstop 1 2 3 4\n"),
        ("junk.bin", b"hello"),
    ],
)
def test_load_vectors_garbage_file_raises_data_error(tmp_path: Path, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(DataError) as info:
        load_vectors(path)
    assert info.value.file == str(path)


def test_load_vectors_empty_file_raises_data_error(tmp_path: Path):
    # BUG (langnav/text/embeddings.py, load_vectors): an empty file reaches gensim with no_header=True,
    # which raises TypeError ("'NoneType' object cannot be interpreted as an integer"), not caught, so
    # the CLI shows a traceback instead of "<file>: not a word2vec/GloVe vector file".
    path = tmp_path / "empty.txt"
    path.write_text("")
    with pytest.raises(DataError) as info:
        load_vectors(path)
    assert info.value.file == str(path)
