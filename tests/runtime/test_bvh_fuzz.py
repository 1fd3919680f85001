"""Property test: any mutation of a BVH text parses or raises BVHError, and quickly."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.errors import BVHError
from core.io.bvh import BVHMotion, parse_bvh

CMU_CLIP = Path(__file__).resolve().parents[2].parent / "shared" / "mocap" / "cmu" / "sit" / "13_01.bvh"

SMALL = """HIERARCHY
ROOT Hips
{
\tOFFSET 0.0 0.0 0.0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Chest
\t{
\t\tOFFSET 0.0 10.5 -0.25
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0.0 5.0 0.0
\t\t}
\t}
\tJOINT Leg
\t{
\t\tOFFSET 3.0 -1.0 0.0
\t\tCHANNELS 2 Yrotation Xposition
\t}
}
MOTION
Frames: 3
Frame Time: 0.0416667
1.0 90.5 -3.25 10.0 -20.0 30.0 1.0 2.0 3.0 4.0 5.0
1.5 91.5 -3.5 11.0 -21.0 31.0 1.5 2.5 3.5 4.5 5.5
2.0 92.5 -3.75 12.0 -22.0 32.0 2.0 3.0 4.0 5.0 6.0
"""


def _cmu_excerpt(frames: int = 3) -> str:
    """The real hierarchy of a CMU clip with its first frames (a realistic file, small)."""
    if not CMU_CLIP.is_file():
        return SMALL
    text = CMU_CLIP.read_text()
    head, motion = text.split("MOTION", 1)
    lines = motion.strip().splitlines()
    return head + "MOTION\n" + f"Frames: {frames}\n" + lines[1] + "\n" + "\n".join(lines[2 : 2 + frames]) + "\n"


BASES = [SMALL, _cmu_excerpt()]
POOL = [
    "{", "}", "{{", "ROOT", "JOINT", "End", "Site", "OFFSET", "CHANNELS", "MOTION", "HIERARCHY",
    "Frames:", "Frame", "Time:", "Xposition", "Zrotation", "Wrotation", "0", "6", "7", "-1",
    "3.5e2", "1e308", "1e999", "-1e999", "nan", "inf", "-0", "1_0", "0x10", "99999999999",
    "9" * 400, "\x00", "\u00e9", "\u2028", "\r", "\n", "\t", ":", "", "\ufeff",
]
GARBAGE = st.binary(min_size=1, max_size=12)


def _split(text: str) -> list[str]:
    """Alternating words and whitespace (words at odd positions)."""
    return re.split(r"(\S+)", text)


mutation = st.one_of(
    st.tuples(st.just("delete"), st.integers(0, 10**6)),
    st.tuples(st.just("duplicate"), st.integers(0, 10**6)),
    st.tuples(st.just("replace"), st.integers(0, 10**6), st.sampled_from(POOL)),
    st.tuples(st.just("insert"), st.integers(0, 10**6), st.sampled_from(POOL)),
    st.tuples(st.just("number"), st.integers(0, 10**6), st.floats(allow_nan=True, allow_infinity=True)),
    st.tuples(st.just("truncate"), st.integers(0, 10**6)),
    st.tuples(st.just("nest"), st.integers(0, 10**6), st.integers(1, 1500)),
    st.tuples(st.just("bytes"), st.integers(0, 10**6), GARBAGE),
)


def _mutate(text: str, ops) -> str | bytes:
    parts = _split(text)
    raw: bytes | None = None
    for op in ops:
        words = list(range(1, len(parts), 2))
        kind, at = op[0], op[1]
        if kind == "truncate":
            joined = "".join(parts)
            parts = _split(joined[: at % (len(joined) + 1)])
        elif kind == "bytes":
            data = "".join(parts).encode()
            cut = at % (len(data) + 1)
            raw = data[:cut] + op[2] + data[cut:]
            parts = _split(raw.decode("utf-8", "replace"))
        elif not words:
            continue
        elif kind == "delete":
            parts[words[at % len(words)]] = ""
        elif kind == "duplicate":
            i = words[at % len(words)]
            parts[i] = parts[i] + " " + parts[i]
        elif kind == "replace":
            parts[words[at % len(words)]] = op[2]
        elif kind == "insert":
            i = words[at % len(words)]
            parts[i] = op[2] + " " + parts[i]
        elif kind == "number":
            parts[words[at % len(words)]] = repr(op[2])
        elif kind == "nest":
            i = words[at % len(words)]
            parts[i] = "JOINT x {\nOFFSET 0 0 0\n" * op[2] + parts[i]
    text = "".join(parts)
    if raw is not None and ops and ops[-1][0] == "bytes":
        return raw  # the garbage bytes themselves, undecoded
    return text


def _check(source):
    start = time.perf_counter()
    try:
        motion = parse_bvh(source)
    except BVHError as exc:
        assert str(exc)
    else:
        assert isinstance(motion, BVHMotion)
        channels = sum(len(j.channels) for j in motion.joints)
        assert motion.values.shape[1] == channels
        assert np.isfinite(motion.values).all()
        assert motion.frame_time > 0
        assert all(-1 <= j.parent < i for i, j in enumerate(motion.joints))
        assert len(set(motion.names)) == len(motion.joints)
        if len(motion.joints) < 200:
            positions, rotations = motion.forward_kinematics()
            assert positions.shape == (motion.values.shape[0], len(motion.joints), 3)
    assert time.perf_counter() - start < 2.0


FUZZ = settings(
    derandomize=True, max_examples=200, deadline=None, database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@FUZZ
@given(base=st.sampled_from(BASES), ops=st.lists(mutation, min_size=1, max_size=6))
def test_mutated_bvh_parses_or_raises_bvh_error(base, ops):
    _check(_mutate(base, ops))


@FUZZ
@given(data=st.binary(max_size=300), prefix=st.booleans())
def test_random_bytes_parse_or_raise_bvh_error(data, prefix):
    _check((b"HIERARCHY\nROOT a\n{\n" if prefix else b"") + data)


def test_unmutated_bases_parse():
    for base in BASES:
        motion = parse_bvh(base)
        assert motion.values.shape[0] == 3


def _outcome(source):
    try:
        motion = parse_bvh(source)
    except BVHError as exc:
        return "error", str(exc)
    return "ok", (motion.names, [j.channels for j in motion.joints], motion.frame_time, motion.values.tobytes())


@settings(derandomize=True, max_examples=60, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(base=st.sampled_from([SMALL, SMALL.replace("\n", "\r\n")]), ops=st.lists(mutation, max_size=3),
       chunk=st.sampled_from([1, 2, 3, 5, 17, 64]))
def test_chunk_boundaries_do_not_change_the_outcome(base, ops, chunk):
    """Where the reader's chunks end (inside words, inside \\r\\n) changes nothing, errors included."""
    import core.io.bvh as bvh_module

    source = _mutate(base, ops) if ops else base
    expected = _outcome(source)
    old = bvh_module._CHUNK
    bvh_module._CHUNK = chunk
    try:
        got = _outcome(source)
    finally:
        bvh_module._CHUNK = old
    assert got == expected
